"""Tests for walkerjax.normalization: Chan-merge running statistics."""

import jax
import jax.numpy as jnp
import numpy as np

from walkerjax import normalization as nz


def _batches(seed=0, offset=0.0):
    rng = np.random.default_rng(seed)
    scale = np.array([0.1, 1.0, 5.0])
    shapes = [(5, 3), (2, 7, 3), (1, 3), (4, 2, 3, 3), (200, 3)]
    return [offset + rng.normal(size=s) * scale + rng.normal(size=3) for s in shapes]


def test_update_matches_numpy_over_concatenated_data():
    stats = nz.init(3)
    batches = _batches()
    seen = []
    update = jax.jit(nz.update)
    for b in batches:
        stats = update(stats, jnp.asarray(b, jnp.float32))
        seen.append(b.reshape(-1, 3))
        data = np.concatenate(seen)
        np.testing.assert_allclose(stats.count, data.shape[0])
        np.testing.assert_allclose(stats.mean, data.mean(0), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(stats.var, data.var(0), rtol=1e-4, atol=1e-7)


def test_update_stable_with_large_offset():
    stats = nz.init(3)
    batches = _batches(seed=1, offset=1e3)
    for b in batches:
        stats = nz.update(stats, jnp.asarray(b, jnp.float32))
    data = np.concatenate([b.reshape(-1, 3) for b in batches])
    np.testing.assert_allclose(stats.mean, data.mean(0), rtol=1e-6)
    np.testing.assert_allclose(stats.var, data.var(0), rtol=2e-3)


def test_normalize_standardises_and_clips():
    stats = nz.init(3)
    data = np.stack([np.linspace(-1, 3, 101), np.linspace(0, 10, 101), np.full(101, 2.0)], -1)
    stats = nz.update(stats, jnp.asarray(data, jnp.float32))
    z = nz.normalize(stats, jnp.asarray(data, jnp.float32))
    ref = (data - data.mean(0)) / np.sqrt(data.var(0) + 1e-8)
    np.testing.assert_allclose(z, ref, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(np.asarray(z)[:, :2].mean(0), 0.0, atol=1e-5)
    np.testing.assert_allclose(np.asarray(z)[:, :2].std(0), 1.0, rtol=1e-4)
    # Arbitrary leading shape and clipping.
    far = jnp.asarray(data.mean(0) + 50 * data.std(0) * np.array([1, -1, 0]), jnp.float32)
    zf = nz.normalize(stats, jnp.broadcast_to(far, (2, 4, 3)), clip=5.0)
    assert zf.shape == (2, 4, 3)
    np.testing.assert_allclose(zf[1, 2], [5.0, -5.0, 0.0], atol=1e-5)


def test_init_is_identity_before_updates():
    stats = nz.init(4)
    assert float(stats.count) == 0.0
    x = jnp.array([0.5, -2.0, 20.0, 0.0])
    np.testing.assert_allclose(nz.normalize(stats, x), [0.5, -2.0, 10.0, 0.0], rtol=1e-6)


def test_scale_divides_by_std_without_centring():
    stats = nz.update(nz.init(1), jnp.asarray([[1.0], [3.0], [5.0], [7.0]]))   # mean 4, var 5
    x = jnp.asarray([[2.0, -20.0], [0.0, 40.0]])
    np.testing.assert_allclose(nz.scale(stats, x, clip=5.0),
                               np.clip(np.asarray(x) / np.sqrt(5.0 + 1e-8), -5, 5), rtol=1e-6)


def _vecnormalize_reference(rewards, dones, gamma, clip, chunk):
    """SB3 VecNormalize's reward path in numpy (float64), with the running variance updated once
    per ``chunk`` steps (a rollout) from all the discounted returns seen so far."""
    ret = np.zeros(rewards.shape[1])
    seen, out, after = [], [], []
    for start in range(0, len(rewards), chunk):
        for r, d in zip(rewards[start:start + chunk], dones[start:start + chunk]):
            ret = ret * gamma + r
            seen.append(ret.copy())
            ret = np.where(d > 0, 0.0, ret)
        var = np.var(np.concatenate(seen))
        out.append(np.clip(rewards[start:start + chunk] / np.sqrt(var + 1e-8), -clip, clip))
        after.append((ret.copy(), np.mean(np.concatenate(seen)), var, len(np.concatenate(seen))))
    return np.concatenate(out), after


def test_normalize_rewards_matches_a_numpy_vecnormalize():
    rng = np.random.default_rng(3)
    steps, envs, chunk, gamma, clip = 24, 5, 8, 0.9, 3.0
    rewards = rng.normal(0.5, 1.0, size=(steps, envs))
    rewards[5, 2] = 40.0                                  # a spike beyond the clip
    dones = (rng.uniform(size=(steps, envs)) < 0.15).astype(float)
    dones[7, :] = 1.0                                     # all episodes end with the 1st rollout
    ref, after = _vecnormalize_reference(rewards, dones, gamma, clip, chunk)
    assert dones.sum() > envs + 3                         # several mid-rollout episode ends too

    stats, returns = nz.init(1), jnp.zeros(envs)
    fn = jax.jit(nz.normalize_rewards)
    got = []
    for i, start in enumerate(range(0, steps, chunk)):
        sl = slice(start, start + chunk)
        stats, returns, norm = fn(stats, returns, jnp.asarray(rewards[sl], jnp.float32),
                                  jnp.asarray(dones[sl], jnp.float32), gamma, clip)
        ret_ref, mean_ref, var_ref, count_ref = after[i]
        np.testing.assert_allclose(returns, ret_ref, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(stats.mean, [mean_ref], rtol=1e-5)
        np.testing.assert_allclose(stats.var, [var_ref], rtol=1e-5)
        assert float(stats.count) == count_ref
        if i == 0:                                        # every env was done at step 7
            assert np.all(np.asarray(returns) == 0.0)
        got.append(np.asarray(norm))
    got = np.concatenate(got)
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-6)
    assert got[5, 2] == clip and np.abs(got).max() == clip

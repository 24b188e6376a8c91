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

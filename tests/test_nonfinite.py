"""NaN/inf containment: a diverged env is reset in the same step and left out of learning; a
non-finite gradient never reaches the parameters.

References: the same envs stepped without the faults (bit-equal where nothing diverged), GAE
computed by hand on the episode cut where the physics diverged, the PPO loss of the batch with the
left-out samples removed, and plain SGD arithmetic for the skipped steps. One training run (a
passive walker whose envs draw NaN actions or a 1e30 N push at every episode's third step) checks
it all inside the compiled loop.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import walkerjax as wj
from walkerjax.algos.gae import gae
from walkerjax.algos.ppo import PPOBatch, ppo_loss
from walkerjax.config import TrainConfig
from walkerjax.envs.passive_walker import PassiveWalker
from walkerjax.envs.wrappers import VmapWrapper
from walkerjax.networks import GaussianPolicy, ValueNet
from walkerjax.algos.base import sgd_epoch

from test_gae import gae_loop

HEALTHY, NAN_ACTION, HUGE_FORCE = 0, 1, 2
FAULT_STEP = 2                 # the control step of every episode at which a faulty env breaks


class FaultyWalker(PassiveWalker):
    """The passive walker, except that each episode draws a fault at reset: none, a NaN action or
    a 1e30 N push on the torso at its third control step."""

    def reset(self, key):
        state = super().reset(key)
        fault = jax.random.randint(jax.random.fold_in(key, 1), (), 0, 3)
        return state.replace(info=dict(state.info, fault=fault, fault_clock=jnp.zeros((), jnp.int32)))

    def step(self, state, action):
        now = state.info["fault_clock"] == FAULT_STEP
        fault = state.info["fault"]
        action = jnp.where(now & (fault == NAN_ACTION), jnp.nan, action)
        ps = state.pipeline_state
        push = jnp.where(now & (fault == HUGE_FORCE), 1e30, 0.0)
        ps = ps.replace(xfrc_applied=ps.xfrc_applied.at[1, 0].set(push))
        out = super().step(state.replace(pipeline_state=ps), action)
        return out.replace(info=dict(out.info, fault_clock=state.info["fault_clock"] + 1))


@pytest.fixture
def faulty_walker(monkeypatch):
    """``faulty_walker`` in the env registry for one test (other tests see the builtin envs)."""
    from walkerjax import envs
    monkeypatch.setitem(envs._REGISTRY, "faulty_walker", (FaultyWalker, 1.0, {}))


def test_a_diverged_env_is_reset_in_the_same_step_and_the_others_are_untouched():
    env = VmapWrapper(wj.make_env("passive_walker"))
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), 4))   # jitted: eager MJX is slow
    step = jax.jit(env.step)
    state = step(state, jnp.zeros((4, env.action_size)))
    action = jnp.zeros((4, env.action_size)).at[1].set(jnp.nan)
    ps = state.pipeline_state        # env 2: absurd physics, a 1e30 N push on the torso
    pushed = state.replace(pipeline_state=ps.replace(xfrc_applied=ps.xfrc_applied.at[2, 1, 0].set(1e30)))
    clean, faulty = step(state, jnp.zeros_like(action)), step(pushed, action)

    np.testing.assert_array_equal(faulty.info["nonfinite"], [0, 1, 1, 0])
    np.testing.assert_array_equal(clean.info["nonfinite"], [0, 0, 0, 0])
    np.testing.assert_array_equal(faulty.done[1:3], [1, 1])
    np.testing.assert_array_equal(faulty.reward[1:3], [0, 0])
    np.testing.assert_array_equal(faulty.info["truncation"][1:3], [0, 0])
    for k in ("return", "length", "distance"):        # the broken episodes report nothing
        np.testing.assert_array_equal(faulty.info["completed"][k][1:3], [0, 0])
    # The reset: the state a fresh episode from the env's own key starts in (rng split as the
    # wrapper splits it), finite everywhere, terminal_obs too.
    fresh = jax.jit(jax.vmap(env.env.env.reset))(jax.vmap(lambda k: jax.random.split(k)[1])(state.info["rng"]))
    for i in (1, 2):
        np.testing.assert_array_equal(faulty.obs[i], fresh.obs[i])
        np.testing.assert_array_equal(faulty.info["terminal_obs"][i], fresh.obs[i])
        np.testing.assert_array_equal(faulty.pipeline_state.qpos[i], fresh.pipeline_state.qpos[i])
    for leaf in jax.tree.leaves((faulty.obs, faulty.reward, faulty.pipeline_state.qvel, faulty.info)):
        assert np.all(np.isfinite(np.asarray(leaf, np.float64)))
    for i in (0, 3):                 # healthy envs: exactly as without the faults
        np.testing.assert_array_equal(faulty.obs[i], clean.obs[i])
        np.testing.assert_array_equal(faulty.reward[i], clean.reward[i])


def test_gae_cuts_the_episode_at_a_diverged_step_like_a_time_out():
    rng = np.random.default_rng(3)
    T, gamma, lam = 10, 0.97, 0.9
    r, v, nv = rng.normal(size=(3, T, 1))
    nv[5] = v[6]                                # a rollout: step 5 ends where step 6 starts
    term, done = np.zeros((T, 1)), np.zeros((T, 1))
    done[6] = term[6] = 1.0                     # step 6 diverged: a done, wrongly a termination
    valid = np.ones((T, 1)); valid[6] = 0.0
    r[6] = 1e6                                  # whatever the bad step carries must not count
    adv, _ = gae(*map(jnp.asarray, (r, v, nv, term, done)), gamma, lam, valid=jnp.asarray(valid))
    # Reference: the episode truncated after step 5, bootstrapped from the state it reached, V(s_6).
    ref_done = done.copy()
    ref_done[5] = 1.0
    ref, _ = gae_loop(r, v, nv, np.zeros_like(term), ref_done, gamma, lam)
    ref[6] = 0.0
    np.testing.assert_allclose(adv, ref, rtol=1e-5, atol=1e-5)


def _loss_inputs(n=12, seed=0):
    k = jax.random.split(jax.random.PRNGKey(seed), 8)
    policy = GaussianPolicy(5, 2, (8,), k[0], state_dependent_std=True, squash=True, init_std=0.5)
    value = ValueNet(5, (8,), k[1])
    batch = PPOBatch(jax.random.normal(k[2], (n, 5)), jax.random.normal(k[3], (n, 2)),
                     jax.random.normal(k[4], (n,)) - 2.0, jax.random.normal(k[5], (n,)),
                     jax.random.normal(k[6], (n,)), jax.random.normal(k[7], (n, 2)))
    return policy, value, batch


@pytest.mark.parametrize("normalize", [True, False])
def test_ppo_loss_leaves_out_the_weighted_out_samples(normalize):
    policy, value, batch = _loss_inputs()
    keep = np.ones(12, bool); keep[[2, 7, 8]] = False
    coefs = dict(clip_eps=0.2, vf_coef=0.5, ent_coef=0.01, imitation_coef=0.3,
                 normalize_advantage=normalize)
    # Garbage in the left-out samples (finite: the env resets them) must not matter.
    junk = batch._replace(advantage=batch.advantage.at[~keep].set(1e6),
                          target=batch.target.at[~keep].set(-1e6),
                          weight=jnp.asarray(keep, jnp.float32))
    dropped = PPOBatch(*[x[keep] for x in batch[:6]])
    # The entropy draws one key per sample: compare it at the kept samples' keys.
    key = jax.random.PRNGKey(5)
    loss_w, m_w = ppo_loss(policy, value, junk, key, **coefs)
    grads_w = jax.grad(lambda p: ppo_loss(p, value, junk, key, **coefs)[0])(policy)
    coefs0 = dict(coefs, ent_coef=0.0)
    loss_w0, m_w0 = ppo_loss(policy, value, junk, key, **coefs0)
    loss_d0, m_d0 = ppo_loss(policy, value, dropped, key, **coefs0)
    np.testing.assert_allclose(loss_w0, loss_d0, rtol=1e-5)
    for k in ("policy_loss", "value_loss", "imitation_loss", "approx_kl", "clip_fraction"):
        np.testing.assert_allclose(m_w0[k], m_d0[k], rtol=1e-5, atol=1e-7, err_msg=k)
    assert np.isfinite(loss_w) and all(np.all(np.isfinite(g))
                                       for g in jax.tree.leaves(eqx.filter(grads_w, eqx.is_array)))
    # With every weight 1 the loss is exactly the unweighted one (runs without faults unchanged).
    ones = batch._replace(weight=jnp.ones(12))
    assert ppo_loss(policy, value, ones, key, **coefs)[0] == ppo_loss(policy, value, batch, key, **coefs)[0]


def test_a_step_with_a_non_finite_gradient_is_skipped():
    """SGD on loss = w . x per sample: the result is w0 - lr * (sum of the finite samples' x)."""
    n, lr = 8, 0.1
    x = np.random.default_rng(0).normal(size=(n, 3)).astype(np.float32)
    x[[1, 5]] = np.nan
    w0 = jnp.ones(3)
    tx = optax.sgd(lr)
    w, opt_state, _, skipped = sgd_epoch(w0, tx.init(w0), tx, lambda w, xb, k: (jnp.sum(w * xb), 0.0),
                                         jnp.asarray(x), jax.random.PRNGKey(0), minibatches=n)
    assert int(skipped) == 2
    np.testing.assert_allclose(w, 1.0 - lr * np.nansum(x, axis=0), rtol=1e-5)
    assert all(np.all(np.isfinite(leaf)) for leaf in jax.tree.leaves(opt_state))


def test_training_through_nan_actions_and_huge_forces_stays_finite(faulty_walker):
    # MJX physics: the huge forces go through xfrc_applied, which the native state does not carry
    cfg = TrainConfig(env="faulty_walker", backend="jax", algo="ppo", total_steps=1024, num_envs=8,
                      rollout_length=8, epochs=2, minibatches=2, segments=1,
                      policy_hidden=(16, 16), value_hidden=(16, 16), episode_seconds=1.0,
                      env_overrides={"ctrl_hz": 50}, normalize_obs=True, normalize_reward=True,
                      checkpoint=False)
    result = wj.train(cfg, progress=False)
    m = result.metrics
    resets = np.asarray(m["nonfinite_resets"])
    # Two of three episodes break at their third step: many resets, at most one per 3 steps.
    assert 0 < resets.sum() <= cfg.num_envs * cfg.rollout_length * len(resets) / (FAULT_STEP + 1)
    assert np.asarray(m["skipped_updates"]).sum() == 0       # nothing non-finite reached a loss
    for leaf in jax.tree.leaves(result.params):
        assert np.all(np.isfinite(np.asarray(leaf)))
    for k in ("policy_loss", "value_loss", "rollout_reward"):
        assert np.all(np.isfinite(m[k])), k
    # Episode statistics are NaN until an episode completes, then those of healthy episodes only.
    for k in ("episode_return", "episode_distance", "episode_length"):
        seen = np.isfinite(m[k])
        assert seen.any() and seen[np.argmax(seen):].all(), k
    assert np.asarray(m["episode_length"])[-1] > FAULT_STEP + 1

"""Tests for walkerjax.algos.bc: losses and R^2 against numpy references, and DAgger's data
collection and rounds."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from walkerjax import TrainConfig, normalization, rollout
from walkerjax.algos import bc
from walkerjax.algos.bc import bc_loss, r2_per_dim
from walkerjax.envs.wrappers import step_batch
from walkerjax.training import Program

RNG = np.random.default_rng(0)
TARGET = RNG.normal(size=(64, 3))
# Residuals span both Huber regimes (|e| < 1 and |e| > 1).
PRED = TARGET + RNG.normal(size=(64, 3)) * 1.5


def np_huber(e, delta=1.0):
    a = np.abs(e)
    return np.where(a <= delta, 0.5 * e**2, delta * (a - 0.5 * delta))


def test_bc_losses_match_numpy():
    e = PRED - TARGET
    assert np.any(np.abs(e) < 1) and np.any(np.abs(e) > 1)
    mse, l1, huber = np.mean(e**2), np.mean(np.abs(e)), np.mean(np_huber(e))
    refs = {"mse": mse, "l1": l1, "huber": huber, "combined": (mse + l1 + huber) / 3}
    p, t = jnp.asarray(PRED, jnp.float32), jnp.asarray(TARGET, jnp.float32)
    for kind, ref in refs.items():
        np.testing.assert_allclose(bc_loss(p, t, kind), ref, rtol=1e-5, err_msg=kind)
    assert len({round(float(v), 4) for v in refs.values()}) == 4  # kinds are distinguishable


def test_bc_loss_unknown_kind_names_allowed():
    with pytest.raises(ValueError, match="mse.*huber.*l1.*combined"):
        bc_loss(jnp.zeros(3), jnp.zeros(3), "l2")


def test_r2_per_dim():
    pred = TARGET.copy()
    pred[:, 1] = TARGET[:, 1].mean()  # predicting the mean => R^2 = 0
    pred[:, 2] = PRED[:, 2]
    res = np.sum((TARGET - pred) ** 2, 0)
    tot = np.sum((TARGET - TARGET.mean(0)) ** 2, 0)
    r2 = r2_per_dim(jnp.asarray(pred, jnp.float32), jnp.asarray(TARGET, jnp.float32))
    assert r2.shape == (3,)
    np.testing.assert_allclose(r2, 1 - res / tot, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(r2[:2], [1.0, 0.0], atol=1e-6)
    # Leading dims are flattened into samples.
    r2_3d = r2_per_dim(jnp.asarray(pred.reshape(8, 8, 3)), jnp.asarray(TARGET.reshape(8, 8, 3)))
    np.testing.assert_allclose(r2_3d, r2, rtol=1e-5)


# --- DAgger (bc_dagger_rounds) -------------------------------------------------------------------
DAGGER = dict(env="passive_walker", backend="mujoco", num_envs=4, episode_seconds=0.5,
              env_overrides={"ctrl_hz": 50}, policy_hidden=(16, 16), value_hidden=(16, 16),
              bc_steps=100, bc_epochs=2, bc_batch_size=16, checkpoint=False)


def test_a_driver_moves_the_envs_and_the_expert_labels_what_it_visits():
    """collect_expert(driver=...): the states are the driver's (zero torque here), the actions
    the expert's at those states, as a step-by-step loop of the env itself gives them."""
    program = Program(TrainConfig(**DAGGER))
    env, key = program.env, jax.random.PRNGKey(3)
    zero = lambda obs: jnp.zeros((obs.shape[0], env.action_size))   # noqa: E731
    obs, act = rollout.collect_expert(program, key, 100, driver=zero)
    expert_obs, _ = rollout.collect_expert(program, key, 100)

    n_envs = 100 // env.episode_length         # 4 envs x 25 steps: whole 0.5 s episodes
    state = jax.vmap(env.reset)(jax.random.split(jax.random.split(key)[0], n_envs))
    ref_obs, ref_act = [], []
    for _ in range(-(-100 // n_envs)):
        ref_obs.append(np.asarray(state.obs))
        ref_act.append(np.asarray(jax.vmap(env.unwrapped.expert_action)(state)))
        state = step_batch(env, state, jnp.zeros((n_envs, env.action_size)))
    np.testing.assert_allclose(obs, np.concatenate(ref_obs)[:100], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(act, np.concatenate(ref_act)[:100], rtol=1e-5, atol=1e-6)
    assert np.max(np.abs(np.asarray(obs) - np.asarray(expert_obs))) > 1e-2   # it drove elsewhere


def test_dagger_rounds_refit_on_data_the_clone_drove_to(monkeypatch):
    """Each round collects bc_steps more with the current clone driving (its deterministic
    action on normalised observations) and fits bc_epochs more on all the data so far."""
    program = Program(TrainConfig(**DAGGER, bc_init=True, bc_dagger_rounds=2))
    real, calls = rollout.collect_expert, []

    def recording(program, key, n, driver=None):
        obs, act = real(program, key, n, driver)
        calls.append((driver, obs))
        return obs, act

    monkeypatch.setattr(rollout, "collect_expert", recording)
    policy = eqx.filter(program._make_networks(jax.random.PRNGKey(0))[0], eqx.is_array)
    params, stats, metrics = bc.behaviour_cloning(program, jax.random.PRNGKey(1), policy,
                                                  program.config.hparams())
    assert calls[0][0] is None and all(d is not None for d, _ in calls[1:]) and len(calls) == 3
    assert metrics["bc_train_loss"].shape == metrics["bc_test_loss"].shape == (3 * 2,)
    # the last round's driver is the clone after the second fit: not the final params
    obs = calls[2][1]
    clone = jax.vmap(program.policy(params))(normalization.normalize(stats, obs))
    assert not np.allclose(calls[2][0](obs), clone)
    assert np.all(np.isfinite(np.asarray(metrics["bc_test_r2"])))

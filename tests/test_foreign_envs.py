"""Brax and MuJoCo Playground envs trained by walkerjax (``TrainConfig(env=<object>)``), with the
real packages (the ``brax`` and ``playground`` extras).

The adapter (``walkerjax.envs.foreign``) is checked against the foreign env stepped directly:
the same observations, rewards and physics, its own metrics and info carried, distances from the
first body's x; then ``walkerjax.train`` learns on one Brax env and one Playground env.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

brax_envs = pytest.importorskip("brax.envs", reason="needs brax: pip install -e '.[brax]'")
mujoco_playground = pytest.importorskip("mujoco_playground",
                                      reason="needs playground: pip install -e '.[playground]'")

from mujoco_playground import registry  # noqa: E402

import walkerjax as wj  # noqa: E402
import walkerjax.envs as we  # noqa: E402
from walkerjax.config import ConfigError  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def registry_restored():
    """The envs these tests register (TrainConfig(env=obj)) leave the registry afterwards, so
    tests of the built-in envs that run later in the same process see only those."""
    saved, objects = dict(we._REGISTRY), dict(we._OBJECTS)
    yield
    we._REGISTRY.clear()
    we._REGISTRY.update(saved)
    we._OBJECTS.clear()
    we._OBJECTS.update(objects)


@pytest.fixture(scope="module")
def cartpole():
    # impl="jax": MJX's JAX implementation (Playground's default, Warp, compiles slowly on CPU)
    return registry.load("CartpoleBalance", config_overrides={"impl": "jax"})


def _steps(env, state, actions):
    step = jax.jit(env.step)
    out = []
    for a in actions:
        state = step(state, a)
        out.append(state)
    return out


def test_playground_env_steps_as_itself(cartpole):
    """Through the adapter, Playground's CartpoleBalance gives the observations, rewards and
    physics of the env stepped directly; its metrics and info ride along; x_position is the
    cart's x (xpos[1, 0]) and forward_velocity its change / dt."""
    env = we.adapt(cartpole)
    assert (env.observation_size, env.action_size, env.dt) == (5, 1, pytest.approx(0.01))
    assert env.episode_steps == 1000                         # Playground's episode_length
    key = jax.random.PRNGKey(3)
    actions = [jnp.array([a]) for a in np.sin(np.arange(12) * 0.7)]
    ours = _steps(env, jax.jit(env.reset)(key), actions)
    theirs = _steps(cartpole, jax.jit(cartpole.reset)(key), actions)
    for a, b in zip(ours, theirs):
        np.testing.assert_array_equal(a.obs, b.obs)
        np.testing.assert_array_equal(a.reward, b.reward)
        np.testing.assert_array_equal(a.pipeline_state.qpos, b.data.qpos)
        assert set(b.metrics) <= set(a.metrics)
        np.testing.assert_array_equal(a.metrics["reward/upright"], b.metrics["reward/upright"])
        np.testing.assert_array_equal(a.info["foreign"]["info"]["rng"], b.info["rng"])
    x = np.array([s.metrics["x_position"] for s in ours])
    np.testing.assert_allclose(x, [s.data.xpos[1, 0] for s in theirs])
    assert np.ptp(x) > 1e-3                                   # the cart moves
    np.testing.assert_allclose([s.metrics["forward_velocity"] for s in ours[1:]],
                               np.diff(x) / env.dt, rtol=1e-4, atol=1e-5)
    assert set(env.metric_names) == {"x_position", "forward_velocity", *theirs[0].metrics}


def test_brax_dict_observation_and_no_xpos():
    """Brax's Fast env with dict observations (state + privileged_state, as Playground's
    locomotion envs): the learner sees obs["state"], the whole dict reaches the env's step, and a
    physics state without xpos reads distance 0."""
    from brax.envs.fast import Fast

    class FastWithDt(Fast):      # Brax's test env keeps its 0.02 s step in _dt, not in dt
        dt = 0.02

    env = we.adapt(FastWithDt(obs_mode="dict_state", asymmetric_obs=True))
    assert env.observation_size == 2
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    for _ in range(3):
        state = jax.jit(env.step)(state, jnp.ones(1))
    # Fast: velocity += dt per step with a positive action, position += velocity * dt
    np.testing.assert_allclose(state.obs, [0.02 * 0.02 * (1 + 2 + 3), 0.06], rtol=1e-5)
    np.testing.assert_array_equal(state.info["foreign"]["obs"]["privileged_state"], np.zeros(4))
    assert float(state.metrics["x_position"]) == 0.0


def test_config_takes_env_objects(cartpole):
    """TrainConfig(env=obj) registers the object under its class name (the same object keeps
    it, another of its class is numbered); make_env builds it with walkerjax's wrappers and the
    env's own episode length; bad env values and backends are refused in one line."""
    cfg = wj.TrainConfig(env=cartpole)
    assert cfg.env == "balance" and wj.TrainConfig(env=cartpole).env == "balance"
    other = registry.load("CartpoleBalance", config_overrides={"impl": "jax"})
    assert wj.TrainConfig(env=other).env == "balance_2"
    assert wj.TrainConfig(env=we.adapt(cartpole)).env.startswith("foreign_env")
    env = we.make_env("balance")
    assert env.episode_length == 1000 and isinstance(env.unwrapped, we.ForeignEnv)
    assert we.make_env("balance", episode_seconds=2.0).episode_length == 200
    with pytest.raises(ValueError, match="'passive_walker' is taken"):
        we.register_object(we.adapt(other), name="passive_walker")
    with pytest.raises(ConfigError, match="env object"):
        wj.TrainConfig(env=42).validate()
    with pytest.raises(ConfigError, match="its own physics"):
        wj.TrainConfig(env=cartpole, backend="warp").validate().check_env()
    with pytest.raises(ValueError, match="exist only in the process"):
        we.make_env("no_such_env")


def test_train_learns_playground_cartpole(cartpole):
    """walkerjax PPO on Playground's CartpoleBalance, 2 s episodes (200 steps, reward <= 1 per
    step): the return climbs from the untrained policy's to near the maximum in 80 k steps
    (measured over seeds 0-2 on the 2-core CPU: 131 / 123 / 125 -> 197 / 199 / 199)."""
    cfg = wj.TrainConfig(env=cartpole, total_steps=80_000, num_envs=32, rollout_length=32,
                         segments=2, episode_seconds=2.0, learning_rate=1e-3)
    ret = np.asarray(wj.train(cfg, progress=False).metrics["episode_return"])
    ret = ret[np.isfinite(ret)]
    print("episode return:", np.round(ret[[0, -1]], 1))
    assert ret[0] < 160 and ret[-1] > 185, ret


def test_train_learns_brax_inverted_pendulum():
    """walkerjax PPO on Brax's inverted pendulum (MJX backend; episodes end when it falls): the
    return grows several-fold in 20 k steps (6.5 -> 252 for seed 0 and 7 -> 158 for seed 1 when
    measured; the compile, not the steps, is most of this test's time)."""
    env = brax_envs.get_environment("inverted_pendulum", backend="mjx")
    cfg = wj.TrainConfig(env=env, total_steps=20_000, num_envs=32, rollout_length=32, segments=2)
    assert cfg.env == "inverted_pendulum"
    ret = np.asarray(wj.train(cfg, progress=False).metrics["episode_return"])
    ret = ret[np.isfinite(ret)]
    print("episode return:", np.round(ret[[0, -1]], 1))
    assert ret[-1] > 5 * ret[0] and ret[-1] > 50, ret

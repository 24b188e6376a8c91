"""Brax's own trainer on walkerjax envs, with the real brax package (the ``brax`` extra).

``walkerjax.envs.brax_env(name)`` is the raw env; Brax's ``ppo.train`` wraps it itself
(``brax.envs.wrappers.training.wrap``: vmap, episode limit, auto-reset; ``EvalWrapper`` for the
evaluations). This checks that every registered env runs under those wrappers, that a short
``ppo.train`` on passive_walker learns, and that Brax's ``randomization_fn`` reaches the physics
through ``env.sys``.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("brax", reason="needs brax: pip install -e '.[brax]'")

from brax.envs.wrappers import training as brax_training  # noqa: E402
from brax.training.agents.ppo import networks as ppo_networks  # noqa: E402
from brax.training.agents.ppo import train as ppo  # noqa: E402

import walkerjax.envs as we  # noqa: E402


@pytest.fixture
def brax_on_this_jax():
    we.brax_on_this_jax()


def _small_networks():
    return functools.partial(ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=(32, 32),
                             value_hidden_layer_sizes=(32, 32))


def _native_if_supported(name):
    # Native MuJoCo (backend="mujoco") compiles in seconds on CPU where MJX takes tens of
    # seconds; BipedalWalker has no native backend. MJX runs under Brax in test_randomization_fn.
    ctor = we._REGISTRY[name][0]
    return {"backend": "mujoco"} if ctor.supports_native else {}


@pytest.mark.parametrize("name", we.available())
def test_brax_wrapped_env_resets_and_steps(name):
    """Brax's training wrappers (and its EvalWrapper, which adds metrics["reward"]) around the raw
    env, as ppo.train wraps it: reset, then a jitted scan through an auto-reset. The scan fails to
    trace if a step drops a metrics or info key a wrapper added."""
    raw = we.brax_env(name, **_native_if_supported(name))
    assert raw is raw.unwrapped
    env = brax_training.EvalWrapper(brax_training.wrap(raw, episode_length=3))
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), 2))

    @jax.jit
    def rollout(state):
        def body(s, _):
            s = env.step(s, jnp.zeros((2, env.action_size)))
            return s, (s.reward, s.done, s.info["steps"])
        return jax.lax.scan(body, state, None, length=4)

    state, (reward, done, steps) = rollout(state)
    assert set(raw.metric_names) | {"reward"} <= set(state.metrics)
    assert np.all(np.isfinite(np.asarray(reward)))
    # Brax's EpisodeWrapper alone counts steps (the raw env has no episode limit): 1, 2, 3 (done), 1
    np.testing.assert_array_equal(np.asarray(steps)[:, 0], [1, 2, 3, 1])
    assert np.asarray(done)[2].all()
    # Brax's AutoResetWrapper restores pipeline_state and obs, not info: the first step after it
    # repeats the episode's first step, reward and all (go1's gait clock, info["ctrl_step"],
    # runs on across Brax's resets, so its prior and reward do not repeat).
    if name != "go1":
        np.testing.assert_array_equal(np.asarray(reward)[3], np.asarray(reward)[0])


def test_brax_ppo_learns_passive_walker(brax_on_this_jax):
    """Brax's ppo.train, unchanged, on brax_env("passive_walker"): the evaluation reward (metres
    walked in 4 s at 50 Hz) rises clearly within 100 k steps."""
    env = we.brax_env("passive_walker", ctrl_hz=50, backend="mujoco")
    curve = []
    make_policy, params, _ = ppo.train(
        environment=env, num_timesteps=100_000, episode_length=200, num_envs=32,
        num_eval_envs=16, num_evals=6, unroll_length=10, batch_size=32, num_minibatches=4,
        num_updates_per_batch=4, learning_rate=1e-3, entropy_cost=1e-3, discounting=0.97,
        normalize_observations=True, seed=0, network_factory=_small_networks(),
        progress_fn=lambda step, metrics: curve.append(float(metrics["eval/episode_reward"])))
    print("eval/episode_reward:", [round(r, 2) for r in curve])
    assert len(curve) == 6 and np.all(np.isfinite(curve))
    assert curve[-1] > curve[0] + 1.0, curve        # 1.06 -> 3.98 m when measured
    # the returned policy acts on the raw env
    policy = make_policy(params, deterministic=True)
    state = env.reset(jax.random.PRNGKey(1))
    action, _ = policy(state.obs, jax.random.PRNGKey(2))
    assert action.shape == (env.action_size,)


def test_randomization_fn():
    """Brax's domain randomisation replaces env.sys (the MJX model) per env: three envs from one
    reset key, friction x1, x1 and x0.01: the first two stay identical, the third slides."""
    env = we.brax_env("passive_walker", ctrl_hz=50)
    assert env.sys is env.mjx_model
    scales = jnp.array([1.0, 1.0, 0.01])

    def randomize(sys, rng):
        friction = jax.vmap(lambda s: sys.geom_friction.at[:, 0].multiply(s))(scales)
        in_axes = jax.tree.map(lambda _: None, sys).tree_replace({"geom_friction": 0})
        return sys.tree_replace({"geom_friction": friction}), in_axes

    wrapped = brax_training.wrap(env, episode_length=100,
                                 randomization_fn=functools.partial(randomize, rng=None))
    keys = jnp.broadcast_to(jax.random.PRNGKey(0), (3, 2))
    state = jax.jit(wrapped.reset)(keys)

    @jax.jit
    def rollout(state):
        def body(s, _):
            return wrapped.step(s, jnp.zeros((3, env.action_size))), None
        return jax.lax.scan(body, state, None, length=10)[0]

    state = rollout(state)
    assert env.sys is env.mjx_model   # restored after tracing
    qpos = np.asarray(state.pipeline_state.qpos)
    assert np.all(np.isfinite(qpos))
    np.testing.assert_array_equal(qpos[0], qpos[1])
    assert np.abs(qpos[2] - qpos[0]).max() > 1e-3, qpos


def test_sys_on_native_backend_is_read_only():
    env = we.brax_env("passive_walker", backend="mujoco")
    with pytest.raises(NotImplementedError, match="backend='mujoco'"):
        env.sys = env.sys

"""The env protocol (walkerjax.envs.base.Env): every registered env implements it, reports the
metrics it declares, and wrappers pass the raw env's optional capabilities through; an env that
breaks it is refused with a message naming what is wrong."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from walkerjax.envs import AutoResetWrapper, Wrapper, available, has_expert, make_env, step_batch
from walkerjax.envs.base import CAPABILITIES, Env, State, check_protocol
from walkerjax.envs.wrappers import JOB_AXIS, EpisodeWrapper


@pytest.mark.parametrize("name", available())
def test_registered_envs_implement_the_protocol_and_report_their_metrics(name):
    env = make_env(name)                              # wrapped: episode limit, auto-reset
    raw = env.unwrapped
    assert env is not raw and check_protocol(env) is env
    state = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    assert set(state.metrics) == set(raw.metric_names), name
    assert "x_position" in raw.metric_names
    assert (raw.expert_action is not None) == has_expert(name)
    for cap in (*CAPABILITIES, "metric_names"):      # the wrapper has the raw env's capability
        assert getattr(env, cap) == getattr(raw, cap), (name, cap)


def test_capabilities_each_env_has():
    have = {n: {c for c in CAPABILITIES if getattr(make_env(n).unwrapped, c) is not None}
            for n in available()}
    assert have["passive_walker"] == {"expert_action", "foot_heights", "foot_contact_height"}
    assert have["go1"] == {"expert_action", "foot_heights", "foot_contact", "foot_contact_height"}
    assert have["bipedal_walker"] == have["bipedal_walker_hardcore"] == {
        "expert_action", "state_foot_contact"}


class _Minimal(Env):
    dt = 0.1
    observation_size = 2
    action_size = 1

    def reset(self, key):
        raise NotImplementedError

    def step(self, state: State, action):
        raise NotImplementedError


@pytest.mark.parametrize("attr, value, says", [
    ("observation_size", 0, "observation_size must be a positive int"),
    ("action_size", 1.5, "action_size must be a positive int"),
    ("dt", 0.0, "dt must be > 0"),
    ("expert_action", 3, "expert_action=3 must be None (absent) or a method"),
    ("foot_contact_height", "low", "foot_contact_height='low' must be None (absent) or a number"),
    ("foot_contact", True, "foot_contact=True must be None"),
    ("metric_names", ["x_position"], "metric_names must be a tuple"),
    ("info_metrics", ("level", 3), "info_metrics must be a tuple of State.info keys"),
])
def test_a_broken_env_is_refused_naming_what_is_wrong(attr, value, says):
    assert check_protocol(_Minimal())                 # no capabilities at all is fine
    broken = type("Broken", (_Minimal,), {attr: value})()
    with pytest.raises(TypeError, match="env Broken: " + says.replace("(", r"\(").replace(")", r"\)")):
        check_protocol(broken)


def test_an_object_that_is_not_an_env_is_refused():
    class Duck:
        def reset(self, key):
            pass
    with pytest.raises(TypeError, match="env Duck does not implement walkerjax.envs.base.Env: "
                                        "missing step, observation_size, action_size, dt"):
        check_protocol(Duck())


class _CountingResets(Wrapper):
    """Counts (on the host) every env reset the compiled program executes."""

    def __init__(self, env, counter):
        super().__init__(env)
        self.counter = counter

    def reset(self, key):
        jax.debug.callback(lambda: self.counter.append(1))
        return self.env.reset(key)


class _Drift(Env):
    """A pure-JAX env (compiles at once): x drifts by the action; the reset draws x from the key."""
    dt, observation_size, action_size = 0.1, 1, 1
    metric_names = ("x_position",)

    def reset(self, key):
        x = jax.random.normal(key, ())
        return State(pipeline_state=x, obs=x[None], reward=jnp.zeros(()), done=jnp.zeros(()),
                     metrics={"x_position": x})

    def step(self, state, action):
        x = state.pipeline_state + self.dt * action[0]
        return state.replace(pipeline_state=x, obs=x[None], reward=x, metrics={"x_position": x})


@pytest.mark.parametrize("jobs", [0, 2])
def test_step_batch_equals_vmapped_step_and_resets_only_when_an_episode_ends(jobs):
    """``jobs`` > 0: that many jobs vmapped over the sweep's job axis, as walkerjax.sweep runs
    them; the resets are built when an env of any job ends, and only then."""
    counter = []
    env = AutoResetWrapper(EpisodeWrapper(_CountingResets(_Drift(), counter), 10), lazy_reset=True)
    n = 4
    vmapped, batched = jax.vmap(env.step), env.step_batch
    reset = jax.vmap(env.reset)
    # Staggered step counters: the 10-step episodes end at different control steps.
    start = jnp.array([0, 3, 3, 7], jnp.int32)
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    shape = (n, 1)
    if jobs:
        vmapped = jax.vmap(vmapped)
        batched = jax.vmap(batched, axis_name=JOB_AXIS)
        reset = jax.vmap(reset)
        start = jnp.stack([start, start + 1])
        keys = jnp.stack([keys, jax.random.split(jax.random.PRNGKey(1), n)])
        shape = (jobs, n, 1)
    states = jax.jit(reset)(keys)
    states = states.replace(info=dict(states.info, steps=start))
    vmapped, batched = jax.jit(vmapped), jax.jit(batched)
    a = b = states
    ended_steps = 0
    for t in range(12):
        act = jax.random.uniform(jax.random.PRNGKey(100 + t), shape, minval=-1.0, maxval=1.0)
        a = vmapped(a, act)
        counter.clear()
        b = batched(b, act)
        jax.effects_barrier()
        ended = int(np.sum(np.asarray(b.done) > 0))
        ended_steps += ended > 0
        # The fresh episodes are built only at a step where one ended.
        assert bool(counter) == bool(ended)
        # Equal up to rounding: the reset is compiled once inside the condition, once inline.
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
            np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-6)
    assert 0 < ended_steps < 12          # both branches ran: steps with and without an ending
    if not jobs:
        assert step_batch(env, a, act).obs.shape == a.obs.shape


def test_lazy_reset_follows_the_envs_costly_reset():
    assert make_env("bipedal_walker").lazy_reset and make_env("bipedal_walker_hardcore").lazy_reset
    assert not make_env("passive_walker").lazy_reset and not make_env("go1").lazy_reset
    assert AutoResetWrapper(make_env("passive_walker", auto_reset=False), lazy_reset=True).lazy_reset

"""The env protocol (walkerjax.envs.base.Env): every registered env implements it, reports the
metrics it declares, and wrappers pass the raw env's optional capabilities through; an env that
breaks it is refused with a message naming what is wrong."""

from __future__ import annotations

import jax
import pytest

from walkerjax.envs import available, has_expert, make_env
from walkerjax.envs.base import CAPABILITIES, Env, State, check_protocol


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

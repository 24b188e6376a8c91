"""The JAX port of Gymnasium's BipedalWalker heuristic against Gymnasium's own controller.

Gymnasium's env runs with ``BipedalWalkerHeuristics`` in the loop for full episodes of
BipedalWalker-v3 and BipedalWalkerHardcore-v3. We record each observation, the action the controller
returned for it and the controller state after the call. The port is then fed the same observations.

Gymnasium's obs are float32, and under NumPy 2 a Python-float threshold compared with an
``np.float32`` entry is compared in float32. The float32 port therefore makes the same comparisons,
and its mode and leg sequence must match on every step of one scan over all episodes. Actions and
the supporting knee target may differ only by float rounding, because Gymnasium keeps the knee
target as a Python float for part of the time. A float64 run of the port (x64) compares in double
precision, so it can flip a comparison where an obs entry equals the float32-rounded threshold. It is
checked one step at a time from Gymnasium's own states, and at least 99.9% of those steps must agree.
A separate test asserts that the recorded episodes reach every branch of the controller, so a wrong
branch in the port cannot go unnoticed.
"""

from __future__ import annotations

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.envs.box2d.bipedal_walker import BipedalWalkerHeuristics

from walkerjax.experts.bipedal_heuristic import HeuristicState, heuristic, initial_state

EPISODES = [("BipedalWalker-v3", s) for s in range(4)] + [("BipedalWalkerHardcore-v3", s) for s in range(4)]
ACTION_ATOL = 1e-6   # float rounding only: an action is clip(0.5 * PD terms) of O(1) values


def _controller_state(h: BipedalWalkerHeuristics) -> tuple:
    return h.state, h.moving_leg, h.supporting_leg, float(h.supporting_knee_angle)


def _record(env_id: str, seed: int) -> dict:
    """One full episode under Gymnasium's heuristic: obs, actions, controller states before/after each call."""
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    h = BipedalWalkerHeuristics()
    rows = {"obs": [], "action": [], "before": [], "after": []}
    while True:
        rows["before"].append(_controller_state(h))
        action = h.step_heuristic(obs)
        rows["obs"].append(obs)
        rows["action"].append(action.copy())
        rows["after"].append(_controller_state(h))
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.close()
            return {k: np.array(v) for k, v in rows.items()}


@pytest.fixture(scope="module")
def episodes() -> dict:
    """All recorded episodes concatenated, with ``first`` marking each episode's first step."""
    eps = [_record(env_id, seed) for env_id, seed in EPISODES]
    out = {k: np.concatenate([e[k] for e in eps]) for k in eps[0]}
    out["first"] = np.concatenate([np.arange(len(e["obs"])) == 0 for e in eps])
    return out


def _as_state(rows: np.ndarray, dtype) -> HeuristicState:
    return HeuristicState(jnp.asarray(rows[:, 0], jnp.int32), jnp.asarray(rows[:, 1], jnp.int32),
                          jnp.asarray(rows[:, 2], jnp.int32), jnp.asarray(rows[:, 3], dtype))


@jax.jit
def _scan(obs: jax.Array, first: jax.Array):
    """The port over a concatenation of episodes; the controller restarts on each episode's first step."""
    def step(hs, x):
        o, is_first = x
        hs = jax.tree.map(lambda init, h: jnp.where(is_first, init, h), initial_state(o.dtype), hs)
        action, hs = heuristic(hs, o)
        return hs, (action, hs)
    return jax.lax.scan(step, initial_state(obs.dtype), (obs, first))[1]


def test_float32_port_matches_gymnasium_on_every_step(episodes):
    actions, after = _scan(jnp.asarray(episodes["obs"], jnp.float32), jnp.asarray(episodes["first"]))
    ours = np.stack([after.mode, after.moving_leg, after.supporting_leg], axis=1)
    theirs = episodes["after"][:, :3].astype(np.int32)
    bad = np.flatnonzero((ours != theirs).any(axis=1))
    assert bad.size == 0, f"mode/leg differ at {bad.size} steps, first at {bad[:5]}: {ours[bad[:5]]} vs {theirs[bad[:5]]}"
    np.testing.assert_allclose(np.asarray(actions), episodes["action"], rtol=0, atol=ACTION_ATOL)
    np.testing.assert_allclose(np.asarray(after.supporting_knee_angle), episodes["after"][:, 3], rtol=0, atol=1e-6)


def test_float64_port_matches_gymnasium_step_by_step(episodes):
    with jax.enable_x64(True):
        actions, after = jax.jit(jax.vmap(heuristic))(_as_state(episodes["before"], jnp.float64),
                                                       jnp.asarray(episodes["obs"], jnp.float64))
        ours = np.stack([after.mode, after.moving_leg, after.supporting_leg], axis=1)
        actions, knee = np.asarray(actions), np.asarray(after.supporting_knee_angle)
    same = (ours == episodes["after"][:, :3]).all(axis=1)
    assert same.mean() >= 0.999, f"mode/leg agree on only {same.mean():.4%} of steps"
    np.testing.assert_allclose(actions[same], episodes["action"][same], rtol=0, atol=ACTION_ATOL)
    np.testing.assert_allclose(knee[same], episodes["after"][same, 3], rtol=0, atol=1e-6)


def test_recorded_episodes_cover_every_branch(episodes):
    obs, before, after = episodes["obs"], episodes["before"], episodes["after"]
    mode0, mode1 = before[:, 0].astype(int), after[:, 0].astype(int)
    swapped = before[:, 1] != after[:, 1]
    supporting = before[:, 2].astype(int)
    supporting_knee = obs[np.arange(len(obs)), 4 + 5 * supporting + 2]
    touchdown = (mode1 == 3) & (mode0 != 3)
    transitions = set(zip(mode0[~swapped], mode1[~swapped])) | {(m, "swap") for m in mode0[swapped]}
    # 1->3 and 2->1 pass through several modes in one call; "swap" ends PUSH_OFF
    assert transitions >= {(1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3), (2, "swap"), (3, "swap")}
    assert {0, 1} <= set(before[:, 1].astype(int))                           # either leg moving
    assert {True, False} <= set(obs[mode0 == 1, 2] > 0.29)                   # STAY_ON_ONE_LEG slow / fast
    assert (supporting_knee[swapped] > 0.88).any() and (supporting_knee[swapped] <= 0.88).any()  # exit by knee / speed
    assert (after[touchdown, 3] == 0.1).any() and (after[touchdown, 3] < 0.1).any()  # touchdown knee capped / not
    assert (np.abs(episodes["action"]) == 1.0).any() and (np.abs(episodes["action"]) < 1.0).any()  # clipped / not

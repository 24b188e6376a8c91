"""Tests for the Gymnasium adapters (walkerjax.gym), CPU, small.

The reference is the walkerjax env called directly (``make_env(..., auto_reset=False)``, jitted
``reset`` / ``step``), never the adapter. One passive-walker setup is shared by all tests: a
``EP_LEN``-step limit, ``FALL`` (a constant action that makes the walker fall before the limit)
from seed ``SEED`` and zero action (survives to the limit) from ``SEED + 1``, so the same compiled
programs give a termination and a truncation.
"""

import sys
import warnings

import gymnasium
import jax
import numpy as np
import pytest
from watched import run_watched
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from walkerjax.envs import available, make_env
from walkerjax.gym import ENV_IDS, GymEnv, GymVectorEnv

EP_LEN = 100                     # 0.5 s at 200 Hz
SEED = 3
FALL = np.array([1.0, -1.0, 1.0], np.float32)
ZERO = np.zeros(3, np.float32)
ACTIONS = (FALL, ZERO)           # env 0 (seed SEED), env 1 (seed SEED + 1)
# check_env's warnings that hold by design: unbounded observations, a directly built env has no spec
EXPECTED_WARNINGS = ("observation space minimum value is -infinity",
                     "observation space maximum value is infinity", "not having a spec")


@pytest.fixture(scope="module")
def reference():
    """Per env of ACTIONS: the walkerjax env's reset obs and its (obs, reward, done, truncation)
    per step, until its episode ends."""
    env = make_env("passive_walker", auto_reset=False, episode_seconds=EP_LEN * 0.005)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    out = []
    for i, action in enumerate(ACTIONS):
        state = reset(jax.random.PRNGKey(SEED + i))
        rec = {"reset_obs": np.asarray(state.obs), "obs": [], "reward": [], "done": [],
               "truncation": []}
        while not state.done:
            state = step(state, action)
            for k, v in (("obs", state.obs), ("reward", state.reward), ("done", state.done),
                         ("truncation", state.info["truncation"])):
                rec[k].append(np.asarray(v))
        out.append({k: np.asarray(v) for k, v in rec.items()})
    return out


@pytest.fixture(scope="module")
def single():
    return GymEnv("passive_walker", render_mode="rgb_array", max_episode_steps=EP_LEN)


@pytest.fixture(scope="module")
def vector():
    return gymnasium.make_vec("walkerjax/PassiveWalker-v0", num_envs=2, max_episode_steps=EP_LEN,
                              render_mode="rgb_array")


def test_reference_case_ends_both_ways(reference):
    """The constructed case: env 0 falls before the limit, env 1 reaches it."""
    fall, stay = reference
    assert len(fall["done"]) < EP_LEN and fall["truncation"][-1] == 0
    assert len(stay["done"]) == EP_LEN and stay["truncation"][-1] == 1
    assert not np.any(fall["done"][:-1]) and not np.any(stay["done"][:-1])


def test_importing_walkerjax_does_not_import_gymnasium():
    code = "import sys, walkerjax; assert 'gymnasium' not in sys.modules, 'gymnasium imported'"
    got = run_watched([sys.executable, "-c", code])
    assert got.returncode == 0 and not got.stalled, got.report()


def test_registered_ids_spaces_and_limits():
    assert sorted(ENV_IDS.values()) == available()
    # id: (observation size, action size, episode limit in control steps)
    expected = {"walkerjax/PassiveWalker-v0": (11, 3, 2000),
                "walkerjax/BipedalWalker-v0": (24, 4, 1600),
                "walkerjax/BipedalWalkerHardcore-v0": (24, 4, 2000),
                "walkerjax/Go1-v0": (34, 12, 1000)}
    assert set(expected) == set(ENV_IDS)
    for gym_id, (n_obs, n_act, limit) in expected.items():
        env = gymnasium.make(gym_id)
        inner = env.unwrapped
        assert isinstance(inner, GymEnv) and env.spec.max_episode_steps is None   # no TimeLimit
        assert inner.jax_env.episode_length == limit
        obs, act = env.observation_space, env.action_space
        assert obs.shape == (n_obs,) and obs.dtype == np.float32
        assert np.all(obs.low == -np.inf) and np.all(obs.high == np.inf)
        assert act.shape == (n_act,) and act.dtype == np.float32
        assert np.all(act.low == -1) and np.all(act.high == 1)
        env.close()


def test_check_env_passive_walker(single):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(single)
    unexpected = [str(w.message) for w in caught
                  if not any(e in str(w.message) for e in EXPECTED_WARNINGS)]
    assert not unexpected, unexpected


def test_single_env_matches_reference_and_ends(single, reference):
    for i, (action, ref) in enumerate(zip(ACTIONS, reference)):
        obs, info = single.reset(seed=SEED + i)
        np.testing.assert_array_equal(obs, ref["reset_obs"])
        assert set(info) == {"x_position", "forward_velocity"}
        for k in range(len(ref["done"])):
            obs, reward, terminated, truncated, _ = single.step(action)
            np.testing.assert_array_equal(obs, ref["obs"][k])
            assert reward == float(ref["reward"][k])
            last = k == len(ref["done"]) - 1
            assert terminated == (last and i == 0) and truncated == (last and i == 1)
        with pytest.raises(RuntimeError, match="episode has ended"):
            single.step(action)


def test_vector_env_matches_reference_with_next_step_autoreset(vector, reference):
    assert isinstance(vector.unwrapped, GymVectorEnv)
    assert vector.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert vector.observation_space.shape == (2, 11) and vector.action_space.shape == (2, 3)
    assert vector.single_action_space == gymnasium.spaces.Box(-1, 1, (3,), np.float32)
    obs, info = vector.reset(seed=SEED)
    np.testing.assert_allclose(obs, [r["reset_obs"] for r in reference], rtol=0, atol=1e-6)
    assert info["x_position"].shape == (2,) and info["_x_position"].all()
    ends = [len(r["done"]) for r in reference]            # env 0 falls first, env 1 truncates
    for k in range(EP_LEN + 1):
        obs, reward, terminated, truncated, _ = vector.step(np.stack(ACTIONS))
        assert obs.dtype == np.float32 and reward.dtype == np.float64
        for i, ref in enumerate(reference):
            if k < ends[i]:
                np.testing.assert_allclose(obs[i], ref["obs"][k], rtol=1e-4, atol=1e-4)
                np.testing.assert_allclose(reward[i], ref["reward"][k], rtol=1e-4, atol=1e-6)
                assert terminated[i] == (k == ends[i] - 1 and i == 0)
                assert truncated[i] == (k == ends[i] - 1 and i == 1)
            elif k == ends[i]:   # the step after the end: a fresh episode, action ignored
                assert reward[i] == 0 and not terminated[i] and not truncated[i]
                np.testing.assert_array_equal(obs[i][[2, 3, 4, 8, 9, 10]], 0.0)   # at rest
                assert abs(obs[i][5] + 0.5) <= 0.02                            # hip mid-stride
    frames = vector.render()
    assert len(frames) == 2 and all(f.dtype == np.uint8 and f.ndim == 3 for f in frames)


def test_render_rgb_array(single):
    single.reset(seed=SEED)
    first = single.render()
    for _ in range(40):
        single.step(FALL)
    later = single.render()
    assert first.dtype == np.uint8 and first.shape[2] == 3 and first.shape == later.shape
    assert len(np.unique(first.reshape(-1, 3), axis=0)) > 10    # a drawing, not a blank frame
    assert np.any(first != later)                               # of the current state


def test_bipedal_walker_reset_and_render():
    env = GymEnv("bipedal_walker", render_mode="rgb_array")
    obs, _ = env.reset(seed=5)
    again, _ = env.reset(seed=5)
    other, _ = env.reset(seed=6)
    assert obs in env.observation_space and obs.shape == (24,)
    np.testing.assert_array_equal(obs, again)
    assert np.any(obs != other)          # terrain and push differ with the seed
    frame = env.render()
    assert frame.shape == (400, 600, 3) and frame.dtype == np.uint8


def test_bad_inputs(single, vector):
    single.reset(seed=SEED)
    vector.reset(seed=SEED)
    with pytest.raises(ValueError, match=r"shape \(3,\), got \(4,\)"):
        single.step(np.zeros(4))
    with pytest.raises(ValueError, match="NaN or inf"):
        single.step(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match=r"shape \(2, 3\), got \(3, 3\)"):
        vector.step(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="seed must be"):
        single.reset(seed=-1)
    with pytest.raises(ValueError, match=r"2\*\*32 - 2"):
        vector.reset(seed=2 ** 32 - 1)
    with pytest.raises(ValueError, match="no reset options"):
        single.reset(options={"x": 1})
    with pytest.raises(ValueError, match="render_mode"):
        GymEnv("passive_walker", render_mode="human")
    with pytest.raises(ValueError, match="max_episode_steps must be"):
        GymVectorEnv("passive_walker", 2, max_episode_steps=0)
    with pytest.raises(ValueError, match="num_envs must be"):
        GymVectorEnv("passive_walker", 0)
    with pytest.raises(ValueError, match="not both"):
        GymEnv("passive_walker", max_episode_steps=5, episode_seconds=1.0)
    with pytest.raises(ValueError, match="unknown env"):
        GymEnv("cartpole")

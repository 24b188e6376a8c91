"""Tests for the passive walker env, its wrappers and the FSM expert (CPU, small).

References are independent of the code under test: native ``mujoco.mj_step`` (float64, also at
MuJoCo's default solver settings), the model's geometry through ``mj_forward``, hand-made FSM
signals, a toy env for wrapper corner cases, and arithmetic on recorded quantities.

Four MJX programs are compiled once per module (``programs`` fixture) and reused everywhere:
  raw_reset4   jit(vmap(raw.reset)) over exactly 4 keys (always called with 4, padded if needed)
  raw_walk     jit: the raw env driven closed loop by the FSM expert for WALK_STEPS control steps
  batch_roll   jit: VmapWrapper(make_env(...)) reset + ROLL_STEPS steps for 4 envs
  single_roll  jit: the same wrapped env unbatched, with an optional qpos offset after reset
The wrapped env has a 0.05 s episode (10 control steps at 200 Hz), reward_scale=2, alive_bonus=0.1.
"""

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from walkerjax.envs import State, VmapWrapper, make_env
from walkerjax.envs.passive_walker import XML_PATH, PassiveWalker, load_model
from walkerjax.envs.wrappers import AutoResetWrapper, EpisodeWrapper
from walkerjax.experts import passive_walker_fsm as fsm
from walkerjax.experts.passive_walker_fsm import LEFT_SWING, RETRACT, RIGHT_SWING, STANCE

RAMP = 0.2
SCALE, BONUS = 2.0, 0.1
EP_LEN = 10                 # 0.05 s at 200 Hz
ROLL_STEPS = 25             # 2.5 episodes: truncations at step indices 9 and 19
WALK_STEPS = 400            # 2 s of physics, two full strides of the expert
N = 4
KEYS = jax.random.split(jax.random.PRNGKey(42), N)
# the wrapped env's reset(key) resets the raw env at split(key)[1]
RAW_KEYS = jax.vmap(jax.random.split)(KEYS)[:, 1]


def _tree_np(tree):
    return jax.tree.map(np.asarray, tree)


def _env():
    return make_env("passive_walker", episode_seconds=0.05, reward_scale=SCALE, alive_bonus=BONUS)


# --- compiled programs ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def programs():
    env = _env()
    raw = env.unwrapped
    venv = VmapWrapper(env)

    raw_reset4 = jax.jit(jax.vmap(raw.reset))

    @jax.jit
    def raw_walk(state):
        def body(s, _):
            a = raw.expert_action(s)
            s = raw.step(s, a)
            d = s.pipeline_state
            return s, {"action": a, "qpos": d.qpos, "qvel": d.qvel, "torso_x": d.qpos[0],
                       "obs": s.obs, "reward": s.reward, "done": s.done, "fsm": s.info["fsm"],
                       "x": s.metrics["x_position"], "vx": s.metrics["forward_velocity"]}
        return jax.lax.scan(body, state, None, length=WALK_STEPS)[1]

    def record(s, a):
        return {"obs": s.obs, "reward": s.reward, "done": s.done, "action": a,
                "truncation": s.info["truncation"], "steps": s.info["steps"], "rng": s.info["rng"],
                "terminal_obs": s.info["terminal_obs"], "completed": s.info["completed"],
                "episode": s.info["episode"], "fsm": s.info["fsm"], "x": s.metrics["x_position"],
                "qpos": s.pipeline_state.qpos, "qvel": s.pipeline_state.qvel}

    @jax.jit
    def batch_roll(keys, u):
        """Actions are the FSM expert's plus the perturbation ``u`` (ROLL_STEPS, N, 3)."""
        s0 = venv.reset(keys)

        def body(s, ut):
            a = jax.vmap(raw.expert_action)(s) + ut
            s = venv.step(s, a)
            return s, record(s, a)
        return s0, jax.lax.scan(body, s0, u)[1]

    @jax.jit
    def single_roll(key, u, dq):
        """Unbatched; ``dq`` is added to qpos right after reset (zeros: a plain rollout)."""
        s0 = env.reset(key)
        s0 = s0.replace(pipeline_state=s0.pipeline_state.replace(qpos=s0.pipeline_state.qpos + dq))

        def body(s, ut):
            a = raw.expert_action(s) + ut
            s = env.step(s, a)
            return s, record(s, a)
        return s0, jax.lax.scan(body, s0, u)[1]

    def reset_ref(keys):
        """Raw-env reset (obs, FSM modes) for up to 4 keys (padded, so raw_reset4 compiles once)."""
        keys = jnp.asarray(keys).reshape(-1, *KEYS.shape[1:])
        n = keys.shape[0]
        padded = jnp.concatenate([keys, jnp.tile(KEYS[:1], (N - n, 1))]) if n < N else keys
        s = raw_reset4(padded)
        return np.asarray(s.obs[:n]), np.asarray(s.info["fsm"][:n])

    return {"env": env, "raw": raw, "raw_reset4": raw_reset4, "raw_walk": raw_walk,
            "batch_roll": batch_roll, "single_roll": single_roll, "reset_ref": reset_ref}


def _native_replay(mj_model, qpos0, actions, substeps, lo, hi, track_fsm=False):
    """Open-loop replay of ``actions`` with native mj_step; returns per-control-step arrays."""
    d = mujoco.MjData(mj_model)
    d.qpos[:] = qpos0
    d.qvel[:] = 0.0
    mujoco.mj_forward(mj_model, d)
    lf, rf, torso = (mj_model.body(n).id for n in ("left_foot", "right_foot", "torso"))
    modes = None
    if track_fsm:
        modes = np.asarray(fsm.update_modes(fsm.initial_modes(), d.xpos[lf, 2], d.xpos[rf, 2],
                                            d.qpos[2], d.qpos[4]))
    out = {"qpos": [], "qvel": [], "torso_x": [], "torso_z": [], "fsm": [], "niter": []}
    for a in actions:
        d.ctrl[:] = (hi + lo) / 2 + (hi - lo) / 2 * np.clip(a, -1.0, 1.0)
        for _ in range(substeps):
            mujoco.mj_step(mj_model, d)
            out["niter"].append(int(d.solver_niter[0]))
            if track_fsm:
                modes = np.asarray(fsm.update_modes(modes, d.xpos[lf, 2], d.xpos[rf, 2],
                                                    d.qpos[2], d.qpos[4]))
        out["qpos"].append(d.qpos.copy())
        out["qvel"].append(d.qvel.copy())
        out["torso_x"].append(d.qpos[0])               # the env reads positions from qpos (current)
        out["torso_z"].append(1.3 + d.qpos[1])
        out["fsm"].append(modes)
    return {k: np.asarray(v) for k, v in out.items() if k != "fsm" or track_fsm}


@pytest.fixture(scope="module")
def walk(programs):
    """The expert walking 2 s in MJX from the first reset state, plus native replays of its actions."""
    raw = programs["raw"]
    resets = programs["raw_reset4"](RAW_KEYS)
    s0 = jax.tree.map(lambda x: x[0], resets)
    traj = _tree_np(programs["raw_walk"](s0))
    qpos0 = np.asarray(s0.pipeline_state.qpos, np.float64)
    lo, hi = raw.mj_model.actuator_ctrlrange.T
    native = _native_replay(programs["env"].mj_model, qpos0, traj["action"], raw.n_substeps, lo, hi,
                            track_fsm=True)
    default = _native_replay(load_model(RAMP, iterations=100, ls_iterations=50), qpos0,
                             traj["action"], raw.n_substeps, lo, hi)
    return {"s0": _tree_np(s0), "resets": _tree_np(resets), "traj": traj, "native": native,
            "default": default}


# --- 1. MJX vs native MuJoCo ---------------------------------------------------------------------
def test_expert_walks_and_mjx_tracks_native_mujoco(walk):
    traj, native = walk["traj"], walk["native"]
    # the recorded rollout is a real walk: no termination, > 2 m in 2 s, two hip-mode switches
    assert traj["done"].max() == 0.0
    assert traj["qpos"][-1, 0] - walk["s0"].pipeline_state.qpos[0] > 2.0
    assert np.count_nonzero(np.diff(traj["fsm"][:, 0])) >= 2
    assert np.abs(traj["action"]).max() <= 1.0

    dq = np.abs(traj["qpos"] - native["qpos"])
    dv = np.abs(traj["qvel"] - native["qvel"])
    print(f"\nMJX(float32) vs native(4/8): max |dqpos| 0.25 s {dq[:50].max():.2e}, "
          f"1 s {dq[:200].max():.2e}, 2 s {dq.max():.2e}; max |dqvel| 2 s {dv.max():.2e}")
    # Measured (CPU, jax 0.10.2): |dqpos| 2.5e-7 over the first 0.25 s (float32 rounding only),
    # 1.1e-4 at 1 s and 1.4e-3 at 2 s: the foot impacts amplify float32 rounding. Tolerances keep
    # ~4x margin; a wrong gravity, substep count, control mapping or solver gives centimetres.
    # qvel: measured 4.4e-4 over 1 s and 5.4e-3 over 2 s.
    assert dq[:50].max() < 1e-5
    assert dq[:200].max() < 1e-3
    assert dq.max() < 5e-3
    assert dv[:200].max() < 5e-3
    assert dv.max() < 0.05
    # the FSM modes the env tracks at every physics substep equal those tracked on native signals
    np.testing.assert_array_equal(traj["fsm"], native["fsm"])


def test_cheap_solver_settings_stay_faithful_to_mujoco_defaults(walk):
    traj, native, default = walk["traj"], walk["native"], walk["default"]
    dq_mjx = np.abs(traj["qpos"] - default["qpos"]).max()
    dq_native = np.abs(native["qpos"] - default["qpos"]).max()
    print(f"\nMJX(4/8) vs native(100/50): max |dqpos| {dq_mjx:.2e}; native(4/8) vs native(100/50): "
          f"{dq_native:.2e}; Newton iterations per step: max {native['niter'].max()} at 4/8, "
          f"max {default['niter'].max()} at 100/50")
    # Measured: MJX(4/8) vs native(100/50) 1.4e-3 m over 2 s (the same as vs native 4/8), and
    # native 4/8 vs 100/50 exactly 0: Newton meets its tolerance within 4 iterations at every step
    # here, so the iteration cap never binds.
    assert default["niter"].max() <= 4
    assert dq_native < 1e-6
    assert dq_mjx < 1e-2


# --- 2. gravity tilt -----------------------------------------------------------------------------
def test_gravity_tilt_in_mujoco_and_mjx_models(programs):
    env = programs["env"]
    expected = 9.81 * np.array([math.sin(RAMP), 0.0, -math.cos(RAMP)])
    np.testing.assert_allclose(env.mj_model.opt.gravity, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(env.unwrapped.mjx_model.opt.gravity), expected, rtol=1e-6)
    assert np.linalg.norm(env.mj_model.opt.gravity) == pytest.approx(9.81)
    # the XML's literal gravity agrees with the 0.2 rad tilt too
    xml = mujoco.MjModel.from_xml_path(str(XML_PATH))
    np.testing.assert_allclose(xml.opt.gravity, expected, rtol=1e-7)
    # the ramp_angle option reaches both models
    steeper = PassiveWalker(ramp_angle=0.3)
    expected = 9.81 * np.array([math.sin(0.3), 0.0, -math.cos(0.3)])
    np.testing.assert_allclose(steeper.mj_model.opt.gravity, expected, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(steeper.mjx_model.opt.gravity), expected, rtol=1e-6)
    assert (env.mj_model.opt.iterations, env.mj_model.opt.ls_iterations) == (4, 8)


# --- 3. shapes, dtypes, observation semantics ------------------------------------------------------
def test_shapes_dtypes_and_info_keys(programs):
    env = programs["env"]
    assert env.observation_size == 11 and env.action_size == 3
    assert env.dt == pytest.approx(0.005) and env.unwrapped.n_substeps == 5
    assert env.episode_length == EP_LEN
    assert make_env("passive_walker", auto_reset=False).episode_length == 2000   # 10 s default
    s0, traj = programs["single_roll"](KEYS[0], jnp.zeros((ROLL_STEPS, 3)), jnp.zeros(6))
    assert s0.obs.shape == (11,) and s0.obs.dtype == jnp.float32
    assert s0.reward.shape == () and s0.done.shape == ()
    assert {"truncation", "steps", "rng", "terminal_obs", "episode", "completed", "fsm"} <= set(s0.info)
    assert set(s0.info["completed"]) == {"return", "length", "distance"}
    assert float(s0.reward) == 0.0 and float(s0.done) == 0.0 and float(s0.info["truncation"]) == 0.0
    assert traj["obs"].shape == (ROLL_STEPS, 11) and traj["obs"].dtype == jnp.float32
    for k in ("reward", "done", "truncation"):
        assert traj[k].shape == (ROLL_STEPS,) and traj[k].dtype == jnp.float32, k
    assert traj["fsm"].shape == (ROLL_STEPS, 3) and traj["fsm"].dtype == jnp.int32
    assert np.all(np.isfinite(np.asarray(traj["obs"])))
    # the shapes of one step traced abstractly agree
    nxt = jax.eval_shape(env.step, s0, jax.ShapeDtypeStruct((3,), jnp.float32))
    assert nxt.obs.shape == (11,) and nxt.reward.shape == () and nxt.info["truncation"].shape == ()


def test_reset_distribution_and_initial_observation(walk):
    resets = walk["resets"]
    q, v, obs = resets.pipeline_state.qpos, resets.pipeline_state.qvel, resets.obs
    np.testing.assert_array_equal(q[:, :2], 0.0)                          # x, z untouched
    np.testing.assert_array_equal(v, 0.0)
    nominal = np.array([0.0, 0.0, -0.5, 0.0])                            # pitch, knee, hip, knee
    assert np.all(np.abs(q[:, 2:] - nominal) <= 0.02 + 1e-7)
    assert len({tuple(np.round(r, 7)) for r in q}) == N                  # independent noise per key
    np.testing.assert_allclose(obs[:, 0], 1.3, atol=1e-6)                # torso height before settling
    np.testing.assert_allclose(obs[:, 1], q[:, 2], atol=1e-7)            # pitch
    np.testing.assert_allclose(obs[:, 5], q[:, 4], atol=1e-7)            # hip angle
    np.testing.assert_allclose(obs[:, [6, 7]], q[:, [3, 5]], atol=1e-7)  # left, right knee
    np.testing.assert_array_equal(obs[:, [2, 3, 4, 8, 9, 10]], 0.0)      # velocities at rest
    # reset modes: the right leg swings first; the right knee starts retracted iff the left foot is
    # down at the reset pose (native mj_forward: foot centre below contact_height 0.05)
    m = load_model()
    d = mujoco.MjData(m)
    for i in range(N):
        d.qpos[:] = q[i]
        mujoco.mj_forward(m, d)
        left_down = d.xpos[m.body("left_foot").id, 2] < 0.05
        expected = [RIGHT_SWING, STANCE, RETRACT if left_down else STANCE]
        np.testing.assert_array_equal(resets.info["fsm"][i], expected)
    # the walker then settles: the torso height moves off 1.3 during the walk
    assert np.abs(walk["traj"]["obs"][:, 0] - 1.3).max() > 0.02


def test_observation_matches_native_definition(walk, programs):
    """obs = torso height, pitch, vx, vz, pitch rate, hip, l/r knee, hip/l/r knee rates, read from
    native MuJoCo by joint name; over the first 0.5 s, where MJX and native agree to ~1e-5."""
    m = programs["raw"].mj_model
    native, obs = walk["native"], walk["traj"]["obs"][:100]
    qa = {n: m.joint(n).qposadr[0] for n in ("slide_x", "slide_z", "pitch", "hip", "left_knee", "right_knee")}
    va = {n: m.joint(n).dofadr[0] for n in qa}
    q, v = native["qpos"][:100], native["qvel"][:100]
    ref = np.stack([native["torso_z"][:100], q[:, qa["pitch"]], v[:, va["slide_x"]], v[:, va["slide_z"]],
                    v[:, va["pitch"]], q[:, qa["hip"]], q[:, qa["left_knee"]], q[:, qa["right_knee"]],
                    v[:, va["hip"]], v[:, va["left_knee"]], v[:, va["right_knee"]]], axis=1)
    np.testing.assert_allclose(obs[:, [0, 1, 5, 6, 7]], ref[:, [0, 1, 5, 6, 7]], atol=2e-5)
    np.testing.assert_allclose(obs[:, [2, 3, 4, 8, 9, 10]], ref[:, [2, 3, 4, 8, 9, 10]], atol=1e-3)
    # no absolute x anywhere: x grows by > 2 m over the walk, yet no obs column follows it
    x = walk["traj"]["qpos"][:, 0]
    for col in walk["traj"]["obs"].T:
        assert np.abs(col - x).max() > 0.5


def test_velocity_observations_are_linear_finite_differences(walk):
    traj = walk["traj"]
    dt = 0.005
    x = np.concatenate([[walk["s0"].metrics["x_position"]], traj["x"]])
    fd_x = np.diff(x) / dt
    fd_z = np.diff(np.concatenate([[1.3], traj["obs"][:, 0]])) / dt
    fd_pitch = np.diff(np.concatenate([[walk["s0"].obs[1]], traj["obs"][:, 1]])) / dt
    # obs[2] (m/s) spans 0..2.4 m/s; within a 5 ms step it changes by < 0.03 m/s (measured 0.026),
    # so the step's finite difference matches it to 0.05 m/s; obs[3], obs[4] likewise (measured
    # 0.057 m/s and 0.049 rad/s against ranges of ~1.9 m/s and ~4.3 rad/s).
    assert np.ptp(traj["obs"][:, 2]) > 2.0
    np.testing.assert_allclose(traj["obs"][:, 2], fd_x, atol=0.05)
    np.testing.assert_allclose(traj["obs"][:, 3], fd_z, atol=0.1)
    np.testing.assert_allclose(traj["obs"][:, 4], fd_pitch, atol=0.1)
    # the metric is the same finite difference
    np.testing.assert_allclose(traj["vx"], fd_x, rtol=1e-4, atol=1e-4)


def test_observation_is_translation_invariant(programs):
    u = jnp.zeros((ROLL_STEPS, 3))
    _, base = programs["single_roll"](KEYS[1], u, jnp.zeros(6))
    _, moved = programs["single_roll"](KEYS[1], u, jnp.zeros(6).at[0].set(3.0))
    base, moved = _tree_np(base), _tree_np(moved)
    np.testing.assert_allclose(moved["qpos"][:, 0] - base["qpos"][:, 0],
                               np.r_[np.full(EP_LEN - 1, 3.0), np.zeros(ROLL_STEPS - EP_LEN + 1)],
                               atol=1e-4)                   # shifted until the first auto-reset
    # measured differences: 1.5e-7 (obs), 7.5e-7 (reward): float32 rounding at x ~ 3 m
    np.testing.assert_allclose(moved["obs"], base["obs"], atol=1e-5)
    np.testing.assert_allclose(moved["terminal_obs"], base["terminal_obs"], atol=1e-5)
    # rewards are progress, not position (step 0's "before" x is the reset's pre-shift xpos)
    np.testing.assert_allclose(moved["reward"][1:], base["reward"][1:], atol=1e-5)


# --- 4. vmap / jit over envs -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def batched(programs):
    u = 0.3 * jax.random.normal(jax.random.PRNGKey(7), (ROLL_STEPS, N, 3))
    s0, traj = programs["batch_roll"](KEYS, u)
    return u, _tree_np(s0), _tree_np(traj)


def test_batched_matches_unbatched(programs, batched):
    u, s0, traj = batched
    assert s0.obs.shape == (N, 11) and traj["obs"].shape == (ROLL_STEPS, N, 11)
    assert traj["reward"].shape == (ROLL_STEPS, N)
    assert np.abs(traj["action"]).max() > 1.0            # some actions get clipped by the env
    for i in range(N):
        one0, one = programs["single_roll"](KEYS[i], u[:, i], jnp.zeros(6))
        one0, one = _tree_np(one0), _tree_np(one)
        np.testing.assert_allclose(s0.obs[i], one0.obs, atol=1e-6)
        np.testing.assert_array_equal(s0.info["rng"][i], one0.info["rng"])
        for k in ("obs", "reward", "qpos", "qvel", "terminal_obs", "x"):
            np.testing.assert_allclose(traj[k][:, i], one[k], atol=1e-5, rtol=1e-5, err_msg=f"env {i} {k}")
        for k in ("done", "truncation", "steps", "rng", "fsm"):
            np.testing.assert_array_equal(traj[k][:, i], one[k], err_msg=f"env {i} {k}")
        for k in ("return", "length", "distance"):
            np.testing.assert_allclose(traj["completed"][k][:, i], one["completed"][k], atol=1e-5)
    # envs are independent: different keys give different trajectories
    assert np.abs(traj["obs"][:, 0] - traj["obs"][:, 1]).max() > 1e-3


# --- 5. auto-reset and truncation ------------------------------------------------------------------
def test_truncation_and_auto_reset(programs, batched):
    _, s0, traj = batched
    t = np.arange(ROLL_STEPS)
    ends = (t % EP_LEN) == EP_LEN - 1                      # step indices 9 and 19
    for i in range(N):
        np.testing.assert_array_equal(traj["done"][:, i], ends.astype(np.float32))
        np.testing.assert_array_equal(traj["truncation"][:, i], ends.astype(np.float32))
        np.testing.assert_array_equal(traj["steps"][:, i], (t + 1) % EP_LEN)
        np.testing.assert_array_equal(traj["completed"]["length"][:, i], np.where(ends, EP_LEN, 0))
        np.testing.assert_array_equal(traj["episode"]["length"][:, i], (t + 1) % EP_LEN)
        # completed return/distance: the episode's reward sum and forward distance
        r = traj["reward"][:, i]
        for end in (9, 19):
            ret = r[end - 9:end + 1].sum()
            assert traj["completed"]["return"][end, i] == pytest.approx(ret, rel=1e-5, abs=1e-5)
            assert traj["completed"]["distance"][end, i] == pytest.approx(
                (ret - EP_LEN * BONUS) / SCALE, abs=1e-5)
        assert np.all(traj["completed"]["return"][~ends, i] == 0.0)
        # terminal_obs is the pre-reset observation (equal to obs on the other steps)
        np.testing.assert_array_equal(traj["terminal_obs"][~ends, i], traj["obs"][~ends, i])
        assert np.abs(traj["terminal_obs"][ends, i] - traj["obs"][ends, i]).max() > 1e-3
    # after a reset: obs is a fresh reset for the env's next key, and the key chain advances
    for end in (9, 19):
        prev_rng = jnp.asarray(traj["rng"][end - 1])                            # (N, 2)
        nxt, sub = jax.vmap(jax.random.split)(prev_rng).transpose(1, 0, 2)
        np.testing.assert_array_equal(traj["rng"][end], np.asarray(nxt))
        ref_obs, ref_fsm = programs["reset_ref"](sub)
        np.testing.assert_allclose(traj["obs"][end], ref_obs, atol=1e-6)
        np.testing.assert_array_equal(traj["fsm"][end], ref_fsm)           # FSM modes restart too
        assert np.all(traj["episode"]["return"][end] == 0.0)
        np.testing.assert_array_equal(traj["qpos"][end][:, :2], 0.0)            # back at x = 0
    # the wrapped reset is the raw reset at the split key
    subs = jax.vmap(jax.random.split)(KEYS)[:, 1]
    np.testing.assert_allclose(s0.obs, programs["reset_ref"](subs)[0], atol=1e-6)


def test_terminal_obs_continues_the_raw_trajectory(programs, walk):
    """The wrapped env's first episode (expert actions) equals the raw env's walk from the same
    reset state; terminal_obs at the truncation step is the raw env's 10th observation."""
    _, one = programs["single_roll"](KEYS[0], jnp.zeros((ROLL_STEPS, 3)), jnp.zeros(6))
    one, raw = _tree_np(one), walk["traj"]
    np.testing.assert_allclose(one["obs"][:EP_LEN - 1], raw["obs"][:EP_LEN - 1], atol=1e-5)
    np.testing.assert_allclose(one["terminal_obs"][EP_LEN - 1], raw["obs"][EP_LEN - 1], atol=1e-5)
    np.testing.assert_allclose(one["reward"][:EP_LEN], raw["reward"][:EP_LEN], atol=1e-5)
    assert one["completed"]["distance"][EP_LEN - 1] == pytest.approx(
        raw["x"][EP_LEN - 1] - walk["s0"].metrics["x_position"], abs=1e-5)


def test_termination_is_not_truncation(programs):
    """A fallen pose (pitch + 1 rad > max_pitch 0.8) ends the episode on the first step as a
    termination; the next episode then runs to the time limit."""
    s0, traj = programs["single_roll"](KEYS[2], jnp.zeros((ROLL_STEPS, 3)), jnp.zeros(6).at[2].add(1.0))
    traj = _tree_np(traj)
    assert traj["done"][0] == 1.0 and traj["truncation"][0] == 0.0
    assert traj["completed"]["length"][0] == 1.0
    assert traj["completed"]["return"][0] == pytest.approx(traj["reward"][0])
    assert traj["terminal_obs"][0][1] > 0.8                        # pre-reset pitch
    nxt, sub = jax.random.split(s0.info["rng"])
    np.testing.assert_allclose(traj["obs"][0], programs["reset_ref"](sub[None])[0][0], atol=1e-6)
    np.testing.assert_array_equal(traj["rng"][0], np.asarray(nxt))
    np.testing.assert_array_equal(traj["steps"][0], 0)
    done = np.zeros(ROLL_STEPS)
    done[[0, EP_LEN, 2 * EP_LEN]] = 1.0                            # then truncations at 10, 20
    np.testing.assert_array_equal(traj["done"], done)
    np.testing.assert_array_equal(traj["truncation"], np.r_[0.0, done[1:]])
    np.testing.assert_array_equal(traj["completed"]["length"][[EP_LEN, 2 * EP_LEN]], EP_LEN)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class _Counter:
    """Toy pipeline state with mjx.Data's ``where`` (what AutoResetWrapper uses)."""
    c: jax.Array

    def where(self, cond, other):
        return _Counter(jnp.where(cond, other.c, self.c))


class _ToyEnv:
    """Pure-JAX env: obs = [step counter, 0]; moves 0.5 per step; terminates when action >= 1."""

    def reset(self, key):
        z = jnp.zeros(())
        return State(pipeline_state=_Counter(z), obs=jnp.stack([z, z]), reward=z,
                     done=z, metrics={"x_position": z}, info={})

    def step(self, state, action):
        c = state.pipeline_state.c + 1.0
        return state.replace(pipeline_state=_Counter(c), obs=jnp.stack([c, 0.0 * c]), reward=jnp.ones(()),
                             done=(action >= 1.0).astype(jnp.float32), metrics={"x_position": 0.5 * c})


def test_wrappers_termination_on_the_last_step_is_not_truncation():
    env = AutoResetWrapper(EpisodeWrapper(_ToyEnv(), 3))
    actions = jnp.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0])   # terminate at t=2 (= limit) and t=6

    @jax.jit
    def roll(key):
        def body(s, a):
            s = env.step(s, a)
            return s, (s.done, s.info["truncation"], s.info["completed"]["length"],
                       s.info["completed"]["distance"], s.obs[0], s.info["terminal_obs"][0])
        return jax.lax.scan(body, env.reset(key), actions)[1]

    done, trunc, length, dist, counter, term = map(np.asarray, roll(jax.random.PRNGKey(0)))
    np.testing.assert_array_equal(done, [0, 0, 1, 0, 0, 1, 1, 0])
    np.testing.assert_array_equal(trunc, [0, 0, 0, 0, 0, 1, 0, 0])   # t=2 terminal, t=5 time-up
    np.testing.assert_array_equal(length, [0, 0, 3, 0, 0, 3, 1, 0])
    np.testing.assert_array_equal(dist, [0, 0, 1.5, 0, 0, 1.5, 0.5, 0])
    np.testing.assert_array_equal(counter, [1, 2, 0, 1, 2, 0, 0, 1])
    np.testing.assert_array_equal(term, [1, 2, 3, 1, 2, 3, 1, 1])


# --- 6. reward ------------------------------------------------------------------------------------
def test_reward_is_scaled_forward_progress_plus_bonus(walk):
    traj, native = walk["traj"], walk["native"]
    x = np.concatenate([[walk["s0"].metrics["x_position"]], traj["x"]])
    np.testing.assert_allclose(traj["reward"], SCALE * np.diff(x) + BONUS, rtol=1e-5, atol=2e-6)
    # x_position is the torso's x: within one physics step's travel of qpos x (MJX's xpos comes
    # from the forward pass before the last substep's integration; measured 2.4 mm at 2.4 m/s),
    # and it agrees with native torso xpos to the MJX-vs-native tolerance
    one_step = np.abs(traj["qvel"][:, 0]).max() * 0.001
    assert np.abs(traj["x"] - traj["qpos"][:, 0]).max() <= 1.1 * one_step + 1e-5
    np.testing.assert_allclose(traj["x"], native["torso_x"], atol=5e-3)
    # over the whole walk the rewards sum to scale * native progress + T * bonus
    progress = native["torso_x"][-1] - walk["s0"].pipeline_state.qpos[0]
    assert traj["reward"].sum() == pytest.approx(SCALE * progress + WALK_STEPS * BONUS, abs=0.02)
    assert traj["reward"].sum() > SCALE * 2.0 + WALK_STEPS * BONUS   # and it is not a constant
    # the defaults are plain progress
    raw = make_env("passive_walker").unwrapped
    assert (raw.reward_scale, raw.alive_bonus) == (1.0, 0.0)


# --- 7. bad input ---------------------------------------------------------------------------------
def test_bad_inputs_raise_clear_errors(programs):
    with pytest.raises(ValueError, match=r"unknown env 'nope'.*available envs: .*passive_walker"):
        make_env("nope")
    with pytest.raises(ValueError, match=r"unknown option.*'kp'.*allowed: .*reward_scale"):
        make_env("passive_walker", kp=3.0)
    with pytest.raises(ValueError, match="ctrl_hz=60 does not divide"):
        make_env("passive_walker", ctrl_hz=60)
    for hz in (10, 2000):
        with pytest.raises(ValueError, match=f"ctrl_hz={hz} is out of range"):
            PassiveWalker(ctrl_hz=hz)
    assert PassiveWalker(ctrl_hz=100).n_substeps == 10
    with pytest.raises(ValueError, match="episode_seconds"):
        make_env("passive_walker", episode_seconds=0.0)
    with pytest.raises(ValueError, match="reset_noise"):
        PassiveWalker(reset_noise=-0.1)
    with pytest.raises(ValueError, match="ramp_angle"):
        PassiveWalker(ramp_angle=0.7)

    env, raw = programs["env"], programs["raw"]
    state = jax.eval_shape(env.reset, KEYS[0])
    for shape in ((4,), (N, 3), ()):
        with pytest.raises(ValueError, match=r"shape \(3,\) per env"):
            jax.eval_shape(env.step, state, jax.ShapeDtypeStruct(shape, jnp.float32))
    with pytest.raises(ValueError, match="vmap"):
        jax.eval_shape(raw.step, jax.eval_shape(raw.reset, KEYS[0]), jax.ShapeDtypeStruct((N, 3), jnp.float32))
    venv = VmapWrapper(env)
    bstate = jax.eval_shape(venv.reset, KEYS)
    with pytest.raises(ValueError, match=r"expects an action of shape \(3,\).*got \(2,\)"):
        jax.eval_shape(venv.step, bstate, jax.ShapeDtypeStruct((N, 2), jnp.float32))


# --- 8. FSM without physics -----------------------------------------------------------------------
def _update(modes, lz, rz, pitch, hip, params=fsm.FsmParams()):
    return np.asarray(fsm.update_modes(jnp.asarray(modes, jnp.int32), lz, rz, pitch, hip, params)).tolist()


def test_fsm_transitions_on_hand_made_signals():
    up, down = 0.2, 0.02
    # right swing: the right foot lands with the left leg behind (pitch 0.2 -> left angle -0.2)
    assert _update([RIGHT_SWING, STANCE, STANCE], up, down, 0.2, 0.4) == [LEFT_SWING, RETRACT, STANCE]
    # ...but not while the left leg is still ahead of the hip (angle 0.2 > switch_angle 0.1)
    assert _update([RIGHT_SWING, STANCE, STANCE], up, down, -0.2, 0.0) == [RIGHT_SWING, STANCE, STANCE]
    # ...nor before the foot is below contact_height (strictly)
    assert _update([RIGHT_SWING, STANCE, STANCE], up, 0.05, 0.2, 0.4) == [RIGHT_SWING, STANCE, STANCE]
    assert _update([RIGHT_SWING, STANCE, STANCE], up, 0.049, 0.2, 0.4) == [LEFT_SWING, RETRACT, STANCE]
    # a left foot landing does not switch while the right leg swings
    assert _update([RIGHT_SWING, STANCE, STANCE], down, up, 0.0, -0.3) == [RIGHT_SWING, STANCE, RETRACT]
    # the retracted left knee extends once the left leg passes extend_angle (0.05) forward
    assert _update([LEFT_SWING, RETRACT, STANCE], up, up, -0.06, 0.0) == [LEFT_SWING, STANCE, STANCE]
    assert _update([LEFT_SWING, RETRACT, STANCE], up, up, -0.04, 0.0) == [LEFT_SWING, RETRACT, STANCE]
    # symmetric: left swing ends when the left foot lands with the right leg behind (hip-pitch < 0.1)
    assert _update([LEFT_SWING, STANCE, STANCE], down, up, 0.0, -0.2) == [RIGHT_SWING, STANCE, RETRACT]
    assert _update([LEFT_SWING, STANCE, STANCE], down, up, 0.0, 0.2) == [LEFT_SWING, STANCE, STANCE]
    # the retracted right knee extends once hip - pitch > extend_angle
    assert _update([RIGHT_SWING, STANCE, RETRACT], up, up, 0.1, 0.16) == [RIGHT_SWING, STANCE, STANCE]
    assert _update([RIGHT_SWING, STANCE, RETRACT], up, up, 0.1, 0.14) == [RIGHT_SWING, STANCE, RETRACT]
    # thresholds come from the params
    wide = fsm.FsmParams(switch_angle=0.3, contact_height=0.1)
    assert _update([RIGHT_SWING, STANCE, STANCE], up, 0.08, -0.2, 0.0, wide) == [LEFT_SWING, RETRACT, STANCE]


def test_fsm_leg_angles_match_model_geometry():
    """leg_angles (+: foot ahead of the hip) against foot positions from native mj_forward."""
    m = load_model()
    d = mujoco.MjData(m)
    torso, lf, rf = (m.body(n).id for n in ("torso", "left_foot", "right_foot"))
    for pitch, hip in ((0.0, 0.0), (0.3, -0.2), (-0.25, 0.4), (0.1, -0.5)):
        d.qpos[:] = 0.0
        d.qpos[2], d.qpos[4] = pitch, hip
        mujoco.mj_forward(m, d)
        geo = [math.atan2(d.xpos[f, 0] - d.xpos[torso, 0], d.xpos[torso, 2] - d.xpos[f, 2]) for f in (lf, rf)]
        np.testing.assert_allclose(np.asarray(fsm.leg_angles(pitch, hip), np.float64), geo, atol=1e-6)


def test_expert_action_maps_modes_to_normalised_targets(programs):
    raw = programs["raw"]
    hip = {RIGHT_SWING: 0.45 / 0.5, LEFT_SWING: -0.45 / 0.5}             # ctrl range +-0.5 rad
    knee = {STANCE: 0.25 / 0.3, RETRACT: -0.2 / 0.3}                     # ctrl range +-0.3 m
    z = jnp.zeros(())
    for h in (LEFT_SWING, RIGHT_SWING):
        for lk in (STANCE, RETRACT):
            for rk in (STANCE, RETRACT):
                modes = jnp.array([h, lk, rk], jnp.int32)
                state = State(pipeline_state=None, obs=jnp.zeros(11), reward=z, done=z, info={"fsm": modes})
                a = raw.expert_action(state)
                np.testing.assert_allclose(a, [hip[h], knee[lk], knee[rk]], atol=1e-6)
                np.testing.assert_allclose(raw.action_to_ctrl(a), fsm.mode_controls(modes), atol=1e-6)
    # custom targets flow through
    custom = PassiveWalker(expert=fsm.FsmParams(hip_swing=0.3, knee_stance=0.15))
    state = State(pipeline_state=None, obs=jnp.zeros(11), reward=z, done=z,
                  info={"fsm": jnp.array([LEFT_SWING, STANCE, RETRACT], jnp.int32)})
    np.testing.assert_allclose(custom.expert_action(state), [-0.6, 0.5, -0.2 / 0.3], atol=1e-6)

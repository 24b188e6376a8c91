"""Tests for ``backend="mujoco"`` (native C MuJoCo through one batched host callback per step).

References are independent of the code under test: the MJX JAX backend driven by the same
controls (the tolerances of ``tests/test_passive_walker.py``'s native-vs-MJX test for the walker),
plain ``mujoco.mj_step`` on one persistent float64 ``MjData`` (which the backend must match up to
the float32 rounding of the carried state), repeated runs, single-env runs against batched and
sweep-style (jobs x envs) vmapped runs, and a host-side count of the callbacks.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import walkerjax as wj
from walkerjax.envs import make_env
from walkerjax.envs.native import PhysicsState, threads_in_use

WALK_STEPS = 400            # 2 s of the passive walker at 200 Hz
GO1_STEPS = 30              # 1.5 s of go1 at 20 Hz (MJX and native part at a foot impact near 1.75 s)
KEY = jax.random.PRNGKey(3)


def _programs(env):
    raw = env.unwrapped

    def record(s, a):
        d = s.pipeline_state
        out = {"action": a, "qpos": d.qpos, "qvel": d.qvel, "obs": s.obs, "reward": s.reward,
               "heights": raw.foot_heights(d)}
        if "fsm" in s.info:
            out["fsm"] = s.info["fsm"]
        return out

    @jax.jit
    def closed_loop(key):
        s = env.reset(key)

        def body(s, _):
            a = raw.expert_action(s)
            s = env.step(s, a)
            return s, record(s, a)
        return s.pipeline_state, jax.lax.scan(body, s, None, length=WALK_STEPS)[1]

    @jax.jit
    def replay(key, actions):
        s = env.reset(key)

        def body(s, a):
            s = env.step(s, a)
            return s, record(s, a)
        return s.pipeline_state, jax.lax.scan(body, s, actions)[1]

    return closed_loop, replay


def _mj_step_reference(env, d0, ctrls):
    """Per-control-step qpos/qvel of plain mj_step on one float64 MjData from (qpos, qvel)."""
    m, n = env.mj_model, env.unwrapped.n_substeps
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = np.asarray(d0.qpos, np.float64), np.asarray(d0.qvel, np.float64)
    mujoco.mj_forward(m, d)
    qpos, qvel = [], []
    for c in ctrls:
        d.ctrl[:] = c
        for _ in range(n):
            mujoco.mj_step(m, d)
        qpos.append(d.qpos.copy())
        qvel.append(d.qvel.copy())
    return np.asarray(qpos), np.asarray(qvel)


def _np(tree):
    return jax.tree.map(np.asarray, tree)


# --- passive walker: same controls as MJX -----------------------------------------------------------
@pytest.fixture(scope="module")
def walker():
    mjx_env = make_env("passive_walker", auto_reset=False)
    nat_env = make_env("passive_walker", backend="mujoco", auto_reset=False, mujoco_threads=2)
    mjx_d0, mjx = _np(_programs(mjx_env)[0](KEY))               # the FSM expert, closed loop in MJX
    nat_d0, nat = _np(_programs(nat_env)[1](KEY, mjx["action"]))  # its actions, replayed natively
    raw = nat_env.unwrapped
    ctrls = np.asarray(jax.vmap(raw.action_to_ctrl)(mjx["action"]), np.float64)
    ref = _mj_step_reference(nat_env, nat_d0, ctrls)
    return {"mjx_d0": mjx_d0, "mjx": mjx, "nat_d0": nat_d0, "nat": nat, "ref": ref,
            "env": nat_env}


def test_walker_native_tracks_mjx_jax(walker):
    mjx, nat = walker["mjx"], walker["nat"]
    np.testing.assert_array_equal(walker["nat_d0"].qpos, walker["mjx_d0"].qpos)   # same reset
    assert mjx["qpos"][-1, 0] - walker["mjx_d0"].qpos[0] > 2.0    # a real walk, no fall
    dq = np.abs(nat["qpos"] - mjx["qpos"])
    dv = np.abs(nat["qvel"] - mjx["qvel"])
    print(f"\nnative backend vs MJX-JAX: max |dqpos| 0.25 s {dq[:50].max():.2e}, 1 s "
          f"{dq[:200].max():.2e}, 2 s {dq.max():.2e}; max |dqvel| 1 s {dv[:200].max():.2e}, "
          f"2 s {dv.max():.2e}")
    # tests/test_passive_walker.py's tolerances for MJX vs native mj_step (measured here: 2.7e-7,
    # 1.5e-4, 1.6e-3; qvel 6.3e-4 and 6.0e-3, the same as MJX vs plain mj_step)
    assert dq[:50].max() < 1e-5
    assert dq[:200].max() < 1e-3
    assert dq.max() < 5e-3
    assert dv[:200].max() < 5e-3
    assert dv.max() < 0.05
    # the FSM the env tracks at every physics substep sees the same switches; obs agree likewise
    np.testing.assert_array_equal(nat["fsm"], mjx["fsm"])
    np.testing.assert_allclose(nat["obs"][:50], mjx["obs"][:50], atol=1e-4)
    np.testing.assert_allclose(nat["heights"], mjx["heights"], atol=5e-3)
    np.testing.assert_allclose(nat["reward"], mjx["reward"], atol=5e-4)


def test_walker_native_matches_plain_mj_step(walker):
    """The backend is MuJoCo itself: only the float32 carried between control steps differs."""
    nat, (qpos, qvel) = walker["nat"], walker["ref"]
    dq, dv = np.abs(nat["qpos"] - qpos).max(), np.abs(nat["qvel"] - qvel).max()
    print(f"\nnative backend vs float64 mj_step over 2 s: |dqpos| {dq:.2e}, |dqvel| {dv:.2e}")
    assert dq < 1e-5 and dv < 1e-4        # measured 1.1e-6 (MJX: 1.6e-3)


# --- go1 ----------------------------------------------------------------------------------------------
def test_go1_native_tracks_mjx_jax_and_mj_step():
    mjx_env = make_env("go1", use_prior=False, auto_reset=False)
    nat_env = make_env("go1", use_prior=False, backend="mujoco", auto_reset=False)
    raw = mjx_env.unwrapped

    def program(env):
        @jax.jit
        def run(key):
            s = env.reset(key)

            def body(s, _):
                a = env.unwrapped.prior_action(s)     # the trot prior, open loop
                ctrl = env.unwrapped.action_to_ctrl(a, env.unwrapped.time_of(s.info["ctrl_step"]))
                s = env.step(s, a)
                d = s.pipeline_state
                return s, {"qpos": d.qpos, "qvel": d.qvel, "ctrl": ctrl,
                           "contacts": env.unwrapped.foot_contact(d)}
            return s.pipeline_state, jax.lax.scan(body, s, None, length=GO1_STEPS)[1]
        return run

    mjx_d0, mjx = _np(program(mjx_env)(KEY))
    nat_d0, nat = _np(program(nat_env)(KEY))
    np.testing.assert_array_equal(nat_d0.qpos, mjx_d0.qpos)
    np.testing.assert_array_equal(nat_d0.qvel, mjx_d0.qvel)
    np.testing.assert_array_equal(nat["ctrl"], mjx["ctrl"])          # open loop: same controls
    dq, dv = np.abs(nat["qpos"] - mjx["qpos"]).max(), np.abs(nat["qvel"] - mjx["qvel"]).max()
    qpos, qvel = _mj_step_reference(nat_env, nat_d0, nat["ctrl"].astype(np.float64))
    rq, rv = np.abs(nat["qpos"] - qpos).max(), np.abs(nat["qvel"] - qvel).max()
    print(f"\ngo1 over 1.5 s: native backend vs MJX-JAX |dqpos| {dq:.2e} |dqvel| {dv:.2e}; "
          f"vs float64 mj_step {rq:.2e} / {rv:.2e}")
    # measured 1.3e-4 / 1.1e-2 (MJX vs plain mj_step alike) and 3e-7 / 2e-5 against mj_step
    assert dq < 1e-3 and dv < 0.05
    assert rq < 1e-5 and rv < 1e-3
    assert nat["contacts"].sum() > 0 and 0 < raw.n_substeps


# --- batching, determinism, threads ----------------------------------------------------------------------
_ROLLOUTS = {}


def _random_rollout(env, keys, steps, batch_axes):
    """Auto-reset envs under random actions; ``batch_axes`` 0 (one env), 1 (envs) or 2 (jobs x
    envs). Compiled once per (env, steps, batch_axes)."""
    fn = _ROLLOUTS.get((id(env), steps, batch_axes))
    if fn is None:
        def one(key):
            k_reset, k_act = jax.random.split(key)
            s = env.reset(k_reset)

            def body(s, k):
                a = jax.random.uniform(k, (env.action_size,), minval=-1, maxval=1)
                s = env.step(s, a)
                return s, (s.pipeline_state.qpos, s.done, s.reward)
            return jax.lax.scan(body, s, jax.random.split(k_act, steps))[1]
        fn = one
        for _ in range(batch_axes):
            fn = jax.vmap(fn)
        fn = _ROLLOUTS[(id(env), steps, batch_axes)] = jax.jit(fn)
    return _np(fn(keys))


def _count_callbacks(env):
    native = env.unwrapped.native
    inner, sizes = native._host_step, []

    def counted(record, packed):
        sizes.append(int(np.prod(np.shape(packed)[:-1])))   # the envs in this call
        return inner(record, packed)
    native._host_step = counted
    return sizes


def test_batched_sweep_style_and_deterministic():
    envs = {t: make_env("passive_walker", backend="mujoco", episode_seconds=0.1, mujoco_threads=t)
            for t in (1, 2)}
    steps = 30                      # 1.5 episodes: every env auto-resets once
    keys = jax.random.split(jax.random.PRNGKey(7), 6)
    sizes = _count_callbacks(envs[2])
    flat = _random_rollout(envs[2], keys, steps, 1)
    assert sizes == [6] * steps     # one callback per control step, all envs in it
    assert flat[1][:, 19].all() and not flat[1][:, 18].any()   # truncation at 20 steps, then auto-reset
    again = _random_rollout(envs[2], keys, steps, 1)
    one_thread = _random_rollout(envs[1], keys, steps, 1)
    for a, b, c in zip(flat, again, one_thread):          # deterministic, at any thread count
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    # a sweep's jobs x envs: one callback per step with the 2 x 3 envs flattened, same numbers
    sizes.clear()
    nested = _random_rollout(envs[2], keys.reshape(2, 3, -1), steps, 2)
    assert sizes == [6] * steps
    for a, b in zip(flat, nested):
        np.testing.assert_array_equal(a, b.reshape(a.shape))
    # an env alone (no vmap) gives its batched trajectory: rows are not mixed up
    alone = _random_rollout(envs[2], keys[4], steps, 0)
    for a, b in zip(flat, alone):
        np.testing.assert_array_equal(a[4], b)
    assert threads_in_use() and set(threads_in_use()) >= {1, 2}


def test_sweep_and_run_info_record_threads(tmp_path):
    from walkerjax.reporting import run_info
    from walkerjax.sweep import sweep
    cfg = wj.TrainConfig(env="passive_walker", backend="mujoco", env_overrides={"mujoco_threads": 2},
                         total_steps=512, num_envs=8, rollout_length=8, epochs=1, minibatches=2,
                         segments=1, episode_seconds=0.1)
    res = sweep(cfg, {"seed": [0, 1]}, progress=False)
    r0, r1 = (m["rollout_reward"] for m in res.metrics)
    assert np.all(np.isfinite(r0)) and not np.allclose(r0, r1)    # seeds differ
    assert [row["env_steps"] for row in res.rows] == [512, 512]
    assert res.physics_backends == ("mujoco",)
    info = run_info()
    assert 2 in info["mujoco_threads"] and info["cpu_count"] >= 1
    assert isinstance(info["cpu"], str)


def test_evaluation_rollout_on_native_backend():
    from walkerjax.evaluation import rollout
    env = make_env("passive_walker", backend="mujoco", auto_reset=False, episode_seconds=0.25)
    traj = rollout(env, env.unwrapped.expert_action, jax.random.PRNGKey(0), num_envs=3,
                   record_qpos=True)
    assert traj["qpos"].shape == (50, 3, 6) and traj["foot_contact"].shape == (50, 3, 2)
    assert traj["alive"].all() and traj["foot_contact"].any()
    assert np.all(traj["x_position"][-1] > traj["x0"] + 0.01)    # the expert walks forward


# --- interface and errors ----------------------------------------------------------------------------------
def test_physics_state_interface_and_errors():
    env = make_env("go1", backend="mujoco", auto_reset=False)
    s = jax.jit(env.reset)(KEY)
    d = s.pipeline_state
    assert isinstance(d, PhysicsState)
    assert d.qpos.shape == (19,) and d.qvel.shape == (18,) and d.act.shape == (0,)
    assert d.geom_xpos.shape == (env.mj_model.ngeom, 3) and d.time.shape == ()
    # derived fields at reset are the model's kinematics (native mj_kinematics as reference)
    m = env.mj_model
    md = mujoco.MjData(m)
    md.qpos[:] = np.asarray(d.qpos, np.float64)
    mujoco.mj_kinematics(m, md)
    np.testing.assert_allclose(d.geom_xpos, md.geom_xpos, atol=1e-5)
    with pytest.raises(AttributeError, match="not part of the physics state an env carries.*geom_xpos"):
        _ = d.xquat
    moved = d.replace(qpos=d.qpos + 1.0)
    np.testing.assert_allclose(moved.qpos, d.qpos + 1.0)
    picked = moved.where(jnp.asarray(True), d)
    np.testing.assert_array_equal(picked.qpos, d.qpos)
    with pytest.raises(ValueError, match="mujoco_threads must be an integer >= 0"):
        make_env("passive_walker", backend="mujoco", mujoco_threads=-1)
    with pytest.raises(ValueError, match="lists no MjxEnv.native_model_fields"):
        env.unwrapped.physics_step(d, jnp.zeros(12), model=env.unwrapped.mjx_model)
    assert env.unwrapped.mujoco_threads >= 1 and make_env("go1").unwrapped.mujoco_threads is None


# --- BipedalWalker: per-step model values and mocap contact slots ----------------------------------------
BW_STEPS = 50               # 1 s at 50 Hz


@pytest.fixture(scope="module")
def bipedal():
    mjx_env = make_env("bipedal_walker", auto_reset=False)
    nat_env = make_env("bipedal_walker", backend="mujoco", auto_reset=False, mujoco_threads=2)

    def program(env, closed_loop):
        @jax.jit
        def run(key, actions):
            s = env.reset(key)

            def body(s, a):
                a = env.unwrapped.expert_action(s) if closed_loop else a
                s = env.step(s, a)
                return s, {"action": a, "qpos": s.pipeline_state.qpos, "obs": s.obs,
                           "reward": s.reward, "done": s.done}
            return s.obs, jax.lax.scan(body, s, actions)[1]
        return run

    dummy = jnp.zeros((BW_STEPS, 4))
    mjx_obs0, mjx = _np(program(mjx_env, True)(KEY, dummy))       # the heuristic, closed loop
    nat_obs0, nat = _np(program(nat_env, False)(KEY, mjx["action"]))  # its actions, natively
    return {"mjx_obs0": mjx_obs0, "mjx": mjx, "nat_obs0": nat_obs0, "nat": nat, "env": nat_env}


def test_bipedal_native_tracks_mjx_jax(bipedal):
    mjx, nat = bipedal["mjx"], bipedal["nat"]
    np.testing.assert_array_equal(bipedal["nat_obs0"], bipedal["mjx_obs0"])   # same reset
    # a real gait start: the hull moves on, the hips swing, nobody falls
    assert mjx["qpos"][-1, 0] - mjx["qpos"][0, 0] > 0.05 and not mjx["done"].any()
    assert np.ptp(mjx["qpos"][:, 4]) > 0.3
    dq = np.abs(nat["qpos"] - mjx["qpos"])
    print(f"\nBipedalWalker native vs MJX-JAX, heuristic actions: max |dqpos| 1 step {dq[0].max():.1e}, "
          f"10 steps {dq[:10].max():.1e}, 1 s {dq.max():.1e}")
    # measured 6e-8, 2.6e-6, 1.4e-4: the motors (clutch frictionloss caps and joint-limit tendon
    # ranges set per step) and the mocap contact slots reach C MuJoCo as they reach MJX
    assert dq[0].max() < 1e-6
    assert dq[:10].max() < 1e-4
    assert dq.max() < 5e-3
    np.testing.assert_allclose(nat["reward"], mjx["reward"], atol=0.02)
    assert not nat["done"].any()


def test_bipedal_native_rows_match_mj_step_on_their_own_models(bipedal):
    """Three envs with different actions in one callback: each row is plain mj_step on a model
    copy holding that env's torque caps and joint-limit ranges, at its contact slots."""
    from walkerjax.envs import bipedal_walker as bw
    env = bipedal["env"].unwrapped
    keys = jax.random.split(jax.random.PRNGKey(1), 3)
    actions = jnp.array([[0.05, -1.0, 0.3, 0.0], [1.0, 0.2, -0.6, 0.9], [0.0, 0.0, 0.0, 0.0]])
    s0 = jax.vmap(env.reset)(keys)
    s1 = _np(jax.jit(jax.vmap(env.step))(s0, actions))

    for i in range(3):
        s = jax.tree.map(lambda x: x[i], s0)
        a = actions[i]
        data0 = env._with_slots(s.pipeline_state, s.info["terrain"])
        target = bw.SPEEDS * jnp.sign(a)
        d0 = bw.fold_rotors(data0, target)
        model = env.step_model(a, data0.qpos)
        m = env.mj_model.__copy__()
        m.dof_frictionloss[:] = np.asarray(model.dof_frictionloss)
        m.tendon_range[:] = np.asarray(model.tendon_range)
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = np.asarray(d0.qpos), np.asarray(d0.qvel)
        d.mocap_pos[:], d.mocap_quat[:] = np.asarray(d0.mocap_pos), np.asarray(d0.mocap_quat)
        d.ctrl[:] = np.asarray(target)
        for _ in range(env.n_substeps):
            mujoco.mj_step(m, d)
        np.testing.assert_allclose(s1.pipeline_state.qpos[i], d.qpos, atol=2e-6)
        np.testing.assert_allclose(s1.pipeline_state.qvel[i], d.qvel, atol=2e-4)
    assert np.abs(np.diff(s1.pipeline_state.qvel[:, 4], axis=0)).min() > 0.1   # rows differ


def test_bipedal_native_refusals_and_blow_ups(bipedal):
    env = bipedal["env"].unwrapped
    s = jax.jit(env.reset)(KEY)
    d = s.pipeline_state
    bad = env.mjx_model.replace(dof_damping=env.mjx_model.dof_damping + 1.0)
    with pytest.raises(ValueError, match="changes 'dof_damping'.*native_model_fields"):
        env.physics_step(d, jnp.zeros(4), model=bad)
    # MuJoCo resets a simulation whose accelerations blow up; the backend returns NaN instead and
    # the env ends the episode as an unstable fall, keeping the last finite state
    wild = s.replace(pipeline_state=d.replace(qvel=d.qvel.at[4].set(1e30)))
    out = jax.jit(env.step)(wild, jnp.zeros(4))
    assert float(out.metrics["unstable"]) == 1.0 and float(out.done) == 1.0
    assert float(out.reward) == -100.0
    assert np.all(np.isfinite(np.asarray(out.pipeline_state.qpos)))


# --- backend="auto" ----------------------------------------------------------------------------------------
def test_auto_backend_picks_native_mujoco_on_a_cpu(tmp_path):
    import json

    from walkerjax.envs import resolve_backend
    assert jax.default_backend() == "cpu"
    for name in ("passive_walker", "go1", "bipedal_walker", "bipedal_walker_hardcore"):
        assert resolve_backend(name) == "mujoco", name
        assert resolve_backend(name, "jax") == "jax"
    assert make_env("go1", backend="auto").unwrapped.backend == "mujoco"
    # options only MJX can run (a model changed per episode) keep it on MJX-JAX
    assert resolve_backend("passive_walker", ramp_jitter=0.1) == "jax"
    assert make_env("passive_walker", backend="auto", friction_jitter=0.2).unwrapped.backend == "jax"
    # the config keeps "auto"; the run records what it resolved to
    cfg = wj.TrainConfig(env="passive_walker", backend="auto", total_steps=128, num_envs=4,
                         rollout_length=8, epochs=1, minibatches=2, segments=1,
                         episode_seconds=0.1, out_dir=str(tmp_path), checkpoint=False)
    res = wj.train(cfg, progress=False)
    assert res.config.backend == "auto"
    assert json.loads((tmp_path / "config.json").read_text())["backend"] == "auto"
    assert json.loads((tmp_path / "run_info.json").read_text())["physics_backend"] == "mujoco"
    assert np.all(np.isfinite(res.metrics["rollout_reward"]))
    from walkerjax.config import ConfigError
    with pytest.raises(ConfigError, match="backend='fastest' is invalid.*'auto'"):
        wj.TrainConfig(env="passive_walker", backend="fastest").validate()

"""Tests for the Go1 env, its MJCF model and the trot prior (CPU, small).

One jitted program serves all the physics checks: a vmapped pair of 10 s rollouts through
``make_env("go1", use_prior=False)``, one holding the standing pose (zero action) and one following
the trot prior open loop (its exact action under the absolute mapping, ``prior_action``).
"""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from walkerjax.envs import make_env
from walkerjax.envs.go1 import Go1, load_model
from walkerjax.experts.trot import LEGS, standing_pose, trot_prior

SECONDS = 10.0


# --- model -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def model():
    return load_model()


def test_mass_and_bodies(model):
    assert model.body_subtreemass[model.body("trunk").id] == pytest.approx(12.743, rel=0.01)
    assert model.body("trunk").mass[0] == pytest.approx(5.204)
    for leg in LEGS:
        assert model.body(f"{leg}_hip").mass[0] == pytest.approx(0.680)
        assert model.body(f"{leg}_thigh").mass[0] == pytest.approx(1.009)
        assert model.body(f"{leg}_calf").mass[0] == pytest.approx(0.195862)
    np.testing.assert_allclose(model.body("FR_hip").pos, [0.1881, -0.04675, 0])
    np.testing.assert_allclose(model.body("RL_hip").pos, [-0.1881, 0.04675, 0])
    np.testing.assert_allclose(model.body("FL_thigh").pos, [0, 0.08, 0])
    np.testing.assert_allclose(model.body("RR_calf").pos, [0, 0, -0.213])
    assert model.geom("FR_foot").size[0] == pytest.approx(0.023)


def test_joints_and_actuators(model):
    assert model.nu == 12 and model.nq == 19 and model.nv == 18
    ranges = {"hip": (-0.863, 0.863), "thigh": (-0.686, 4.501), "calf": (-2.818, -0.888)}
    limits = {"hip": 23.7, "thigh": 23.7, "calf": 35.55}
    for i, (leg, part) in enumerate((leg, part) for leg in LEGS for part in ("hip", "thigh", "calf")):
        joint = model.joint(f"{leg}_{part}_joint")
        assert joint.qposadr[0] == 7 + i
        np.testing.assert_allclose(joint.range, ranges[part])
        assert model.actuator_trnid[i, 0] == joint.id
        np.testing.assert_allclose(model.actuator_ctrlrange[i], ranges[part])
        np.testing.assert_allclose(model.actuator_forcerange[i], (-limits[part], limits[part]))
    assert model.actuator(0).name == "FR_hip" and model.actuator(11).name == "RL_calf"
    kp = model.actuator_gainprm[:, 0]
    np.testing.assert_allclose(model.actuator_biasprm[:, 1], -kp)
    assert np.all((kp >= 30) & (kp <= 120))
    np.testing.assert_allclose(model.key("home").qpos[7:], np.tile([0, 0.9, -1.8], 4))


def test_sim_options_and_contacts(model):
    opt = model.opt
    assert opt.timestep == pytest.approx(0.005)
    assert opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    assert opt.solver == mujoco.mjtSolver.mjSOL_NEWTON and opt.iterations <= 4
    assert opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    colliding = {model.geom(i).name for i in range(model.ngeom)
                 if model.geom_contype[i] or model.geom_conaffinity[i]}
    assert colliding == {"floor"} | {f"{leg}_foot" for leg in LEGS}
    assert model.nmat >= 1                      # mjx.ray needs a material in 3.17
    assert model.camera("track").id >= 0


# --- trot prior ----------------------------------------------------------------------------------
def test_prior_phase_relations():
    f = 1.0
    ts = jnp.linspace(0.0, 2.0, 41)
    q = jax.vmap(trot_prior)(ts).reshape(-1, 4, 3)          # (T, leg, joint), legs FR FL RR RL
    np.testing.assert_allclose(q[0], np.reshape(standing_pose(), (4, 3)), atol=1e-6)
    np.testing.assert_allclose(q[:, 0], q[:, 3], atol=1e-6)    # FR == RL
    np.testing.assert_allclose(q[:, 1], q[:, 2], atol=1e-6)    # FL == RR
    later = jax.vmap(trot_prior)(ts + 0.5 / f).reshape(-1, 4, 3)
    np.testing.assert_allclose(q[:, 0], later[:, 1], atol=1e-5)  # FL lags FR by half a period
    assert np.all(q[..., 0] == 0.0)
    assert np.all(np.abs(q[..., 1] - 0.9) <= 0.3 + 1e-6)
    assert np.all((q[..., 2] <= -1.8 + 1e-6) & (q[..., 2] >= -2.1 - 1e-6))
    # at a quarter period FR swings (thigh back, knee flexed) while FL is in stance
    q4 = np.reshape(trot_prior(0.25), (4, 3))
    np.testing.assert_allclose(q4[0], [0, 1.2, -2.1], atol=1e-5)
    np.testing.assert_allclose(q4[1], [0, 0.6, -1.8], atol=1e-5)
    # the frequency scales time
    np.testing.assert_allclose(trot_prior(0.1, frequency=2.0), trot_prior(0.2), atol=1e-5)


def test_action_mappings():
    residual = Go1(use_prior=True, residual_scale=0.2)
    for t in (0.0, 0.3, 0.55):
        prior = trot_prior(t, thigh_phase=math.pi / 2)   # the env's default: the forward trot
        np.testing.assert_allclose(residual.action_to_ctrl(jnp.zeros(12), t), prior, atol=1e-6)
        ctrl = residual.action_to_ctrl(jnp.full(12, 0.5), t)
        np.testing.assert_allclose(ctrl, prior + 0.1, atol=1e-6)
    seed_prior = Go1(use_prior=True, prior_thigh_phase=0.0)
    np.testing.assert_allclose(seed_prior.action_to_ctrl(jnp.zeros(12), 0.3), trot_prior(0.3), atol=1e-6)
    lo, hi = residual._lo, residual._hi
    assert np.all(residual.action_to_ctrl(jnp.full(12, 100.0), 0.0) <= hi)

    scratch = Go1(use_prior=False)
    np.testing.assert_allclose(scratch.action_to_ctrl(jnp.zeros(12), 0.0), standing_pose(), atol=1e-6)
    np.testing.assert_allclose(scratch.action_to_ctrl(jnp.ones(12), 0.0), hi, atol=1e-6)
    np.testing.assert_allclose(scratch.action_to_ctrl(-jnp.ones(12), 0.0), lo, atol=1e-6)
    a = jax.random.uniform(jax.random.PRNGKey(0), (12,), minval=-1, maxval=1)
    np.testing.assert_allclose(scratch.ctrl_to_action(scratch.action_to_ctrl(a, 0.0), 0.0), a, atol=1e-5)
    shifted = Go1(prior_thigh_phase=math.pi / 2)
    np.testing.assert_allclose(np.reshape(shifted.prior_targets(0.0), (4, 3))[:, 1], [1.2, 0.6, 0.6, 1.2],
                               atol=1e-6)
    # the prior through the absolute mapping reproduces the prior's targets
    q = trot_prior(0.3)
    np.testing.assert_allclose(scratch.action_to_ctrl(scratch.ctrl_to_action(q, 0.3), 0.3), q, atol=1e-5)


# --- physics -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def rollouts():
    env = make_env("go1", use_prior=False, auto_reset=False)
    raw = env.unwrapped
    steps = round(SECONDS / env.dt)

    @jax.jit
    def run(keys, follow_prior):
        def one(key, follow):
            state = env.reset(key)

            def body(s, _):
                action = jnp.where(follow, raw.prior_action(s), jnp.zeros(12))
                s = env.step(s, action)
                q = s.pipeline_state.qpos
                return s, {"x": q[0], "z": q[2], "upz": 1 - 2 * (q[4] ** 2 + q[5] ** 2), "done": s.done,
                           "reward": s.reward, "vx": s.metrics["forward_velocity"],
                           "contacts": raw.foot_contact(s.pipeline_state), "obs": s.obs,
                           "steps": s.info["steps"], "ctrl_step": s.info["ctrl_step"]}

            return state.obs, jax.lax.scan(body, state, None, length=steps)[1]

        return jax.vmap(one)(keys, follow_prior)

    obs0, traj = run(jax.random.split(jax.random.PRNGKey(0), 2), jnp.array([False, True]))
    traj = jax.tree.map(np.asarray, traj)
    return env, np.asarray(obs0), {"stand": jax.tree.map(lambda x: x[0], traj),
                                   "prior": jax.tree.map(lambda x: x[1], traj)}


def test_registry_and_observation(rollouts):
    env, obs0, traj = rollouts
    assert env.episode_length == 1000 and env.dt == pytest.approx(0.05)
    assert env.observation_size == 34 and env.action_size == 12
    assert obs0.shape == (2, 34) and obs0.dtype == np.float32
    assert traj["prior"]["obs"].shape == (200, 34) and traj["prior"]["obs"].dtype == np.float32
    assert np.all(np.isfinite(traj["prior"]["obs"]))
    np.testing.assert_array_equal(traj["prior"]["steps"], np.arange(1, 201))
    np.testing.assert_array_equal(traj["prior"]["ctrl_step"], np.arange(1, 201))
    # obs layout: joint angles first, base quaternion at 24:28
    np.testing.assert_allclose(obs0[:, 0:12], np.tile([0, 0.9, -1.8], (2, 4)), atol=0.051)
    np.testing.assert_allclose(np.linalg.norm(obs0[:, 24:28], axis=1), 1.0, atol=1e-5)


def test_stands_with_zero_action(rollouts):
    stand = rollouts[2]["stand"]
    assert stand["done"].max() == 0.0
    z = stand["z"][40:]                                   # after 2 s
    assert np.all((z > 0.22) & (z < 0.34)), (z.min(), z.max())
    assert np.ptp(z) < 0.01                               # settled, not bouncing
    assert stand["upz"].min() > 0.99
    assert abs(stand["x"][-1]) < 0.1
    assert np.all(stand["contacts"][-20:] == 1.0)         # all four feet down
    # standing still earns the alive bonus plus the tracking term at vx = 0
    expected = 2 * math.exp(-(0.4 / 0.3) ** 2) + 0.5
    np.testing.assert_allclose(stand["reward"][-20:], expected, atol=0.02)


def test_open_loop_prior_trots_without_falling(rollouts):
    prior = rollouts[2]["prior"]
    assert prior["done"].max() == 0.0
    assert prior["z"].min() > 0.18
    assert prior["upz"].min() > 0.9                       # stays upright
    contacts = prior["contacts"][20:]
    assert contacts.mean() < 0.95                         # it steps (the seed's prior mostly with the rear feet)
    assert np.all(contacts.sum(1) >= 1)                   # never airborne for a whole control step
    speed = (prior["x"][-1] - prior["x"][19]) / (SECONDS - 1.0)
    print(f"open-loop trot prior: mean forward speed {speed:+.3f} m/s over 1-10 s")
    # the default prior (thigh phase pi/2) trots forwards at about +0.16 m/s (measured +0.162 on
    # CPU, seed 0); standing still (~0) and the seed's backward-drifting prior (~-0.20) fail this
    assert 0.10 < speed < 0.25, speed


# --- errors and shapes without compiling ---------------------------------------------------------
def test_phase_obs_shapes():
    env = Go1(phase_obs=True)
    assert env.observation_size == 36
    state = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    assert state.obs.shape == (36,) and state.obs.dtype == jnp.float32
    nxt = jax.eval_shape(env.step, state, jax.ShapeDtypeStruct((12,), jnp.float32))
    assert nxt.obs.shape == (36,) and nxt.obs.dtype == jnp.float32
    np.testing.assert_allclose(env.gait_phase(0.25), math.pi / 2, rtol=1e-6)


def test_bad_inputs():
    for hz in (0, 30, 7, 20.5, 400):
        with pytest.raises(ValueError, match="ctrl_hz"):
            Go1(ctrl_hz=hz)
    with pytest.raises(ValueError, match="residual_scale"):
        Go1(residual_scale=-0.1)
    with pytest.raises(ValueError, match="prior_frequency"):
        Go1(prior_frequency=0.0)
    with pytest.raises(ValueError, match="backend"):
        Go1(backend="torch")
    with pytest.raises(ValueError, match="unknown option"):
        make_env("go1", kp=10)
    env = Go1()
    assert env.n_substeps == 10 and Go1(ctrl_hz=50).n_substeps == 4
    state = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    for shape in ((11,), (2, 12), ()):
        with pytest.raises(ValueError, match="shape"):
            jax.eval_shape(env.step, state, jax.ShapeDtypeStruct(shape, jnp.float32))

"""The passive walker's conditions and domain randomisation (CPU, small).

References: native ``mujoco.mj_step`` on a model edited by hand (gravity, friction, torso mass and
inertia set from the episode's drawn values), the same env built with fixed values, and the
uniform distributions the options promise.
"""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from walkerjax.envs import make_env
from walkerjax.envs.passive_walker import XML_PATH, PassiveWalker

JITTER = dict(ramp_jitter=0.08, friction_jitter=0.7, torso_mass_jitter=0.5)
STEPS = 100                        # 0.5 s at 200 Hz: the FSM expert's first steps


def _hand_model(ramp, friction, mass):
    """The walker model edited field by field, independently of load_model."""
    m = mujoco.MjModel.from_xml_path(str(XML_PATH))
    m.opt.gravity[:] = 9.81 * math.sin(ramp), 0.0, -9.81 * math.cos(ramp)
    m.opt.iterations, m.opt.ls_iterations = 4, 8
    m.geom_friction[:, 0] = friction          # every geom's sliding friction is 1 in the XML
    t = m.body("torso").id
    m.body_mass[t] *= mass
    m.body_inertia[t] *= mass
    return m


def _replay(model, qpos0, ctrls, substeps):
    d = mujoco.MjData(model)
    d.qpos[:] = qpos0
    mujoco.mj_forward(model, d)
    out = []
    for c in ctrls:
        d.ctrl[:] = c
        for _ in range(substeps):
            mujoco.mj_step(model, d)
        out.append(d.qpos.copy())
    return np.array(out)


@pytest.fixture(scope="module")
def expert_walk():
    """The FSM expert driving 4 randomised envs for STEPS control steps (MJX, closed loop)."""
    env = make_env("passive_walker", auto_reset=False, **JITTER).unwrapped

    @jax.jit
    def walk(keys):
        s0 = jax.vmap(env.reset)(keys)

        def body(s, _):
            a = jax.vmap(env.expert_action)(s)
            s = jax.vmap(env.step)(s, a)
            return s, (env.action_to_ctrl(a), s.pipeline_state.qpos, s.info["episode_physics"])
        return s0, jax.lax.scan(body, s0, None, length=STEPS)[1]

    s0, (ctrl, qpos, physics) = walk(jax.random.split(jax.random.PRNGKey(7), 4))
    return env, jax.tree.map(np.asarray, (s0, ctrl, qpos, physics))


def test_episode_physics_is_what_native_mujoco_does_with_it(expert_walk):
    """Each env steps on the model its drawn (ramp, friction, torso mass) describe: native MuJoCo
    on a hand-edited model follows the MJX trajectory to float32 rounding, and leaving out any one
    of the three moves native MuJoCo away by far more."""
    env, (s0, ctrl, qpos, physics) = expert_walk
    p = physics[0]
    assert np.all(physics == physics[:1])                          # fixed within the episode
    assert np.abs(p - [0.2, 1.0, 1.0]).min() > 0.01, p              # all three off nominal
    i = int(np.argmax(np.abs(physics[0, :, 1] - 1.0)))             # the env with the widest friction
    p = physics[0, i]
    qpos0 = s0.pipeline_state.qpos[i].astype(np.float64)
    ref = _replay(_hand_model(*p), qpos0, ctrl[:, i], env.n_substeps)
    err = np.abs(qpos[:, i] - ref).max()
    print(f"\nepisode physics {p}: MJX vs native {err:.1e}")
    assert err < 1e-5                                                # measured 2.7e-7
    assert qpos[-1, i, 0] - qpos0[0] > 0.2                         # it walks: contacts matter
    for k, nominal in enumerate([0.2, 1.0, 1.0]):
        q = p.copy()
        q[k] = nominal
        moved = np.abs(_replay(_hand_model(*q), qpos0, ctrl[:, i], env.n_substeps) - ref).max()
        print(f"factor {k} at nominal: moves native by {moved:.1e}")
        assert moved > 1e-3                          # measured 8e-3 (friction) to 0.11 (ramp)


def test_fixed_conditions_build_the_model_they_name():
    """friction_scale / torso_mass_scale / ramp_angle set the MuJoCo model itself (every
    backend): equal to the hand-edited model's fields."""
    env = PassiveWalker(ramp_angle=0.25, friction_scale=0.4, torso_mass_scale=1.3)
    ref = _hand_model(0.25, 0.4, 1.3)
    for field in ("geom_friction", "body_mass", "body_inertia"):
        np.testing.assert_allclose(getattr(env.mj_model, field), getattr(ref, field))
    np.testing.assert_allclose(env.mj_model.opt.gravity, ref.opt.gravity)
    np.testing.assert_allclose(env.mjx_model.body_mass, ref.body_mass, rtol=1e-6)


def test_draws_are_uniform_per_episode_and_redrawn_at_reset():
    """(ramp, friction, mass) uniform in the promised ranges over 4096 resets (mean and spread of
    a uniform); an auto-reset draws new values, which then stay for the episode."""
    env = make_env("passive_walker", episode_seconds=0.02, ramp_angle=0.15, friction_scale=0.8,
                   **JITTER)
    keys = jax.random.split(jax.random.PRNGKey(0), 4096)
    p = np.asarray(jax.jit(jax.vmap(env.reset))(keys).info["episode_physics"])
    lo = np.array([0.15 - 0.08, 1 - 0.7, 1 - 0.5])
    hi = np.array([0.15 + 0.08, 1 + 0.7, 1 + 0.5])
    assert np.all(p >= lo) and np.all(p <= hi)
    assert np.all(np.abs(p.mean(0) - (lo + hi) / 2) < 0.02 * (hi - lo)), p.mean(0)
    np.testing.assert_allclose(p.std(0), (hi - lo) / math.sqrt(12), rtol=0.05)
    # the friction jitter is relative to the built model (friction_scale is in mj_model already)
    assert env.mj_model.geom_friction[0, 0] == pytest.approx(0.8)

    @jax.jit
    def roll(s):
        def body(s, _):
            s = jax.vmap(env.step)(s, jnp.zeros((s.obs.shape[0], 3)))
            return s, (s.info["episode_physics"], s.done)
        return jax.lax.scan(body, s, None, length=8)[1]

    phys, done = jax.tree.map(np.asarray, roll(jax.jit(jax.vmap(env.reset))(keys[:4])))
    # 0.02 s = 4 control steps; the state after step 4 is already the next episode's reset
    assert done[3].all() and done[7].all() and not done[:3].any()
    assert np.all(phys[:3] == phys[:1]) and np.all(phys[3:7] == phys[3:4])
    assert np.all(phys[3] != phys[0])


def test_pushes_kick_the_torso_as_often_and_as_hard_as_asked():
    """push_speed=0.4, push_interval=0.05 s (p = 0.1 per 5 ms step): kicks in 10 % of steps,
    uniform in +-0.4 m/s; a pushed step equals the unpushed env's step from the kicked state."""
    # native MuJoCo (pushes act on every backend) compiles in a fraction of MJX's time
    pushed = make_env("passive_walker", auto_reset=False, push_speed=0.4, push_interval=0.05,
                      backend="mujoco")
    plain = make_env("passive_walker", auto_reset=False, backend="mujoco")
    n = 1024
    keys = jax.random.split(jax.random.PRNGKey(1), n)
    s0 = jax.jit(jax.vmap(pushed.reset))(keys)
    s1 = jax.jit(jax.vmap(pushed.step))(s0, jnp.zeros((n, 3)))
    kick = np.asarray(s1.info["push"])
    hit = kick != 0
    assert abs(hit.mean() - 0.1) < 0.03                         # 3 binomial sigmas
    assert np.abs(kick).max() <= 0.4 and abs(np.abs(kick[hit]).mean() - 0.2) < 0.035
    kicked = s0.pipeline_state.replace(qvel=s0.pipeline_state.qvel.at[:, 0].add(kick))
    ref0 = jax.jit(jax.vmap(plain.reset))(keys)
    ref1 = jax.jit(jax.vmap(plain.step))(ref0.replace(pipeline_state=kicked), jnp.zeros((n, 3)))
    np.testing.assert_array_equal(s1.pipeline_state.qpos, ref1.pipeline_state.qpos)
    assert np.abs(np.asarray(s1.pipeline_state.qvel - ref0.pipeline_state.qvel)[hit, 0]).min() > 0


def test_bad_condition_options_are_refused():
    for bad, match in [(dict(ramp_jitter=0.3), "ramp_jitter"), (dict(friction_jitter=1.0), "fraction"),
                       (dict(torso_mass_scale=0.0), "torso_mass_scale"),
                       (dict(push_interval=0.0), "push_interval"),
                       (dict(ramp_jitter=0.05, backend="mujoco"), "backend='mujoco'")]:
        with pytest.raises(ValueError, match=match):
            PassiveWalker(**bad)


def test_conditions_are_sweep_axes():
    """Conditions are env options, so `sweep` takes them as grid axes (`env.NAME`): each value is
    its own compiled program, seeds of one value share it; configs refuse a bad value up front."""
    from walkerjax.config import ConfigError, TrainConfig
    from walkerjax.sweep import expand_grid

    jobs = expand_grid(TrainConfig(), {"env.ramp_jitter": [0.0, 0.04], "seed": [0, 1]})
    assert [(j[1].env_overrides["ramp_jitter"], j[1].seed) for j in jobs] == [
        (0.0, 0), (0.0, 1), (0.04, 0), (0.04, 1)]
    assert len({j[1].static_key() for j in jobs}) == 2
    with pytest.raises(ConfigError, match="env.ramp_jitter"):
        TrainConfig(env_overrides={"ramp_jitter": 0.5}).validate().check_env()

"""Unitree Go1 trotting forward at a target speed, in MJX, with an optional open-loop trot prior.

Model (``assets/go1.xml``): the Go1's published masses, centres of mass, inertias, link offsets and
joint ranges (trunk 5.204 kg; hip 0.680, thigh 1.009, calf 0.196 kg per leg; 12.743 kg in all;
thigh and calf 0.213 m) with primitive geoms instead of meshes. Only the four foot spheres
(r 0.023) touch the floor (condim 3, friction 1, priority 1). Position servos kp 80 with joint
damping 3 as the D term (armature 0.01, frictionloss 0.05), torque limits 23.7 N m (abduction,
hip) and 35.55 N m (knee), control ranges = joint ranges. Physics at 200 Hz (Euler, eulerdamp
off, Newton 3 iterations / 6 line-search steps, pyramidal cone); ``ctrl_hz`` (default 20 Hz) sets
the control decimation. The gains were chosen on the open-loop prior (native MuJoCo, 20 s, 6-12
seeds): with weak damping (kp 50-60 / damping <= 1.5, kp 35 / damping <= 1) it pitches up, spins
and flips over in most seeds; kp 35 / damping 1.5-2 survives but sags to a 0.21 m trunk height;
kp 80 / damping 3 trots in every seed with under 0.2 rad of yaw drift and nearly seed-independent
speed, and the standing pose settles at a trunk height of about 0.27 m.

Observation (34): 12 joint angles, 12 joint velocities, base quaternion (w, x, y, z), base linear
velocity (world frame, ``qvel[0:3]``) and base angular velocity (``qvel[3:6]``, MuJoCo's free-joint
convention: body frame). With ``phase_obs=True`` the (sin, cos) of the gait phase 2 pi f t at the
time the next action applies are appended (36).

Action (12) in [-1, 1] (clipped), actuator order (FR, FL, RR, RL) x (abduction, thigh, calf):
- ``use_prior=True`` (residual): ``ctrl = clip(trot_prior(t) + residual_scale * a, ctrl range)``.
- ``use_prior=False`` (from scratch): absolute joint targets, piecewise linear about the standing
  pose ``q0``: ``a = 0`` -> ``q0``, ``a = +1`` -> upper joint limit, ``a = -1`` -> lower limit, so
  zero action stands and the full range is reachable without clipping.
``t`` is the time of the control step, ``info["ctrl_step"] * dt`` (also in ``info["time"]``), reset
to 0 with the episode. The prior is :func:`walkerjax.experts.trot.trot_prior` at ``prior_frequency``;
``prior_thigh_phase`` is passed on as its ``thigh_phase``; the default pi/2 is a clean trot forwards
at about +0.16-0.17 m/s open loop (zero residual). ``prior_thigh_phase=0`` is the seed project's
literal prior, which does not fall but drifts backwards at about -0.20 m/s with the front feet
dragging (see the trot module's docstring), so it is a poor base for a residual policy.

Reward: ``2 exp(-(vx - target_speed)^2 / 0.3^2) + 0.5`` with ``vx`` the base's mean forward (world
x) velocity over the control step. Termination: base height ``qpos[2] < min_base_height``.
Reset: home pose (trunk at z 0.30, feet about 1 cm above the floor, each leg (0, 0.9, -1.8)) plus
U(+-``reset_noise``) on the joints and U(+-0.1) rad/s on the joint velocities.
Metrics: ``x_position`` (base x), ``forward_velocity`` (vx), ``base_height``.
Backends: MJX (``"jax"``, ``"warp"``) or native MuJoCo (``"mujoco"``, ``mujoco_threads`` CPU
threads, 0: all); the env reads qpos, qvel and the foot geoms' positions (``geom_xpos``).
"""

from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco

from walkerjax.envs.base import MjxEnv, State
from walkerjax.experts import trot

XML_PATH = Path(__file__).parent / "assets" / "go1.xml"
PHYSICS_HZ = 200
LEGS = trot.LEGS
FOOT_RADIUS = 0.023
TRACKING_WEIGHT = 2.0
TRACKING_SIGMA = 0.3
ALIVE_BONUS = 0.5
JOINT_VEL_NOISE = 0.1
CONTACT_TOLERANCE = 0.005   # a foot is "in contact" when its sphere bottom is within this of the floor


def load_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(XML_PATH))


class Go1(MjxEnv):
    """Go1 forward-speed task with an optional trot-prior residual; see the module docstring."""

    derived_fields = ("geom_xpos",)   # foot heights and contacts (diagnostics, evaluation)
    supports_native = True
    metric_names = ("x_position", "forward_velocity", "base_height")

    def __init__(self, ctrl_hz: int = 20, use_prior: bool = True, residual_scale: float = 0.2,
                 prior_frequency: float = 1.0, target_speed: float = 0.4, phase_obs: bool = False,
                 reset_noise: float = 0.05, min_base_height: float = 0.10, backend: str = "jax",
                 warp_worlds: int = 1024,
                 prior_thigh_phase: float = math.pi / 2, mujoco_threads: int = 0):
        if (isinstance(ctrl_hz, bool) or not float(ctrl_hz).is_integer()
                or not 1 <= ctrl_hz <= PHYSICS_HZ or PHYSICS_HZ % int(ctrl_hz)):
            raise ValueError(f"ctrl_hz={ctrl_hz!r} must be an integer that divides the {PHYSICS_HZ} Hz "
                             "physics rate, e.g. 10, 20, 25, 40, 50, 100 or 200")
        ctrl_hz = int(ctrl_hz)
        if residual_scale < 0:
            raise ValueError(f"residual_scale must be >= 0, got {residual_scale}")
        if not prior_frequency > 0:
            raise ValueError(f"prior_frequency must be > 0 Hz, got {prior_frequency}")
        if not math.isfinite(target_speed):
            raise ValueError(f"target_speed must be finite, got {target_speed}")
        if reset_noise < 0:
            raise ValueError(f"reset_noise must be >= 0, got {reset_noise}")
        if not 0.0 <= min_base_height < 0.3:
            raise ValueError(f"min_base_height={min_base_height} m is out of range [0, 0.3)")
        model = load_model()
        # Constraint rows bound for Warp: 4 feet x 4 pyramidal rows + frictionloss + joint limits.
        njmax = 4 * 4 + int((model.dof_frictionloss > 0).sum()) + int(model.jnt_limited.sum())
        super().__init__(model, n_substeps=PHYSICS_HZ // ctrl_hz, backend=backend,
                         naconmax_per_env=4, njmax=njmax, warp_worlds=warp_worlds,
                         mujoco_threads=mujoco_threads)
        self.use_prior = bool(use_prior)
        self.residual_scale = float(residual_scale)
        self.prior_frequency = float(prior_frequency)
        self.prior_thigh_phase = float(prior_thigh_phase)
        self.target_speed = float(target_speed)
        self.phase_obs = bool(phase_obs)
        self.reset_noise = float(reset_noise)
        self.min_base_height = float(min_base_height)
        self._foot_geoms = jnp.asarray([model.geom(f"{leg}_foot").id for leg in LEGS])
        self._qpos0 = jnp.asarray(model.key("home").qpos, jnp.float32)
        self._lo = jnp.asarray(model.actuator_ctrlrange[:, 0], jnp.float32)
        self._hi = jnp.asarray(model.actuator_ctrlrange[:, 1], jnp.float32)
        self._stand = trot.standing_pose()

    action_size = 12

    @property
    def observation_size(self) -> int:
        return 36 if self.phase_obs else 34

    # --- API -----------------------------------------------------------------------------------
    def reset(self, key: jax.Array) -> State:
        k_q, k_v = jax.random.split(key)
        noise = jax.random.uniform(k_q, (12,), minval=-self.reset_noise, maxval=self.reset_noise)
        qpos = self._qpos0.at[7:].add(noise)
        qvel = jnp.zeros(self.mj_model.nv).at[6:].set(
            jax.random.uniform(k_v, (12,), minval=-JOINT_VEL_NOISE, maxval=JOINT_VEL_NOISE))
        data = self.make_data(qpos, qvel)
        step0 = jnp.zeros((), jnp.int32)
        zero = jnp.zeros(())
        metrics = {"x_position": data.qpos[0], "forward_velocity": zero, "base_height": data.qpos[2]}
        return State(pipeline_state=data, obs=self._obs(data, step0), reward=zero, done=zero,
                     metrics=metrics, info={"ctrl_step": step0, "time": zero})

    def step(self, state: State, action: jax.Array) -> State:
        if action.shape != (self.action_size,):
            raise ValueError(f"go1 expects an action of shape ({self.action_size},) per env, got "
                             f"{action.shape}; batch envs with jax.vmap or VmapWrapper")
        k = state.info["ctrl_step"]
        data0 = state.pipeline_state
        data, _ = self.physics_step(data0, self.action_to_ctrl(action, self.time_of(k)))
        vx = (data.qpos[0] - data0.qpos[0]) / self.dt
        reward = (TRACKING_WEIGHT * jnp.exp(-jnp.square(vx - self.target_speed) / TRACKING_SIGMA ** 2)
                  + ALIVE_BONUS)
        done = (data.qpos[2] < self.min_base_height).astype(jnp.float32)
        metrics = dict(state.metrics, x_position=data.qpos[0], forward_velocity=vx,
                       base_height=data.qpos[2])
        k = k + 1
        info = dict(state.info, ctrl_step=k, time=self.time_of(k))
        return state.replace(pipeline_state=data, obs=self._obs(data, k), reward=reward, done=done,
                             metrics=metrics, info=info)

    # --- action mapping and the prior ------------------------------------------------------------
    def time_of(self, ctrl_step: jax.Array) -> jax.Array:
        """Time [s] at the start of control step ``ctrl_step``."""
        return jnp.asarray(ctrl_step, jnp.float32) * self.dt

    def prior_targets(self, t) -> jax.Array:
        """The trot prior's (12,) joint targets at time ``t`` [s] (clipped to the ctrl ranges)."""
        q = trot.trot_prior(t, self.prior_frequency, thigh_phase=self.prior_thigh_phase)
        return jnp.clip(q, self._lo, self._hi)

    def gait_phase(self, t) -> jax.Array:
        """The prior's gait phase 2 pi f t [rad] (the FR leg's) at time ``t``."""
        return 2.0 * jnp.pi * self.prior_frequency * jnp.asarray(t, jnp.float32)

    def action_to_ctrl(self, action: jax.Array, t) -> jax.Array:
        """Actuator targets for ``action`` at time ``t``; see the module docstring."""
        a = jnp.clip(action, -1.0, 1.0)
        if self.use_prior:
            return jnp.clip(self.prior_targets(t) + self.residual_scale * a, self._lo, self._hi)
        span = jnp.where(a >= 0, self._hi - self._stand, self._stand - self._lo)
        return jnp.clip(self._stand + a * span, self._lo, self._hi)

    def ctrl_to_action(self, ctrl: jax.Array, t) -> jax.Array:
        """The action in [-1, 1] that gives ``ctrl`` at time ``t`` (clipped where out of reach)."""
        if self.use_prior:
            if self.residual_scale == 0:
                return jnp.zeros_like(ctrl)
            a = (ctrl - self.prior_targets(t)) / self.residual_scale
        else:
            d = ctrl - self._stand
            a = jnp.where(d >= 0, d / (self._hi - self._stand), d / (self._stand - self._lo))
        return jnp.clip(a, -1.0, 1.0)

    def prior_action(self, state: State) -> jax.Array:
        """The action that follows the trot prior exactly at ``state`` (zeros with ``use_prior``)."""
        t = self.time_of(state.info["ctrl_step"])
        if self.use_prior:
            return jnp.zeros(self.action_size)
        return self.ctrl_to_action(self.prior_targets(t), t)

    expert_action = prior_action

    # --- diagnostics ---------------------------------------------------------------------------
    def foot_heights(self, data) -> jax.Array:
        """(4,) heights of the foot-sphere centres, legs FR, FL, RR, RL."""
        return data.geom_xpos[self._foot_geoms, 2]

    foot_contact_height = FOOT_RADIUS + CONTACT_TOLERANCE   # foot-centre height of "in contact" [m]

    def foot_contact(self, data) -> jax.Array:
        """(4,) 1.0 where a foot touches the floor (sphere bottom within 5 mm of it), FR, FL, RR, RL."""
        return (self.foot_heights(data) < self.foot_contact_height).astype(jnp.float32)


    def _obs(self, data, ctrl_step) -> jax.Array:
        q, v = data.qpos, data.qvel
        parts = [q[7:19], v[6:18], q[3:7], v[0:3], v[3:6]]
        if self.phase_obs:
            phase = self.gait_phase(self.time_of(ctrl_step))
            parts.append(jnp.stack([jnp.sin(phase), jnp.cos(phase)]))
        return jnp.concatenate(parts).astype(jnp.float32)

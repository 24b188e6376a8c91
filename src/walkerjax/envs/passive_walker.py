"""The passive walker: a planar compass-gait biped on a virtual ramp, in MJX.

Model (``assets/passive_walker.xml``): torso sphere (r 0.1, 5 kg) on slide-x, slide-z and a pitch
hinge; two thigh capsules (r 0.05, half-length 0.5, 1 kg), the left fixed to the torso, the right on
the hip hinge; prismatic knees (+-0.3 m) with sphere feet (r 0.05, 0.1 kg); position servos hip
kp 5 / kv 1 (+-0.5 rad) and knees kp 1000 / kv 100 (+-0.3 m); 1 ms physics. The ramp is gravity
tilted by ``ramp_angle`` (0.2 rad = 11.5 deg) about y, so "downhill" is +x on a level floor.

Solver: Newton with ``iterations=4`` and ``ls_iterations=8`` (MuJoCo's defaults are 100 / 50).
With two sphere-plane contacts Newton converges in a couple of iterations, so the cheaper settings
keep trajectories on top of native MuJoCo at default settings (``tests/test_passive_walker.py``
checks both) while making batched MJX several times faster.

Observation (11): torso height, pitch, forward and vertical linear velocity, pitch rate, hip angle,
both knee positions, and the three joint velocities. No absolute x.
Action (3) in [-1, 1]: hip, left knee, right knee targets, scaled to the control ranges.
Reward: ``reward_scale * dx`` (forward progress of the torso in the control step) + ``alive_bonus``.
Reset: mid-stride (hip -0.5 rad) plus uniform joint noise of +-``reset_noise``.
Termination: torso below ``min_torso_height`` or ``|pitch| > max_pitch``.

Conditions and domain randomisation (env options; all off by default): ``friction_scale``
multiplies every geom's sliding friction (the feet's and the floor's; MuJoCo takes the larger of
the two), ``torso_mass_scale`` the torso's mass and inertia. Per episode (drawn at reset, so
every auto-reset draws anew) the ramp angle is uniform in ``ramp_angle +- ramp_jitter``, the
friction scale in ``friction_scale * (1 +- friction_jitter)`` and the torso mass scale in
``torso_mass_scale * (1 +- torso_mass_jitter)``; ``info["episode_physics"]`` holds the episode's
(ramp angle, friction scale, torso mass scale) relative to the built model, and each step runs
on a model with them (MJX backends only: the native backend steps one shared model). Pushes:
with ``push_speed > 0`` the torso's forward velocity jumps by a uniform kick in
``+-push_speed`` m/s at random control steps, on average every ``push_interval`` seconds (a
velocity kick, like Playground's pushes, applied before the step's physics; ``info["push"]``
is this step's kick, 0 without one; on every backend).

Backends: MJX (``"jax"``, ``"warp"``) or native MuJoCo (``"mujoco"``, ``mujoco_threads`` CPU
threads, 0: all). The env reads qpos, qvel and body positions (``xpos``, the feet's heights for the
FSM expert, tracked after every physics substep; on the native backend from recorded substeps,
see :mod:`walkerjax.envs.native`).
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from walkerjax.envs.base import MjxEnv, State
from walkerjax.experts import passive_walker_fsm as fsm

XML_PATH = Path(__file__).parent / "assets" / "passive_walker.xml"
PHYSICS_HZ = 1000
HIP = 4              # qpos index of the hip hinge (qpos: x, z, pitch, left knee, hip, right knee)
INITIAL_HIP = -0.5   # reset mid-stride, right leg behind, so the first step starts at once
TORSO_HEIGHT0 = 1.3  # torso body height in the model; its z = TORSO_HEIGHT0 + qpos[1] (current, unlike xpos)


def load_model(ramp_angle: float = 0.2, iterations: int = 4, ls_iterations: int = 8,
               friction_scale: float = 1.0, torso_mass_scale: float = 1.0) -> mujoco.MjModel:
    """The walker's MjModel with the ramp's gravity tilt, the solver settings, and every geom's
    sliding friction and the torso's mass and inertia scaled."""
    model = mujoco.MjModel.from_xml_path(str(XML_PATH))
    model.opt.gravity[:] = gravity(ramp_angle)
    model.opt.iterations = iterations
    model.opt.ls_iterations = ls_iterations
    model.geom_friction[:, 0] *= friction_scale
    torso = model.body("torso").id
    model.body_mass[torso] *= torso_mass_scale
    model.body_inertia[torso] *= torso_mass_scale
    return model


def gravity(ramp_angle):
    """Gravity tilted by ``ramp_angle`` about y: a level floor that acts as a ramp down +x
    (float64 numpy for a Python number, JAX for a traced angle)."""
    xp = np if isinstance(ramp_angle, (int, float)) else jnp
    return 9.81 * xp.stack([xp.sin(ramp_angle), xp.zeros_like(ramp_angle), -xp.cos(ramp_angle)])


class PassiveWalker(MjxEnv):
    """Planar compass-gait walker; see the module docstring for the model and the task."""

    derived_fields = ("xpos",)   # foot heights, for the FSM expert and the evaluation
    supports_native = True
    mjx_only_options = ("ramp_jitter", "friction_jitter", "torso_mass_jitter")   # per-episode models

    def __init__(self, ctrl_hz: int = 200, reward_scale: float = 1.0, alive_bonus: float = 0.0,
                 ramp_angle: float = 0.2, reset_noise: float = 0.02, min_torso_height: float = 0.9,
                 max_pitch: float = 0.8, iterations: int = 4, ls_iterations: int = 8,
                 backend: str = "jax", warp_worlds: int = 1024, expert: fsm.FsmParams = fsm.FsmParams(),
                 mujoco_threads: int = 0, friction_scale: float = 1.0, torso_mass_scale: float = 1.0,
                 ramp_jitter: float = 0.0, friction_jitter: float = 0.0,
                 torso_mass_jitter: float = 0.0, push_speed: float = 0.0, push_interval: float = 2.0):
        if not 50 <= ctrl_hz <= PHYSICS_HZ:
            raise ValueError(f"ctrl_hz={ctrl_hz} is out of range: use 50..{PHYSICS_HZ} Hz")
        substeps = PHYSICS_HZ / ctrl_hz
        if abs(substeps - round(substeps)) > 1e-9:
            raise ValueError(f"ctrl_hz={ctrl_hz} does not divide the {PHYSICS_HZ} Hz physics rate; "
                             "use e.g. 50, 100, 125, 200, 250, 500 or 1000")
        if not 0.0 <= ramp_angle < 0.6:
            raise ValueError(f"ramp_angle={ramp_angle} rad is out of range [0, 0.6)")
        if reset_noise < 0:
            raise ValueError(f"reset_noise must be >= 0, got {reset_noise}")
        if iterations < 1 or ls_iterations < 1:
            raise ValueError("iterations and ls_iterations must be >= 1")
        if not (0 <= ramp_jitter and 0 <= ramp_angle - ramp_jitter and ramp_angle + ramp_jitter < 0.6):
            raise ValueError(f"ramp_jitter={ramp_jitter} must be >= 0 and keep ramp_angle +- "
                             f"ramp_jitter ({ramp_angle} +- {ramp_jitter}) in [0, 0.6) rad")
        for name, scale, jitter in (("friction", friction_scale, friction_jitter),
                                    ("torso_mass", torso_mass_scale, torso_mass_jitter)):
            if not scale > 0:
                raise ValueError(f"{name}_scale must be > 0, got {scale}")
            if not 0 <= jitter < 1:
                raise ValueError(f"{name}_jitter={jitter} is a fraction of the scale: use [0, 1)")
        if push_speed < 0 or not push_interval > 0:
            raise ValueError(f"push_speed must be >= 0 and push_interval > 0 s, got {push_speed}, "
                             f"{push_interval}")
        self._jitter = (float(ramp_jitter), float(friction_jitter), float(torso_mass_jitter))
        if backend == "mujoco" and any(self._jitter):
            raise ValueError("ramp_jitter, friction_jitter and torso_mass_jitter change the model "
                             "per episode, which backend='mujoco' cannot; use backend='jax' or "
                             "'warp' (friction_scale, torso_mass_scale and pushes work on all)")
        model = load_model(ramp_angle, iterations, ls_iterations, friction_scale, torso_mass_scale)
        super().__init__(model, n_substeps=round(substeps), backend=backend,
                         naconmax_per_env=4, njmax=16, warp_worlds=warp_worlds,
                         mujoco_threads=mujoco_threads)
        self.ramp_angle = float(ramp_angle)
        self.push_speed, self.push_interval = float(push_speed), float(push_interval)
        self.reward_scale = reward_scale
        self.alive_bonus = alive_bonus
        self.reset_noise = reset_noise
        self.min_torso_height = min_torso_height
        self.max_pitch = max_pitch
        self.expert_params = expert
        self.foot_contact_height = expert.contact_height   # the FSM's own contact rule
        self._torso = model.body("torso").id
        self._left_foot = model.body("left_foot").id
        self._right_foot = model.body("right_foot").id
        lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
        self._ctrl_mid = jnp.asarray((hi + lo) / 2, jnp.float32)
        self._ctrl_half = jnp.asarray((hi - lo) / 2, jnp.float32)

    observation_size = 11
    action_size = 3

    # --- API -----------------------------------------------------------------------------------
    def reset(self, key: jax.Array) -> State:
        # the joint noise from key itself, as before randomisation existed (same resets, same runs)
        k_physics, k_push = jax.random.fold_in(key, 1), jax.random.fold_in(key, 2)
        noise = jax.random.uniform(key, (4,), minval=-self.reset_noise, maxval=self.reset_noise)
        qpos = jnp.zeros(self.mj_model.nq).at[HIP].set(INITIAL_HIP).at[2:].add(noise)
        data = self.make_data(qpos, jnp.zeros(self.mj_model.nv))
        modes = self._track(data, fsm.initial_modes())
        zero = jnp.zeros(())
        info = {"fsm": modes}
        if any(self._jitter):
            u = jax.random.uniform(k_physics, (3,), minval=-1.0, maxval=1.0) * jnp.array(self._jitter)
            info["episode_physics"] = jnp.array([self.ramp_angle, 1.0, 1.0]) + u
        if self.push_speed > 0:
            info["push_key"], info["push"] = k_push, zero
        return State(pipeline_state=data, obs=self._obs(data), reward=zero, done=zero,
                     metrics={"x_position": data.qpos[0], "forward_velocity": zero}, info=info)

    def step(self, state: State, action: jax.Array) -> State:
        if action.shape != (self.action_size,):
            raise ValueError(f"passive_walker expects an action of shape ({self.action_size},) per "
                             f"env, got {action.shape}; batch envs with jax.vmap or VmapWrapper")
        data0, info = state.pipeline_state, dict(state.info)
        if self.push_speed > 0:
            data0, info["push"], info["push_key"] = self._push(data0, info["push_key"])
        model = self._episode_model(info["episode_physics"]) if any(self._jitter) else None
        data, modes = self.physics_step(data0, self.action_to_ctrl(action), self._track,
                                        info["fsm"], model=model)
        dx = data.qpos[0] - data0.qpos[0]
        reward = self.reward_scale * dx + self.alive_bonus
        z, pitch = TORSO_HEIGHT0 + data.qpos[1], data.qpos[2]
        done = ((z < self.min_torso_height) | (jnp.abs(pitch) > self.max_pitch)).astype(jnp.float32)
        metrics = dict(state.metrics, x_position=data.qpos[0], forward_velocity=dx / self.dt)
        return state.replace(pipeline_state=data, obs=self._obs(data), reward=reward, done=done,
                             metrics=metrics, info=dict(info, fsm=modes))

    # --- helpers -------------------------------------------------------------------------------
    def _episode_model(self, physics: jax.Array):
        """The MJX model for the episode's (ramp angle, friction scale, torso mass scale)."""
        ramp, friction, mass = physics[0], physics[1], physics[2]
        m, t = self.mjx_model, self._torso
        return m.tree_replace({"opt.gravity": gravity(ramp),
                               "geom_friction": m.geom_friction.at[:, 0].multiply(friction),
                               "body_mass": m.body_mass.at[t].multiply(mass),
                               "body_inertia": m.body_inertia.at[t].multiply(mass)})

    def _push(self, data, key):
        """A uniform +-push_speed kick to the torso's forward velocity, with probability
        dt / push_interval this control step; returns (data, the kick [m/s], the next key)."""
        key, k_when, k_size = jax.random.split(key, 3)
        kick = jnp.where(jax.random.uniform(k_when) < self.dt / self.push_interval,
                         jax.random.uniform(k_size, minval=-self.push_speed, maxval=self.push_speed),
                         0.0)
        return data.replace(qvel=data.qvel.at[0].add(kick)), kick, key
    def action_to_ctrl(self, action: jax.Array) -> jax.Array:
        return self._ctrl_mid + self._ctrl_half * jnp.clip(action, -1.0, 1.0)

    def ctrl_to_action(self, ctrl: jax.Array) -> jax.Array:
        return (ctrl - self._ctrl_mid) / self._ctrl_half

    def expert_action(self, state: State) -> jax.Array:
        """The FSM expert's action in [-1, 1] at this state (from the modes the env tracks)."""
        return self.ctrl_to_action(fsm.mode_controls(state.info["fsm"], self.expert_params))

    def foot_heights(self, data) -> jax.Array:
        return jnp.stack([data.xpos[self._left_foot, 2], data.xpos[self._right_foot, 2]])

    def _track(self, data, modes):
        lz, rz = self.foot_heights(data)
        return fsm.update_modes(modes, lz, rz, data.qpos[2], data.qpos[4], self.expert_params)

    def _obs(self, data) -> jax.Array:
        q, v = data.qpos, data.qvel   # q: x, z, pitch, left knee, hip, right knee
        return jnp.stack([TORSO_HEIGHT0 + q[1], q[2], v[0], v[1], v[2],
                          q[4], q[3], q[5], v[4], v[3], v[5]])

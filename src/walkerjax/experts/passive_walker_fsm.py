"""Finite-state-machine expert for the passive walker, as pure JAX functions.

The FSM has three binary modes: the hip mode (which leg swings) and one mode per knee
(stance or retracted). Mode transitions are event driven (a foot lands, a leg passes an angle)
and are evaluated after every 1 ms physics step inside the environment, which carries the modes
in ``state.info["fsm"]``; the expert's action is a function of the modes alone. Because the modes
are tracked along *any* trajectory, the expert label of a state visited by a learning policy is
available inside the training loop (``expert_action(state)``).

Rules (after the original FSM; targets and thresholds tuned by search on native MuJoCo, where they
walk 100 of 100 seeded 10 s episodes at about 1.7 m/s):
- hip: while the right leg swings, switch to the left swinging when the right foot lands and the
  left (stance) leg has rotated behind the hip by ``switch_angle``; symmetrically for the left.
- knee: a knee retracts when the *other* foot lands and its own leg is behind the hip; it extends
  again once its leg has swung forward past ``extend_angle``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

# Mode values.
LEFT_SWING, RIGHT_SWING = 0, 1
STANCE, RETRACT = 0, 1


@dataclasses.dataclass(frozen=True)
class FsmParams:
    """Targets (in physical units) and switching thresholds of the expert."""

    hip_swing: float = 0.45         # hip target magnitude [rad]; +: right leg forward
    knee_stance: float = 0.25       # knee target in stance [m]: a long stance leg
    knee_retract: float = -0.2      # knee target while retracted [m]
    contact_height: float = 0.05    # a foot is "down" when its centre is below this height [m]
    switch_angle: float = 0.1       # stance leg angle (+: foot ahead of hip) below which a step completes [rad]
    extend_angle: float = 0.05      # a retracted leg extends once its angle exceeds this [rad]


def initial_modes() -> jax.Array:
    """(hip, left knee, right knee): the right leg swings first, both knees in stance."""
    return jnp.array([RIGHT_SWING, STANCE, STANCE], jnp.int32)


def leg_angles(pitch: jax.Array, hip: jax.Array) -> tuple[jax.Array, jax.Array]:
    """World angles of the left and right legs, positive when the foot is ahead of the hip.

    The left thigh is fixed to the torso (angle = -pitch); the right one hangs from the hip hinge,
    whose axis is -y (angle = hip - pitch).
    """
    return -pitch, hip - pitch


def update_modes(modes: jax.Array, left_foot_z, right_foot_z, pitch, hip,
                 params: FsmParams = FsmParams()) -> jax.Array:
    """One FSM transition from the current signals."""
    ang_l, ang_r = leg_angles(pitch, hip)
    hip_mode, lk, rk = modes[0], modes[1], modes[2]
    left_down = left_foot_z < params.contact_height
    right_down = right_foot_z < params.contact_height
    right_lands = right_down & (ang_l < params.switch_angle)   # left leg is now the trailing leg
    left_lands = left_down & (ang_r < params.switch_angle)
    hip_mode = jnp.where((hip_mode == RIGHT_SWING) & right_lands, LEFT_SWING,
                         jnp.where((hip_mode == LEFT_SWING) & left_lands, RIGHT_SWING, hip_mode))
    lk = jnp.where((lk == STANCE) & right_lands, RETRACT,
                   jnp.where((lk == RETRACT) & (ang_l > params.extend_angle), STANCE, lk))
    rk = jnp.where((rk == STANCE) & left_lands, RETRACT,
                   jnp.where((rk == RETRACT) & (ang_r > params.extend_angle), STANCE, rk))
    return jnp.stack([hip_mode, lk, rk]).astype(jnp.int32)


def mode_controls(modes: jax.Array, params: FsmParams = FsmParams()) -> jax.Array:
    """Physical actuator targets (hip [rad], left knee [m], right knee [m]) for the given modes."""
    hip = jnp.where(modes[0] == RIGHT_SWING, params.hip_swing, -params.hip_swing)
    knee = jnp.where(modes[1:] == RETRACT, params.knee_retract, params.knee_stance)
    return jnp.concatenate([hip[None], knee])

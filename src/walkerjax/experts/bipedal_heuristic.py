"""Gymnasium's BipedalWalker heuristic controller (``BipedalWalkerHeuristics``) as a pure JAX function.

The controller is a three-mode gait machine over the 24-D BipedalWalker observation. One leg is
the *moving* leg, the other the *supporting* leg:

1. STAY_ON_ONE_LEG: swing the moving leg forward and up (hip 1.1, knee -0.6) while the supporting
   knee straightens by 0.03 per step (0.06 when ``vx_obs > 0.29``), capped at 0.1. Once the
   supporting hip angle drops below 0.10 (the supporting leg is behind the body), go to 2.
2. PUT_OTHER_DOWN: bring the moving leg down (hip 0.1, knee 0.1). When its foot touches the ground,
   remember that knee's observed angle (capped at 0.1) as the new supporting knee angle and go to 3.
3. PUSH_OFF: hold the moving knee at that angle and extend the supporting knee (target 1.0). When
   the supporting knee passes 0.88 or ``vx_obs > 1.2 * 0.29``, swap the legs and go to 1.

The modes are checked in that order within one call, so one call can pass through several of them.
Every joint with a target gets a PD term, ``0.9 (target - angle) - 0.25 speed_obs`` on the hips
and ``4 (target - angle) - 0.25 speed_obs`` on the knees. Both hips then get a hull-levelling term
and both knees a vertical-velocity damping term. The action is ``clip(0.5 * todo, -1, 1)`` in
Gymnasium's order [hip0, knee0, hip1, knee1].

What the port keeps exactly: the mode constants (1, 2, 3), the thresholds and gains, the block order
(a later block overwrites the targets set by an earlier one, indexed by the leg that was moving when
each was set), the legs chosen from the state at the start of the call, the two separate +0.03
increments, and Python's truthiness of a target. Gymnasium tests ``if knee_targ[0]:``, so a
supporting knee angle of exactly 0.0 counts as no target; the hip targets are never 0.

Comparisons and arithmetic run in the observation's dtype. With float32 observations that is what
Gymnasium itself does under NumPy 2, whose weak Python scalars leave ``np.float32`` obs entries in
float32. So the float32 port takes the same branch on every step. The one difference is
``supporting_knee_angle``: Gymnasium keeps it as a Python float until a touchdown stores an
``np.float32`` into it, while the port keeps it in the obs dtype. That moves the knee targets by a
few ulps, and the value enters no threshold comparison.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

STAY_ON_ONE_LEG, PUT_OTHER_DOWN, PUSH_OFF = 1, 2, 3
SPEED = 0.29                # obs[2] (0.12 vx) above which the gait hurries; it falls forward if faster
SUPPORT_KNEE_ANGLE = 0.1    # knee target (obs units: angle + 1) of a leg that carries the body


class HeuristicState(NamedTuple):
    """The controller's memory between control steps (Gymnasium's attribute names; ``state`` is ``mode``)."""

    mode: jax.Array                   # int32: STAY_ON_ONE_LEG, PUT_OTHER_DOWN or PUSH_OFF
    moving_leg: jax.Array             # int32: 0 or 1
    supporting_leg: jax.Array         # int32: always 1 - moving_leg
    supporting_knee_angle: jax.Array  # float, the supporting knee's target in obs units


def initial_state(dtype=jnp.float32) -> HeuristicState:
    """Gymnasium's starting state: STAY_ON_ONE_LEG, leg 0 moving, supporting knee target 0.1."""
    return HeuristicState(jnp.int32(STAY_ON_ONE_LEG), jnp.int32(0), jnp.int32(1),
                          jnp.asarray(SUPPORT_KNEE_ANGLE, dtype))


def heuristic(hs: HeuristicState, obs: jax.Array) -> tuple[jax.Array, HeuristicState]:
    """One ``step_heuristic`` call: the action (4,) for ``obs`` (24,) and the next controller state."""
    s = obs
    moving, supporting = hs.moving_leg, hs.supporting_leg
    moving_base, supporting_base = 4 + 5 * moving, 4 + 5 * supporting
    legs = jnp.arange(2)
    zeros, unset = jnp.zeros(2, s.dtype), jnp.zeros(2, bool)

    def put(targ, is_set, leg, value, when):
        hit = when & (legs == leg)
        return jnp.where(hit, jnp.asarray(value, s.dtype), targ), is_set | hit

    # STAY_ON_ONE_LEG
    stay = hs.mode == STAY_ON_ONE_LEG
    hip, hip_set = put(zeros, unset, moving, 1.1, stay)
    knee, knee_set = put(zeros, unset, moving, -0.6, stay)
    ska = hs.supporting_knee_angle + 0.03
    ska = jnp.where(s[2] > SPEED, ska + 0.03, ska)
    ska = jnp.where(stay, jnp.minimum(ska, SUPPORT_KNEE_ANGLE), hs.supporting_knee_angle)
    knee, knee_set = put(knee, knee_set, supporting, ska, stay)
    mode = jnp.where(stay & (s[supporting_base] < 0.10), PUT_OTHER_DOWN, hs.mode)

    # PUT_OTHER_DOWN
    down = mode == PUT_OTHER_DOWN
    hip, hip_set = put(hip, hip_set, moving, 0.1, down)
    knee, knee_set = put(knee, knee_set, moving, SUPPORT_KNEE_ANGLE, down)
    knee, knee_set = put(knee, knee_set, supporting, ska, down)
    touchdown = down & (s[moving_base + 4] != 0)
    mode = jnp.where(touchdown, PUSH_OFF, mode)
    ska = jnp.where(touchdown, jnp.minimum(s[moving_base + 2], SUPPORT_KNEE_ANGLE), ska)

    # PUSH_OFF
    push = mode == PUSH_OFF
    knee, knee_set = put(knee, knee_set, moving, ska, push)
    knee, knee_set = put(knee, knee_set, supporting, 1.0, push)
    swap = push & ((s[supporting_base + 2] > 0.88) | (s[2] > 1.2 * SPEED))
    mode = jnp.where(swap, STAY_ON_ONE_LEG, mode)
    moving = jnp.where(swap, 1 - moving, moving)

    hip_angle, hip_speed = s[jnp.array([4, 9])], s[jnp.array([5, 10])]
    knee_angle, knee_speed = s[jnp.array([6, 11])], s[jnp.array([7, 12])]
    hip_todo = jnp.where(hip_set, 0.9 * (hip - hip_angle) - 0.25 * hip_speed, 0.0)
    knee_todo = jnp.where(knee_set & (knee != 0), 4.0 * (knee - knee_angle) - 0.25 * knee_speed, 0.0)
    hip_todo = hip_todo - (0.9 * (0 - s[0]) - 1.5 * s[1])     # keep the hull level
    knee_todo = knee_todo - 15.0 * s[3]                        # damp vertical oscillation
    action = jnp.clip(0.5 * jnp.stack([hip_todo[0], knee_todo[0], hip_todo[1], knee_todo[1]]), -1.0, 1.0)
    return action, HeuristicState(mode.astype(jnp.int32), moving.astype(jnp.int32),
                                  (1 - moving).astype(jnp.int32), ska.astype(s.dtype))

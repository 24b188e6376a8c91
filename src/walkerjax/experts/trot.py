"""Open-loop 1 Hz trot prior for the Go1, as a pure JAX function of time.

The prior is the central pattern of the "TRPO + gait prior" seed project (see
``shared/research/seeds.md`` section 3): every leg oscillates about the standing pose
(abduction 0, thigh 0.9, calf -1.8 rad) with its own phase

    phi_leg = 2 pi f t + offset_leg,    offsets FR 0, FL pi, RR pi, RL 0,

so the diagonal pairs FR+RL and FL+RR move together and half a period apart from each other (a trot).
Per leg the joint targets are

    abduction = 0
    thigh     = 0.9 + A_thigh * sin(phi)
    calf      = -1.8 - A_calf * max(0, sin(phi))

The knee only flexes on the positive half-cycle (the swing half, foot lifted); on the other half the
leg stays extended (the stance half). A positive thigh angle puts the foot behind the hip, so in this
form the swing foot moves back and returns and the stance foot moves forward and returns: the pattern
gives no propulsion by itself. On the Go1 model (``envs/assets/go1.xml``, 20 Hz targets) it does
not fall but drifts *backwards* at about 0.20 m/s, the front feet hardly leave the ground (duty
~98%) while the rear feet step (duty ~72%), and the trunk pitches +-5 deg. ``thigh_phase=pi/2``
(thigh ``0.9 + A cos(phi)``) moves the swing foot forward and the stance foot back: a real trot
(all four feet lift 5-10 cm, diagonal pairs together) that goes forwards at about +0.16-0.17 m/s.
The default (0) is the seed's prior. The output is 12 joint targets in the Go1's actuator order
(FR, FL, RR, RL) x (abduction, thigh, calf). The environment (``walkerjax.envs.go1``) adds a
learned residual on top and clips to the actuator ranges.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

LEGS = ("FR", "FL", "RR", "RL")
STANDING_POSE = (0.0, 0.9, -1.8)                    # (abduction, thigh, calf) per leg [rad]
PHASE_OFFSETS = (0.0, math.pi, math.pi, 0.0)        # FR, FL, RR, RL


def standing_pose() -> jax.Array:
    """The (12,) standing joint pose, legs FR, FL, RR, RL."""
    return jnp.tile(jnp.asarray(STANDING_POSE, jnp.float32), len(LEGS))


def leg_phases(t, frequency: float = 1.0) -> jax.Array:
    """The (4,) leg phases 2 pi f t + offset [rad] at time ``t`` [s] (not wrapped)."""
    base = 2.0 * jnp.pi * frequency * jnp.asarray(t, jnp.float32)
    return base + jnp.asarray(PHASE_OFFSETS, jnp.float32)


def trot_prior(t, frequency: float = 1.0, thigh_amplitude: float = 0.3,
               calf_amplitude: float = 0.3, thigh_phase: float = 0.0) -> jax.Array:
    """Joint targets (12,) of the open-loop trot at time ``t`` [s]; see the module docstring.

    ``thigh_phase`` shifts the thigh oscillation against the knee's: 0 is the seed's prior,
    pi/2 makes the thigh ``0.9 + A cos(phi)`` (foot forward during the swing, backward in stance).
    """
    phases = leg_phases(t, frequency)
    s = jnp.sin(phases)
    abduction = jnp.full((len(LEGS),), STANDING_POSE[0], jnp.float32)
    thigh = STANDING_POSE[1] + thigh_amplitude * jnp.sin(phases + thigh_phase)
    calf = STANDING_POSE[2] - calf_amplitude * jnp.maximum(0.0, s)
    return jnp.stack([abduction, thigh, calf], axis=-1).reshape(-1)

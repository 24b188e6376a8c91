"""Generalised Advantage Estimation (Schulman et al., 2016) for time-major rollouts."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gae(
    rewards: jax.Array,
    values: jax.Array,
    next_values: jax.Array,
    terminations: jax.Array,
    dones: jax.Array,
    gamma: float | jax.Array,
    lam: float | jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """Advantages and value targets for arrays of shape ``(T, ...)``.

    Args:
      rewards: ``r_t``.
      values: ``V(s_t)``.
      next_values: ``V(s'_t)`` of the true next observation (before any
        auto-reset), so truncated episodes are bootstrapped correctly.
      terminations: 1 where the episode ended by failure (no bootstrap).
      dones: 1 at any episode boundary (termination or truncation); the
        advantage recursion does not cross it.
      gamma, lam: discount and GAE lambda; may be traced scalars.

    Returns:
      ``(advantages, returns)`` with ``returns = advantages + values``.
    """
    not_term = 1.0 - terminations.astype(rewards.dtype)
    not_done = 1.0 - dones.astype(rewards.dtype)
    deltas = rewards + gamma * not_term * next_values - values

    def step(next_adv, inputs):
        delta, cont = inputs
        adv = delta + gamma * lam * cont * next_adv
        return adv, adv

    _, advantages = jax.lax.scan(
        step, jnp.zeros_like(deltas[0]), (deltas, not_done), reverse=True
    )
    return advantages, advantages + values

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
    valid: jax.Array | None = None,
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
      valid: 0 at a step that must not be learned from (its physics diverged; it is also a
        ``done``): its advantage is 0 and the step before bootstraps from ``V(s_t)``, as at a
        time-out. None: every step is valid.

    Returns:
      ``(advantages, returns)`` with ``returns = advantages + values``.
    """
    not_term = 1.0 - terminations.astype(rewards.dtype)
    not_done = 1.0 - dones.astype(rewards.dtype)
    deltas = rewards + gamma * not_term * next_values - values
    if valid is not None:
        deltas = jnp.where(valid > 0, deltas, 0.0)

    def step(next_adv, inputs):
        delta, cont = inputs
        adv = delta + gamma * lam * cont * next_adv
        return adv, adv

    _, advantages = jax.lax.scan(
        step, jnp.zeros_like(deltas[0]), (deltas, not_done), reverse=True
    )
    return advantages, advantages + values

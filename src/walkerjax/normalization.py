"""Running statistics for observation and reward normalisation.

Statistics are merged batch-by-batch with the parallel algorithm of Chan et al.
(1979), which is numerically stable and exact for the population (ddof=0)
mean and variance of all data seen so far. Rewards are normalised as SB3's
``VecNormalize`` does: divided by the running std of a per-env discounted return
(:func:`normalize_rewards`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

_VAR_EPS = 1e-8


class RunningStats(NamedTuple):
    """Mean, population variance and sample count (a float scalar array)."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array


def init(size: int) -> RunningStats:
    """Empty statistics; ``normalize`` is the identity (up to clipping) until updated."""
    return RunningStats(
        mean=jnp.zeros(size), var=jnp.ones(size), count=jnp.zeros(())
    )


def update(stats: RunningStats, batch: jax.Array) -> RunningStats:
    """Merge a non-empty ``batch`` of shape ``(..., size)`` into ``stats``.

    All leading dimensions are flattened into samples.
    """
    batch = jnp.reshape(batch, (-1, stats.mean.shape[-1]))
    n_b = jnp.asarray(batch.shape[0], stats.count.dtype)
    mean_b = jnp.mean(batch, axis=0)
    var_b = jnp.var(batch, axis=0)
    n = stats.count + n_b
    delta = mean_b - stats.mean
    mean = stats.mean + delta * (n_b / n)
    m2 = stats.var * stats.count + var_b * n_b + delta**2 * (stats.count * n_b / n)
    return RunningStats(mean=mean, var=m2 / n, count=n)


def scale(stats: RunningStats, x: jax.Array, clip=10.0) -> jax.Array:
    """``x / sqrt(var + eps)`` clipped to ``[-clip, clip]`` (no centring)."""
    return jnp.clip(x / jnp.sqrt(stats.var + _VAR_EPS), -clip, clip)


def normalize(stats: RunningStats, obs: jax.Array, clip: float = 10.0) -> jax.Array:
    """Standardise ``obs`` (any leading shape) and clip to ``[-clip, clip]``."""
    return scale(stats, obs - stats.mean, clip)


def discounted_returns(returns: jax.Array, rewards: jax.Array, dones: jax.Array, gamma):
    """Runs the per-env accumulator ``ret = ret * gamma + r`` over ``(time, envs)`` rewards.

    ``ret`` is reset to 0 after a step with ``done`` (the step's own reward still counts).
    Returns the accumulator after the last step and the ``(time, envs)`` returns of every step.
    """
    def step(ret, x):
        r, d = x
        ret = ret * gamma + r
        return jnp.where(d > 0, 0.0, ret), ret

    return jax.lax.scan(step, returns, (rewards, dones))


def normalize_rewards(stats: RunningStats, returns: jax.Array, rewards: jax.Array,
                      dones: jax.Array, gamma, clip):
    """SB3 ``VecNormalize`` reward normalisation over one rollout of ``(time, envs)`` rewards.

    The discounted returns of the rollout (:func:`discounted_returns`, from the carried
    per-env ``returns``) are merged into ``stats`` (size 1), then every reward of the rollout is
    divided by the updated return std and clipped to ``[-clip, clip]``. Returns
    ``(stats, returns, normalised rewards)``.
    """
    returns, seen = discounted_returns(returns, rewards, dones, gamma)
    stats = update(stats, seen[..., None])
    return stats, returns, scale(stats, rewards, clip)

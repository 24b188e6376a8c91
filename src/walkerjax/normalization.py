"""Running observation statistics for input normalisation.

Statistics are merged batch-by-batch with the parallel algorithm of Chan et al.
(1979), which is numerically stable and exact for the population (ddof=0)
mean and variance of all data seen so far.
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


def normalize(stats: RunningStats, obs: jax.Array, clip: float = 10.0) -> jax.Array:
    """Standardise ``obs`` (any leading shape) and clip to ``[-clip, clip]``."""
    z = (obs - stats.mean) / jnp.sqrt(stats.var + _VAR_EPS)
    return jnp.clip(z, -clip, clip)

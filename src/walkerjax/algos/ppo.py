"""PPO clipped-surrogate loss (Schulman et al., 2017) with optional imitation term."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from walkerjax.networks import Distribution, GaussianPolicy, ValueNet

_ADV_EPS = 1e-8


class PPOBatch(NamedTuple):
    """A minibatch of transitions; every field has a leading minibatch axis."""

    obs: jax.Array
    raw_action: jax.Array  # pre-squash action that was sampled
    log_prob: jax.Array  # behaviour-policy log-prob of raw_action
    advantage: jax.Array
    target: jax.Array  # value target
    expert_action: jax.Array  # env-space expert action (zeros when unused)


def ppo_loss(
    policy: GaussianPolicy,
    value_net: ValueNet,
    batch: PPOBatch,
    key: jax.Array,
    *,
    clip_eps: float | jax.Array,
    vf_coef: float | jax.Array,
    ent_coef: float | jax.Array,
    imitation_coef: float | jax.Array,
    normalize_advantage: bool = True,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Total PPO loss and diagnostics for one minibatch.

    ``total = policy_loss + vf_coef * value_loss - ent_coef * entropy
    + imitation_coef * imitation_loss``, where the imitation loss is the mean
    squared distance between the deterministic action ``dist.mode()`` and
    ``batch.expert_action``. Coefficients may be traced scalars;
    ``normalize_advantage`` (standardise advantages within the minibatch) must
    be a Python bool. Entropy sample ``i`` uses ``jax.random.split(key, B)[i]``.
    """
    dist = jax.vmap(policy.dist)(batch.obs)
    log_ratio = dist.log_prob(batch.raw_action) - batch.log_prob
    ratio = jnp.exp(log_ratio)

    adv = batch.advantage
    if normalize_advantage:
        adv = (adv - jnp.mean(adv)) / (jnp.std(adv) + _ADV_EPS)
    surrogate = jnp.minimum(
        ratio * adv, jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * adv
    )
    policy_loss = -jnp.mean(surrogate)

    values = jax.vmap(value_net)(batch.obs)
    value_loss = 0.5 * jnp.mean((values - batch.target) ** 2)

    keys = jax.random.split(key, batch.obs.shape[0])
    entropy = jnp.mean(jax.vmap(Distribution.entropy)(dist, keys))

    imitation_loss = jnp.mean(
        jnp.sum((dist.mode() - batch.expert_action) ** 2, axis=-1)
    )

    total = (
        policy_loss
        + vf_coef * value_loss
        - ent_coef * entropy
        + imitation_coef * imitation_loss
    )
    metrics = {
        "policy_loss": policy_loss,
        "value_loss": value_loss,
        "entropy": entropy,
        "imitation_loss": imitation_loss,
        "approx_kl": jnp.mean((ratio - 1.0) - log_ratio),
        "clip_fraction": jnp.mean(jnp.abs(ratio - 1.0) > clip_eps),
    }
    return total, metrics

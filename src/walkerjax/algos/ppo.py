"""PPO (Schulman et al., 2017): the clipped-surrogate loss with an optional imitation term, and
the update the learner runs (:data:`PPO`: Adam over policy and value, ``epochs`` x
``minibatches`` steps, scheduled entropy and clip coefficients and imitation weight)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from walkerjax.algos.base import Algorithm, adam, schedule, sgd_epochs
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
    weight: jax.Array | None = None  # 0 for samples left out (a diverged env step); None: all in


def _masked_mean(x: jax.Array, inside: jax.Array) -> jax.Array:
    return jnp.sum(jnp.where(inside, x, 0.0)) / jnp.maximum(jnp.sum(inside), 1)


def weighted_mean(x: jax.Array, weight: jax.Array | None = None) -> jax.Array:
    """Mean of the per-sample ``x`` over the samples whose ``weight`` is 1 (all when None).

    Exactly ``jnp.mean(x)`` when every weight is 1, so a run without left-out samples is the
    same bit for bit as one without weights.
    """
    if weight is None:
        return jnp.mean(x)
    inside = weight > 0
    return jnp.where(jnp.all(inside), jnp.mean(x), _masked_mean(x, inside))


def standardize(adv: jax.Array, weight: jax.Array | None = None) -> jax.Array:
    """``(adv - mean) / (std + 1e-8)`` with the mean and std of the weighted-in samples (exactly
    the unweighted formula when every weight is 1)."""
    plain = (adv - jnp.mean(adv)) / (jnp.std(adv) + _ADV_EPS)
    if weight is None:
        return plain
    inside = weight > 0
    mean = _masked_mean(adv, inside)
    std = jnp.sqrt(_masked_mean((adv - mean) ** 2, inside))
    return jnp.where(jnp.all(inside), plain, (adv - mean) / (std + _ADV_EPS))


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
    std_scale: float | jax.Array = 1.0,
    policy_coef: float | jax.Array = 1.0,
    normalize_advantage: bool = True,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Total PPO loss and diagnostics for one minibatch.

    ``total = policy_coef * (policy_loss - ent_coef * entropy + imitation_coef * imitation_loss)
    + vf_coef * value_loss``, where the imitation loss is the mean
    squared distance between the deterministic action ``dist.mode()`` and
    ``batch.expert_action``. The policy's std is multiplied by ``std_scale``, the factor the
    rollout sampled with (so the ratio compares like with like). ``policy_coef`` multiplies every
    term that trains the policy (0 during a value warm-up). Coefficients may be traced scalars;
    ``normalize_advantage`` (standardise advantages within the minibatch) must
    be a Python bool. Entropy sample ``i`` uses ``jax.random.split(key, B)[i]``. Every mean is
    over the samples ``batch.weight`` keeps (:func:`weighted_mean`).
    """
    w = batch.weight
    dist = jax.vmap(policy.dist)(batch.obs).widened(std_scale)
    log_ratio = dist.log_prob(batch.raw_action) - batch.log_prob
    ratio = jnp.exp(log_ratio)

    adv = batch.advantage
    if normalize_advantage:
        adv = standardize(adv, w)
    surrogate = jnp.minimum(
        ratio * adv, jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * adv
    )
    policy_loss = -weighted_mean(surrogate, w)

    values = jax.vmap(value_net)(batch.obs)
    value_loss = 0.5 * weighted_mean((values - batch.target) ** 2, w)

    keys = jax.random.split(key, batch.obs.shape[0])
    entropy = weighted_mean(jax.vmap(Distribution.entropy)(dist, keys), w)

    imitation_loss = weighted_mean(
        jnp.sum((dist.mode() - batch.expert_action) ** 2, axis=-1), w
    )

    total = (
        policy_coef * (policy_loss - ent_coef * entropy + imitation_coef * imitation_loss)
        + vf_coef * value_loss
    )
    metrics = {
        "policy_loss": policy_loss,
        "value_loss": value_loss,
        "entropy": entropy,
        "imitation_loss": imitation_loss,
        "approx_kl": weighted_mean((ratio - 1.0) - log_ratio, w),
        "clip_fraction": weighted_mean(jnp.abs(ratio - 1.0) > clip_eps, w),
    }
    return total, metrics


def imitation_weight(kind: str, beta0, decay, progress):
    """beta(t): linear reaches 0 at ``progress = decay``; exponential is beta0 * exp(-progress / decay)."""
    if kind == "linear":
        return beta0 * jnp.maximum(0.0, 1.0 - progress / decay)
    return beta0 * jnp.exp(-progress / decay)


def std_scale(config, hp, progress):
    """The factor on the policy's std that PPO samples and scores actions with at ``progress``:
    ``std_scale`` to ``std_scale_final`` by ``std_schedule``. Below 1 at the end, the last updates
    see actions close to the deterministic ones an evaluation takes."""
    return schedule(config.std_schedule, hp.std_scale, hp.std_scale_final, progress)


def init_opt_state(policy, value, hp):
    """Adam over ``(policy, value)``: the PPO loss trains both networks."""
    return adam(hp.max_grad_norm, hp.learning_rate).init((policy, value))


def update(program, ts, batch: PPOBatch, hp, lr, progress, key):
    """``epochs`` x ``minibatches`` Adam steps on :func:`ppo_loss`, its coefficients scheduled by
    ``progress`` (see :class:`walkerjax.algos.base.Algorithm`)."""
    c = program.config
    ent = schedule(c.ent_schedule, hp.ent_coef, hp.ent_coef_final, progress)
    clip = schedule(c.clip_schedule, hp.clip_eps, hp.clip_eps_final, progress)
    beta = imitation_weight(c.beta_schedule, hp.beta0, hp.beta_decay, progress)
    widen = std_scale(c, hp, progress)
    # value warm-up: a cloned or transferred policy waits until the critic has seen its returns
    learns = jnp.where(progress >= hp.value_warmup, 1.0, 0.0)
    tx = adam(hp.max_grad_norm, lr)

    def loss_fn(params, mb, k):
        pol, val = params
        return ppo_loss(program.policy(pol), program.value(val), mb, k, clip_eps=clip,
                        vf_coef=hp.vf_coef, ent_coef=ent, imitation_coef=beta,
                        std_scale=widen, policy_coef=learns,
                        normalize_advantage=c.normalize_advantage)

    (policy, value), opt_state, m, skipped = sgd_epochs(
        (ts.policy, ts.value), ts.opt_state, tx, loss_fn, batch, key, c.epochs, c.minibatches)
    metrics = jax.tree.map(jnp.mean, m)
    metrics.update(imitation_weight=beta, ent_coef=ent, clip_eps=clip, std_scale=widen,
                   policy_learns=learns, skipped_updates=skipped)
    return ts._replace(policy=policy, value=value, opt_state=opt_state), metrics


PPO = Algorithm(init_opt_state, update, std_scale)

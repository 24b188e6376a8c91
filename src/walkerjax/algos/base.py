"""What the learning algorithms share: the :class:`Algorithm` record the learner dispatches on, the
Adam chain, the minibatch SGD epoch and the training-progress schedules."""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
import optax


@dataclasses.dataclass(frozen=True)
class Algorithm:
    """One RL algorithm as :class:`walkerjax.training.Program` runs it.

    * ``init_opt_state(policy, value, hp) -> opt_state``: the optimiser state of a fresh run
      (``policy``, ``value``: array leaves of the networks; ``hp``: the traced HParams).
    * ``update(program, ts, batch, hp, lr, progress, key) -> (ts, metrics)``: one update on the
      iteration's :class:`walkerjax.algos.ppo.PPOBatch`; it replaces the ``policy``, ``value`` and
      ``opt_state`` fields of the TrainState ``ts``. ``lr`` is the scheduled learning rate,
      ``progress`` the fraction of training done, both traced scalars.
    * ``std_scale(config, hp, progress) -> factor``: the factor on the policy's std the rollout
      samples with (and ``update`` scores with); 1 unless the algorithm schedules one.
    """

    init_opt_state: Callable[[Any, Any, Any], Any]
    update: Callable[..., tuple[Any, dict]]
    std_scale: Callable[[Any, Any, Any], Any] = lambda config, hp, progress: 1.0


def adam(max_grad_norm, learning_rate):
    """Adam after global-norm gradient clipping; both arguments may be traced scalars."""
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.scale_by_adam(),
                       optax.scale(-learning_rate))


def schedule(kind: str, start, end, progress):
    """Interpolates from ``start`` to ``end`` over training progress in [0, 1]."""
    if kind == "constant":
        return start
    if kind == "linear":
        return start + (end - start) * progress
    if kind == "cosine":
        return end + (start - end) * 0.5 * (1.0 + jnp.cos(jnp.pi * progress))
    raise ValueError(f"unknown schedule {kind!r}")


def sgd_epoch(params, opt_state, tx, loss_fn, data, key, minibatches: int):
    """One epoch of minibatch gradient steps over ``data`` (a pytree with a leading sample axis).

    Samples are shuffled and split into ``minibatches`` equal minibatches (a remainder is dropped);
    ``loss_fn(params, minibatch, key) -> (loss, metrics)``. Returns the new params and optimiser
    state, the metrics stacked over minibatches and the number of skipped steps (a step whose
    gradient holds NaN or inf leaves params and optimiser state as they were, so neither can turn
    non-finite). PPO, TRPO's value regression and behaviour cloning all train through this loop.
    """
    n = jax.tree.leaves(data)[0].shape[0]
    size = n // minibatches
    k_perm, k_loss = jax.random.split(key)
    idx = jax.random.permutation(k_perm, n)[: minibatches * size].reshape(minibatches, size)

    def step(carry, inp):
        params, opt_state = carry
        i, k = inp
        mb = jax.tree.map(lambda x: x[i], data)
        (_, metrics), grads = jax.value_and_grad(loss_fn, has_aux=True)(params, mb, k)
        updates, new_opt_state = tx.update(grads, opt_state, params)
        finite = jnp.stack([jnp.all(jnp.isfinite(g)) for g in jax.tree.leaves(grads)]).all()
        keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(finite, a, b), new, old)
        params = keep(optax.apply_updates(params, updates), params)
        return (params, keep(new_opt_state, opt_state)), (metrics, 1.0 - finite.astype(jnp.float32))

    (params, opt_state), (metrics, skipped) = jax.lax.scan(
        step, (params, opt_state), (idx, jax.random.split(k_loss, minibatches)))
    return params, opt_state, metrics, jnp.sum(skipped)


def sgd_epochs(params, opt_state, tx, loss_fn, data, key, epochs: int, minibatches: int):
    """``epochs`` passes of :func:`sgd_epoch` (epoch ``i`` with ``jax.random.split(key, epochs)[i]``);
    metrics stacked as (epochs, minibatches, ...), skipped steps summed over all of them."""

    def epoch(carry, k):
        params, opt_state, metrics, skipped = sgd_epoch(*carry, tx, loss_fn, data, k, minibatches)
        return (params, opt_state), (metrics, skipped)

    (params, opt_state), (metrics, skipped) = jax.lax.scan(
        epoch, (params, opt_state), jax.random.split(key, epochs))
    return params, opt_state, metrics, jnp.sum(skipped)

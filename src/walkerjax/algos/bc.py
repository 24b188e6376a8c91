"""Behaviour-cloning regression losses and fit diagnostics."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

BC_LOSSES = ("mse", "huber", "l1", "combined")


def bc_loss(pred: jax.Array, target: jax.Array, kind: str) -> jax.Array:
    """Mean regression loss between predicted and target actions.

    ``kind``: ``"mse"``, ``"huber"`` (optax Huber, delta 1), ``"l1"`` or
    ``"combined"`` (the average of the three).
    """
    if kind not in BC_LOSSES:
        raise ValueError(f"unknown bc loss kind {kind!r}; expected one of {BC_LOSSES}")
    err = pred - target
    mse = jnp.mean(err**2)
    l1 = jnp.mean(jnp.abs(err))
    huber = jnp.mean(optax.huber_loss(pred, target, delta=1.0))
    combined = (mse + l1 + huber) / 3.0
    return {"mse": mse, "huber": huber, "l1": l1, "combined": combined}[kind]


def r2_per_dim(pred: jax.Array, target: jax.Array) -> jax.Array:
    """Coefficient of determination ``1 - SS_res / SS_tot`` per action dimension.

    Inputs have shape ``(..., action_dim)``; leading dims are samples. A
    constant target dimension has ``SS_tot = 0`` and gives ``-inf`` (or ``nan``
    if also predicted exactly).
    """
    pred = jnp.reshape(pred, (-1, pred.shape[-1]))
    target = jnp.reshape(target, (-1, target.shape[-1]))
    ss_res = jnp.sum((target - pred) ** 2, axis=0)
    ss_tot = jnp.sum((target - jnp.mean(target, axis=0)) ** 2, axis=0)
    return 1.0 - ss_res / ss_tot

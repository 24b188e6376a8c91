"""Behaviour cloning: fitting the policy to FSM expert actions (:func:`behaviour_cloning`), its
regression losses and fit diagnostics."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from walkerjax import normalization, rollout
from walkerjax.algos.base import sgd_epoch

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


def behaviour_cloning(program, key, policy_params, hp):
    """Fits the policy's deterministic action to FSM labels; returns (params, obs_stats, metrics).

    ``bc_steps`` expert transitions (:func:`walkerjax.rollout.collect_expert`), ``bc_holdout`` of
    them held out; ``bc_epochs`` of Adam minibatch steps on :func:`bc_loss`. Then
    ``bc_dagger_rounds`` of DAgger (Ross et al., 2011): the clone drives the envs for another
    ``bc_steps``, the expert labels the states it visits (where a clone drifts off the expert's
    states, which the expert's own data never shows), and ``bc_epochs`` more on all the data so
    far. ``obs_stats`` are those of the first expert data (fresh ones without ``normalize_obs``);
    the metrics are the loss per epoch (over all rounds) on the training data so far and on the
    held-out expert data, and the final held-out :func:`r2_per_dim`."""
    c = program.config
    k_data, k_perm, k_train = jax.random.split(key, 3)
    obs, act = rollout.collect_expert(program, k_data, c.bc_steps)
    perm = jax.random.permutation(k_perm, obs.shape[0])
    obs, act = obs[perm], act[perm]
    n_test = max(1, int(round(c.bc_holdout * obs.shape[0])))
    n_train = obs.shape[0] - n_test
    batch = min(c.bc_batch_size, n_train)
    stats = normalization.update(normalization.init(obs.shape[-1]), obs[n_test:]) \
        if c.normalize_obs else normalization.init(obs.shape[-1])
    x_test, y_test = normalization.normalize(stats, obs[:n_test]), act[:n_test]
    x_train, y_train = normalization.normalize(stats, obs[n_test:]), act[n_test:]
    tx = optax.adam(hp.bc_learning_rate)

    def predict(params, x):
        return jax.vmap(program.policy(params))(x)

    def loss_fn(params, xy, _key):
        loss = bc_loss(predict(params, xy[0]), xy[1], c.bc_loss)
        return loss, loss

    def fit(params, opt_state, data, key):
        def epoch(carry, k):
            params, opt_state, losses, _ = sgd_epoch(*carry, tx, loss_fn, data, k,
                                                     data[0].shape[0] // batch)
            return (params, opt_state), (jnp.mean(losses), loss_fn(params, (x_test, y_test), k)[0])
        return jax.lax.scan(epoch, (params, opt_state), jax.random.split(key, c.bc_epochs))

    (params, opt_state), losses = fit(policy_params, tx.init(policy_params), (x_train, y_train),
                                      k_train)
    curves = [losses]
    for r in range(c.bc_dagger_rounds):          # the data grows each round: unrolled
        k_data, k_fit = jax.random.split(jax.random.fold_in(key, r + 1))
        clone = lambda o, params=params: predict(params, normalization.normalize(stats, o))
        o, a = rollout.collect_expert(program, k_data, c.bc_steps, driver=clone)
        x_train = jnp.concatenate([x_train, normalization.normalize(stats, o)])
        y_train = jnp.concatenate([y_train, a])
        (params, opt_state), losses = fit(params, opt_state, (x_train, y_train), k_fit)
        curves.append(losses)
    train_loss, test_loss = (jnp.concatenate(parts) for parts in zip(*curves))
    metrics = {"bc_train_loss": train_loss, "bc_test_loss": test_loss,
               "bc_test_r2": r2_per_dim(predict(params, x_test), y_test)}
    return params, stats, metrics

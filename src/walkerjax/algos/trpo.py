"""TRPO (Schulman et al., 2015) in pure JAX: the natural-gradient policy step, and the update the
learner runs (:data:`TRPO`: that step, then Adam regression of the value net on the targets).

Everything here is jit-able and vmappable over the numeric hyperparameters
(``max_kl``, ``damping``, ``backtrack_coef``, ``accept_ratio`` may be traced
scalars); only iteration counts (``cg_iters``, ``max_backtracks``) are static.
All linear algebra runs on flat parameter vectors built with ``ravel_pytree``
from ``eqx.partition(policy, eqx.is_inexact_array)``.
"""

from __future__ import annotations

from typing import Any, Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax
from jax.flatten_util import ravel_pytree

from walkerjax.algos.base import Algorithm, adam, sgd_epochs
from walkerjax.algos.ppo import PPOBatch, standardize, weighted_mean

Array = jax.Array

__all__ = [
    "conjugate_gradient",
    "fisher_vector_product",
    "make_fisher_vector_product",
    "flatten_policy",
    "mean_kl_fn",
    "surrogate_fn",
    "trpo_step",
    "TRPO",
]


def conjugate_gradient(
    matvec: Callable[[Array], Array], b: Array, iters: int, tol: float = 1e-10
) -> tuple[Array, Array]:
    """Solve ``A x = b`` for SPD ``A`` (given as ``matvec``) by conjugate gradient.

    Runs at most ``iters`` (static) iterations from ``x0 = 0`` and stops as soon
    as the squared residual drops below ``tol`` (or the curvature ``pᵀAp`` is
    not positive/finite), so the result is frozen from then on.
    Returns ``(x, ||r||)`` where ``r`` is CG's recursive residual ``b - A x``.
    """
    b = jnp.asarray(b)
    rr0 = jnp.vdot(b, b)

    def cond(carry):
        i, _, _, _, rr, done = carry
        return (i < iters) & (rr >= tol) & jnp.logical_not(done)

    def body(carry):
        i, x, r, p, rr, _ = carry
        ap = matvec(p)
        pap = jnp.vdot(p, ap)
        ok = jnp.isfinite(pap) & (pap > 0)  # breakdown guard: stop, keep x
        alpha = jnp.where(ok, rr / jnp.where(ok, pap, 1.0), 0.0)
        x_new = x + alpha * p
        r_new = r - alpha * ap
        rr_new = jnp.vdot(r_new, r_new)
        beta = rr_new / jnp.where(rr > 0, rr, 1.0)
        p_new = r_new + beta * p
        sel = lambda new, old: jnp.where(ok, new, old)
        return (i + 1, sel(x_new, x), sel(r_new, r), sel(p_new, p), sel(rr_new, rr),
                jnp.logical_not(ok))

    init = (jnp.asarray(0), jnp.zeros_like(b), b, b, rr0, jnp.asarray(False))
    _, x, _, _, rr, _ = lax.while_loop(cond, body, init)
    return x, jnp.sqrt(rr)


def fisher_vector_product(
    kl_fn: Callable[[Array], Array], params: Array, v: Array, damping
) -> Array:
    """``(H + damping I) v`` with ``H`` the Hessian of the mean KL at ``params``.

    Forward-over-reverse (``jvp`` of ``grad``). At ``params == old params`` this
    Hessian is the Fisher information of the policy.
    """
    _, hv = jax.jvp(jax.grad(kl_fn), (params,), (v,))
    return hv + damping * v


def make_fisher_vector_product(
    kl_fn: Callable[[Array], Array], params: Array, damping
) -> Callable[[Array], Array]:
    """Same as :func:`fisher_vector_product` but linearised once at ``params``.

    ``jax.linearize`` caches the primal/backward pass, so repeated products
    (CG iterations) only pay for the tangent pass.
    """
    _, hvp = jax.linearize(jax.grad(kl_fn), params)
    return lambda v: hvp(v) + damping * v


def flatten_policy(policy) -> tuple[Array, Callable[[Array], Any], Any, Any]:
    """Split a policy into ``(flat_params, unravel, params_tree, static)``."""
    params, static = eqx.partition(policy, eqx.is_inexact_array)
    flat, unravel = ravel_pytree(params)
    return flat, unravel, params, static


def _builder(unravel, static):
    return lambda flat: eqx.combine(unravel(flat), static)


def mean_kl_fn(policy, obs: Array) -> tuple[Callable[[Array], Array], Array]:
    """``(kl_fn, flat0)``: ``kl_fn(flat)`` = mean_o KL(pi_old(.|o) || pi_flat(.|o)).

    ``pi_old`` is ``policy`` itself, held fixed via ``stop_gradient``.
    """
    flat0, unravel, _, static = flatten_policy(policy)
    build = _builder(unravel, static)
    old = build(lax.stop_gradient(flat0))

    def kl_fn(flat):
        new = build(flat)
        kl = jax.vmap(lambda o: old.dist(o).kl(new.dist(o)))(obs)
        return jnp.mean(kl)

    return kl_fn, flat0


def surrogate_fn(policy, obs, raw_action, old_log_prob, advantage) -> Callable[[Array], Array]:
    """Flat-param surrogate ``L(θ) = mean(exp(logp_θ(a|o) - old_log_prob) * A)``."""
    _, unravel, _, static = flatten_policy(policy)
    build = _builder(unravel, static)

    def surrogate(flat):
        pol = build(flat)
        logp = jax.vmap(lambda o, a: pol.dist(o).log_prob(a))(obs, raw_action)
        return jnp.mean(jnp.exp(logp - old_log_prob) * advantage)

    return surrogate


def trpo_step(
    policy,
    obs: Array,
    raw_action: Array,
    old_log_prob: Array,
    advantage: Array,
    *,
    max_kl,
    damping,
    cg_iters: int,
    backtrack_coef,
    max_backtracks: int,
    accept_ratio=0.1,
):
    """One TRPO policy update; returns ``(new_policy, metrics)``.

    Natural-gradient direction ``x = CG(F, g)``, scaled so the quadratic KL model
    equals ``max_kl``, then a backtracking line search over fractions
    ``backtrack_coef**i`` (``i < max_backtracks``) accepting the first one with
    measured mean KL <= ``max_kl``, surrogate improvement > 0 and
    >= ``accept_ratio`` * expected (linear) improvement. If none is accepted (or
    ``xᵀFx`` is not positive/finite) the old leaves are returned unchanged.

    ``raw_action`` is the pre-squash action (what ``Distribution.log_prob`` takes);
    ``obs`` etc. carry a leading batch axis. Metrics: ``kl``, ``accepted``,
    ``backtracks``, ``improvement``, ``cg_residual``, ``expected_improvement``
    (for the full step), ``grad_norm``, ``step_frac`` (0 if rejected).
    """
    if max_backtracks < 1 or cg_iters < 1:
        raise ValueError("cg_iters and max_backtracks must be >= 1")
    flat0, unravel, params0, static = flatten_policy(policy)
    kl_fn, _ = mean_kl_fn(policy, obs)
    surrogate = surrogate_fn(policy, obs, raw_action, old_log_prob, advantage)

    loss0, g = jax.value_and_grad(surrogate)(flat0)
    fvp = make_fisher_vector_product(kl_fn, flat0, damping)
    x, cg_res = conjugate_gradient(fvp, g, cg_iters)

    xfx = jnp.vdot(x, fvp(x))
    valid = jnp.isfinite(xfx) & (xfx > 0) & jnp.all(jnp.isfinite(x))
    scale = jnp.sqrt(2.0 * max_kl / jnp.where(valid, xfx, 1.0))
    full_step = jnp.where(valid, scale * x, 0.0)
    expected_full = jnp.vdot(g, full_step)

    dtype = flat0.dtype
    zero = jnp.zeros((), dtype)

    def cond(carry):
        i, accepted, *_ = carry
        return (i < max_backtracks) & jnp.logical_not(accepted)

    def body(carry):
        i, _, _, _, _, _ = carry
        frac = jnp.asarray(backtrack_coef, dtype) ** i
        cand = flat0 + frac * full_step
        kl = kl_fn(cand)
        improve = surrogate(cand) - loss0
        expected = frac * expected_full
        ok = (
            valid
            & jnp.isfinite(kl)
            & jnp.isfinite(improve)
            & (kl <= max_kl)
            & (improve > 0)
            & (improve >= accept_ratio * expected)
        )
        return (jnp.where(ok, i, i + 1), ok, cand, kl.astype(dtype),
                improve.astype(dtype), frac)

    init = (jnp.asarray(0), jnp.asarray(False), flat0, zero, zero, zero)
    backtracks, accepted, cand, kl, improve, frac = lax.while_loop(cond, body, init)

    # Select leaf-wise so a rejected step returns exactly the old leaves.
    new_params = jax.tree.map(
        lambda n, o: jnp.where(accepted, n, o), unravel(cand), params0
    )
    new_policy = eqx.combine(new_params, static)
    acc = accepted.astype(dtype)
    metrics = {
        "kl": jnp.where(accepted, kl, zero),
        "accepted": acc,
        "backtracks": backtracks.astype(dtype),
        "improvement": jnp.where(accepted, improve, zero),
        "cg_residual": cg_res.astype(dtype),
        "expected_improvement": expected_full.astype(dtype),
        "grad_norm": jnp.linalg.norm(g).astype(dtype),
        "step_frac": jnp.where(accepted, frac, zero),
    }
    return new_policy, metrics


def init_opt_state(policy, value, hp):
    """Adam over the value net only: the policy moves by :func:`trpo_step`."""
    return adam(hp.max_grad_norm, hp.learning_rate).init(value)


def update(program, ts, batch: PPOBatch, hp, lr, progress, key):
    """:func:`trpo_step` on the (standardised, when ``normalize_advantage``) advantages, then
    ``epochs`` x ``minibatches`` Adam steps of value regression (see
    :class:`walkerjax.algos.base.Algorithm`; ``progress`` is unused)."""
    c = program.config
    adv = batch.advantage
    if c.normalize_advantage:
        adv = standardize(adv, batch.weight)
    adv = adv * batch.weight            # a diverged step pushes the policy nowhere
    new_policy, tm = trpo_step(program.policy(ts.policy), batch.obs, batch.raw_action,
                               batch.log_prob, adv, max_kl=hp.max_kl, damping=hp.cg_damping,
                               cg_iters=c.cg_iters, backtrack_coef=hp.backtrack_coef,
                               max_backtracks=c.max_backtracks)
    tx = adam(hp.max_grad_norm, lr)

    def value_loss(params, mb, _key):
        obs, target, weight = mb
        loss = 0.5 * weighted_mean((jax.vmap(program.value(params))(obs) - target) ** 2, weight)
        return loss, loss

    value, opt_state, losses, skipped = sgd_epochs(
        ts.value, ts.opt_state, tx, value_loss, (batch.obs, batch.target, batch.weight), key,
        c.epochs, c.minibatches)
    metrics = {k: tm[k] for k in ("kl", "accepted", "backtracks", "improvement", "cg_residual")}
    metrics.update(value_loss=jnp.mean(losses), skipped_updates=skipped)
    return ts._replace(policy=eqx.filter(new_policy, eqx.is_array), value=value,
                       opt_state=opt_state), metrics


TRPO = Algorithm(init_opt_state, update)

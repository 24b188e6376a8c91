"""Tests for walkerjax.algos.trpo (CPU, small)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from walkerjax.algos import trpo
from walkerjax.networks import GaussianPolicy

OBS, ACT = 3, 2


def _spd(n, seed=0):
    rng = np.random.default_rng(seed)
    m = rng.normal(size=(n, n))
    a = m @ m.T + n * np.eye(n)
    b = rng.normal(size=(n,))
    return a.astype(np.float32), b.astype(np.float32)


def _policy(seed=0, state_dependent_std=False, squash=False, hidden=(4,)):
    return GaussianPolicy(OBS, ACT, hidden, jax.random.PRNGKey(seed),
                          state_dependent_std=state_dependent_std, squash=squash)


def _batch(policy, n=64, seed=1):
    k_obs, k_act, k_adv = jax.random.split(jax.random.PRNGKey(seed), 3)
    obs = jax.random.normal(k_obs, (n, OBS))
    keys = jax.random.split(k_act, n)
    raw = jax.vmap(lambda o, k: policy.dist(o).sample(k))(obs, keys)
    logp = jax.vmap(lambda o, a: policy.dist(o).log_prob(a))(obs, raw)
    adv = jax.random.normal(k_adv, (n,))
    return obs, raw, logp, adv


def _leaves(policy):
    return jax.tree.leaves(eqx.filter(policy, eqx.is_inexact_array))


_jit_step = eqx.filter_jit(trpo.trpo_step)

HP = dict(max_kl=0.01, damping=0.1, cg_iters=10, backtrack_coef=0.8, max_backtracks=10)


# --------------------------------------------------------------------- CG
def test_cg_matches_numpy_solve():
    a, b = _spd(8)
    x, res = trpo.conjugate_gradient(lambda v: jnp.asarray(a) @ v, jnp.asarray(b), iters=50)
    x_np = np.linalg.solve(a.astype(np.float64), b.astype(np.float64))
    np.testing.assert_allclose(np.asarray(x), x_np, rtol=1e-4, atol=1e-5)
    true_res = np.linalg.norm(b - a @ np.asarray(x))
    assert float(res) < 1e-3 and true_res < 1e-3


def test_cg_residual_consistent_when_truncated():
    a, b = _spd(8, seed=3)
    x, res = trpo.conjugate_gradient(lambda v: jnp.asarray(a) @ v, jnp.asarray(b), iters=2)
    true_res = np.linalg.norm(b.astype(np.float64) - a.astype(np.float64) @ np.asarray(x, np.float64))
    assert true_res > 1e-3  # genuinely unconverged after 2 iterations
    np.testing.assert_allclose(float(res), true_res, rtol=1e-3)


def test_cg_freezes_after_tolerance():
    a, b = _spd(8, seed=4)
    mv = lambda v: jnp.asarray(a) @ v
    x20, r20 = trpo.conjugate_gradient(mv, jnp.asarray(b), iters=20, tol=1e-6)
    x60, r60 = trpo.conjugate_gradient(mv, jnp.asarray(b), iters=60, tol=1e-6)
    assert float(r20) ** 2 < 1e-6
    assert np.array_equal(np.asarray(x20), np.asarray(x60))
    assert float(r20) == float(r60)
    # tol above ||b||^2: no iteration runs at all.
    x0, r0 = trpo.conjugate_gradient(mv, jnp.asarray(b), iters=5, tol=1e6)
    assert np.all(np.asarray(x0) == 0.0)
    np.testing.assert_allclose(float(r0), np.linalg.norm(b), rtol=1e-6)


# -------------------------------------------------------------------- FVP
@pytest.mark.parametrize("sds", [False, True])
def test_fvp_matches_explicit_hessian_and_fisher(sds):
    policy = _policy(seed=2, state_dependent_std=sds)
    obs = jax.random.normal(jax.random.PRNGKey(5), (16, OBS))
    kl_fn, flat0 = trpo.mean_kl_fn(policy, obs)
    n = flat0.shape[0]
    v = jax.random.normal(jax.random.PRNGKey(6), (n,))
    damping = 0.05

    hess = np.asarray(jax.jit(jax.hessian(kl_fn))(flat0), np.float64)
    expected = hess @ np.asarray(v, np.float64) + damping * np.asarray(v, np.float64)
    scale = np.abs(expected).max()
    assert np.abs(hess).max() > 1e-3  # non-trivial curvature
    fv = trpo.fisher_vector_product(kl_fn, flat0, v, damping)
    np.testing.assert_allclose(np.asarray(fv), expected, rtol=1e-4, atol=1e-5 * scale)
    fv_lin = trpo.make_fisher_vector_product(kl_fn, flat0, damping)(v)
    np.testing.assert_allclose(np.asarray(fv_lin), expected, rtol=1e-4, atol=1e-5 * scale)

    # Fisher of a diagonal Gaussian in (loc, log_std) coordinates:
    # F = E_o[J_mu^T diag(1/sigma^2) J_mu + 2 J_ls^T J_ls]  (= E[score score^T]).
    _, unravel, _, static = trpo.flatten_policy(policy)

    def heads(flat, o):
        d = eqx.combine(unravel(flat), static).dist(o)
        return d.loc, d.log_std

    def per_obs_fisher(o):
        j_mu, j_ls = jax.jacobian(heads)(flat0, o)
        _, ls = heads(flat0, o)
        ls = jnp.broadcast_to(ls, (ACT,))
        j_ls = jnp.broadcast_to(j_ls, (ACT, n))
        return j_mu.T @ (jnp.exp(-2 * ls)[:, None] * j_mu) + 2.0 * j_ls.T @ j_ls

    fisher = jax.jit(lambda o: jnp.mean(jax.vmap(per_obs_fisher)(o), axis=0))(obs)
    fisher = np.asarray(fisher, np.float64)
    np.testing.assert_allclose(hess, fisher, rtol=1e-3, atol=1e-5 * np.abs(fisher).max())


# ------------------------------------------------------------- TRPO step
@pytest.mark.parametrize("sds,squash", [(False, False), (True, True)])
def test_accepted_step_respects_trust_region(sds, squash):
    policy = _policy(seed=0, state_dependent_std=sds, squash=squash, hidden=(16, 16))
    obs, raw, logp, adv = _batch(policy)
    new_policy, m = _jit_step(policy, obs, raw, logp, adv, **HP)
    assert float(m["accepted"]) == 1.0
    assert 0 <= float(m["backtracks"]) < HP["max_backtracks"]

    kl_fn, _ = trpo.mean_kl_fn(policy, obs)
    surr = trpo.surrogate_fn(policy, obs, raw, logp, adv)
    flat_new, _ = ravel_pytree(eqx.filter(new_policy, eqx.is_inexact_array))
    flat_old, _ = ravel_pytree(eqx.filter(policy, eqx.is_inexact_array))
    kl = float(kl_fn(flat_new))
    imp = float(surr(flat_new) - surr(flat_old))
    assert 0.0 < kl <= HP["max_kl"] * (1 + 1e-5)
    assert imp > 0.0
    np.testing.assert_allclose(float(m["kl"]), kl, rtol=1e-4)
    np.testing.assert_allclose(float(m["improvement"]), imp, rtol=1e-4, atol=1e-7)
    assert imp >= 0.1 * float(m["step_frac"]) * float(m["expected_improvement"])
    assert float(m["cg_residual"]) < float(m["grad_norm"])
    assert not np.array_equal(np.asarray(flat_new), np.asarray(flat_old))


def test_line_search_backtracks_when_full_step_violates_kl():
    # No damping + large trust region: the quadratic KL model underestimates the
    # true KL, so the full step (frac 1) is rejected and frac 0.5 is taken.
    policy = _policy(seed=0, hidden=(16, 16))
    obs, raw, logp, adv = _batch(policy)
    hp = dict(HP, max_kl=0.1, damping=0.0, backtrack_coef=0.5)
    new_policy, m = _jit_step(policy, obs, raw, logp, adv, **hp)
    assert float(m["accepted"]) == 1.0
    nb = float(m["backtracks"])
    assert nb >= 1.0
    np.testing.assert_allclose(float(m["step_frac"]), 0.5**nb, rtol=1e-6)

    kl_fn, _ = trpo.mean_kl_fn(policy, obs)
    surr = trpo.surrogate_fn(policy, obs, raw, logp, adv)
    flat_old, _ = ravel_pytree(eqx.filter(policy, eqx.is_inexact_array))
    flat_new, _ = ravel_pytree(eqx.filter(new_policy, eqx.is_inexact_array))
    full = (flat_new - flat_old) / float(m["step_frac"])
    expected_full = float(m["expected_improvement"])
    for i in range(int(nb)):  # every earlier fraction must fail the criterion
        cand = flat_old + 0.5**i * full
        kl_i = float(kl_fn(cand))
        imp_i = float(surr(cand) - surr(flat_old))
        assert kl_i > hp["max_kl"] or imp_i <= 0 or imp_i < 0.1 * 0.5**i * expected_full
    assert float(kl_fn(flat_new)) <= hp["max_kl"] * (1 + 1e-5)


def _assert_unchanged(policy, new_policy):
    old, new = _leaves(policy), _leaves(new_policy)
    assert len(old) == len(new) > 0
    for a, b in zip(old, new):
        assert a.dtype == b.dtype and a.shape == b.shape
        assert np.array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("use_jit", [False, True])
def test_rejected_step_returns_identical_params(use_jit):
    policy = _policy(seed=1, hidden=(8,))
    obs, raw, logp, adv = _batch(policy)
    hp = dict(HP, max_backtracks=3)
    step = eqx.filter_jit(trpo.trpo_step) if use_jit else trpo.trpo_step
    # accept_ratio huge: the actual improvement can never reach 1e6 x expected.
    new_policy, m = step(policy, obs, raw, logp, adv, accept_ratio=1e6, **hp)
    assert float(m["accepted"]) == 0.0
    assert float(m["backtracks"]) == 3.0
    assert float(m["kl"]) == 0.0 and float(m["improvement"]) == 0.0
    assert float(m["expected_improvement"]) > 0.0  # a real step was proposed
    _assert_unchanged(policy, new_policy)
    # Same batch with a normal accept_ratio is accepted (so the rejection above is
    # due to the criterion, not a degenerate problem).
    _, m_ok = step(policy, obs, raw, logp, adv, **hp)
    assert float(m_ok["accepted"]) == 1.0


def test_zero_advantage_is_guarded_no_step():
    policy = _policy(seed=1, hidden=(8,))
    obs, raw, logp, adv = _batch(policy)
    new_policy, m = trpo.trpo_step(policy, obs, raw, logp, jnp.zeros_like(adv), **HP)
    assert all(np.isfinite(float(v)) for v in m.values())
    assert float(m["accepted"]) == 0.0
    assert float(m["backtracks"]) == HP["max_backtracks"]
    _assert_unchanged(policy, new_policy)


def test_jit_and_vmap_over_max_kl():
    policy = _policy(seed=3, hidden=(16,))
    obs, raw, logp, adv = _batch(policy, seed=7)
    hp = {k: v for k, v in HP.items() if k != "max_kl"}
    max_kls = jnp.array([1e-3, 2e-2])

    def step(mk):
        return trpo.trpo_step(policy, obs, raw, logp, adv, max_kl=mk, **hp)

    batched_pol, bm = eqx.filter_jit(eqx.filter_vmap(step))(max_kls)
    assert bm["kl"].shape == (2,)
    assert np.all(np.asarray(bm["accepted"]) == 1.0)
    kls = np.asarray(bm["kl"])
    assert np.all(kls <= np.asarray(max_kls) * (1 + 1e-5))
    assert kls[1] > 2 * kls[0]
    blv = _leaves(batched_pol)
    assert any(not np.allclose(l[0], l[1]) for l in blv)

    jit_step = eqx.filter_jit(step)
    for i, mk in enumerate([1e-3, 2e-2]):
        pol_i, m_i = jit_step(jnp.asarray(mk))
        pol_e, m_e = step(mk)  # eager, Python float hyperparameter
        for lb, lj, le in zip(blv, _leaves(pol_i), _leaves(pol_e)):
            np.testing.assert_allclose(np.asarray(lb[i]), np.asarray(lj), rtol=1e-4, atol=1e-6)
            np.testing.assert_allclose(np.asarray(lj), np.asarray(le), rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(float(m_i["kl"]), kls[i], rtol=1e-3)
        assert float(m_i["accepted"]) == float(m_e["accepted"]) == 1.0


def test_nan_advantage_keeps_params():
    policy = _policy(seed=1, hidden=(8,))
    obs, raw, logp, adv = _batch(policy)
    new_policy, m = _jit_step(policy, obs, raw, logp, adv.at[0].set(jnp.nan), **HP)
    assert float(m["accepted"]) == 0.0
    assert float(m["kl"]) == 0.0 and float(m["improvement"]) == 0.0
    _assert_unchanged(policy, new_policy)

"""Tests for walkerjax.algos.gae against plain-python references."""

import jax
import jax.numpy as jnp
import numpy as np

from walkerjax.algos.gae import gae


def gae_loop(r, v, nv, term, done, gamma, lam):
    """Reference: the GAE recursion written as an explicit backwards loop."""
    T = r.shape[0]
    adv = np.zeros_like(r)
    nxt = np.zeros_like(r[0])
    for t in reversed(range(T)):
        delta = r[t] + gamma * (1 - term[t]) * nv[t] - v[t]
        nxt = delta + gamma * lam * (1 - done[t]) * nxt
        adv[t] = nxt
    return adv, adv + v


def random_rollout(seed, T=24, N=5):
    rng = np.random.default_rng(seed)
    r = rng.normal(size=(T, N))
    v = rng.normal(size=(T, N))
    nv = rng.normal(size=(T, N))
    term = rng.random((T, N)) < 0.1
    trunc = (rng.random((T, N)) < 0.1) & ~term
    term[3, 0], trunc[7, 0] = True, True  # guarantee both kinds occur
    assert term.any() and trunc.any()
    return r, v, nv, term, term | trunc


def test_matches_loop_reference_with_terminations_and_truncations():
    r, v, nv, term, done = random_rollout(0)
    for gamma, lam in [(0.99, 0.95), (0.9, 0.0), (0.97, 1.0)]:
        adv, ret = gae(*map(jnp.asarray, (r, v, nv, term, done)), gamma, lam)
        ref_adv, ref_ret = gae_loop(r, v, nv, term.astype(float), done.astype(float), gamma, lam)
        np.testing.assert_allclose(adv, ref_adv, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(ret, ref_ret, rtol=1e-5, atol=1e-5)


def test_lambda_one_gives_bootstrapped_monte_carlo_return():
    """With lam=1 and next_values[t] == values[t+1] inside episodes, returns are
    discounted reward sums bootstrapped with V(s') only at truncations."""
    T, gamma = 12, 0.9
    rng = np.random.default_rng(1)
    r = rng.normal(size=T)
    nv = rng.normal(size=T)
    term = np.zeros(T); term[4] = 1.0          # failure at t=4
    done = term.copy(); done[8] = 1.0          # truncation at t=8; rollout cut at T-1
    v = np.concatenate([[rng.normal()], nv[:-1]])
    v[[5, 9]] = rng.normal(size=2)            # episode starts: fresh reset states
    _, ret = gae(*map(jnp.asarray, (r, v, nv, term, done)), gamma, 1.0)
    ends = np.flatnonzero(done)
    for t in range(T):
        end = next((e for e in ends if e >= t), T - 1)
        disc = gamma ** np.arange(end - t + 1)
        ref = np.sum(disc * r[t:end + 1]) + gamma ** (end - t + 1) * (1 - term[end]) * nv[end]
        np.testing.assert_allclose(ret[t], ref, rtol=1e-5, atol=1e-6)


def test_truncation_bootstraps_termination_does_not():
    r = jnp.array([1.0, 1.0])
    v = jnp.array([0.0, 0.0])
    nv = jnp.array([10.0, 10.0])
    term = jnp.array([True, False])
    done = jnp.array([True, True])  # t=0 terminated, t=1 truncated
    adv, _ = gae(r, v, nv, term, done, 0.5, 0.9)
    np.testing.assert_allclose(adv, [1.0, 1.0 + 0.5 * 10.0], rtol=1e-6)


def test_traced_gamma_lambda_jit_and_vmap():
    r, v, nv, term, done = map(jnp.asarray, random_rollout(2, T=10, N=3))
    gammas = jnp.array([0.9, 0.99])
    lams = jnp.array([0.8, 0.95])
    f = jax.jit(jax.vmap(gae, in_axes=(None,) * 5 + (0, 0)))
    adv, ret = f(r, v, nv, term, done, gammas, lams)
    assert adv.shape == (2, 10, 3)
    for i in range(2):
        ref_adv, ref_ret = gae_loop(*map(np.asarray, (r, v, nv, term * 1.0, done * 1.0)),
                                    float(gammas[i]), float(lams[i]))
        np.testing.assert_allclose(adv[i], ref_adv, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(ret[i], ref_ret, rtol=1e-5, atol=1e-5)

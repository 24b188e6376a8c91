"""Tests for walkerjax.networks: MLP init/forward, Distribution maths, policies."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from walkerjax.networks import (
    ARCHITECTURES,
    MLP,
    Distribution,
    GaussianPolicy,
    ValueNet,
)

KEY = jax.random.PRNGKey(0)


def np_gauss_logpdf(x, loc, std):
    return -0.5 * ((x - loc) / std) ** 2 - np.log(std) - 0.5 * np.log(2 * np.pi)


def np_squashed_logpdf(y, loc, std, h=1e-6):
    """log density of y = tanh(x), x ~ N(loc, std): N(atanh y) * |d atanh/dy| (numeric)."""
    y = np.asarray(y, np.float64)
    x = np.arctanh(y)
    dxdy = (np.arctanh(y + h) - np.arctanh(y - h)) / (2 * h)
    return np.sum(np_gauss_logpdf(x, loc, std) + np.log(np.abs(dxdy)), axis=-1)


def make_dist(loc, std, squash):
    return Distribution(
        loc=jnp.asarray(loc, jnp.float32),
        log_std=jnp.log(jnp.asarray(std, jnp.float32)),
        squash=squash,
    )


# ---------------------------------------------------------------- MLP


def test_mlp_init_orthogonal_and_zero_bias():
    mlp = MLP(7, 3, (16, 5), KEY, final_scale=0.3)
    gains = [math.sqrt(2), math.sqrt(2), 0.3]
    shapes = [(16, 7), (5, 16), (3, 5)]
    assert len(mlp.weights) == len(mlp.biases) == 3
    for w, b, gain, shape in zip(mlp.weights, mlp.biases, gains, shapes):
        w = np.asarray(w)
        assert w.shape == shape and b.shape == shape[:1]
        # A (semi-)orthogonal matrix scaled by `gain` has all singular values == gain.
        np.testing.assert_allclose(np.linalg.svd(w, compute_uv=False), gain, rtol=1e-5)
        np.testing.assert_array_equal(np.asarray(b), 0.0)


def test_mlp_forward_matches_numpy_and_vmap():
    mlp = MLP(4, 2, (8, 8), KEY, activation=jax.nn.relu)
    # Non-zero biases so the reference also checks bias handling.
    mlp = eqx.tree_at(
        lambda m: m.biases, mlp, tuple(jnp.linspace(-1, 1, b.shape[0]) for b in mlp.biases)
    )
    x = np.asarray(jax.random.normal(jax.random.PRNGKey(1), (6, 4)))
    h = x
    for i, (w, b) in enumerate(zip(mlp.weights, mlp.biases)):
        h = h @ np.asarray(w).T + np.asarray(b)
        if i < len(mlp.weights) - 1:
            h = np.maximum(h, 0.0)
    out = jax.vmap(mlp)(jnp.asarray(x))
    assert out.shape == (6, 2)
    np.testing.assert_allclose(out, h, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(mlp(jnp.asarray(x[0])), h[0], rtol=1e-5, atol=1e-6)


def test_architectures_table():
    assert ARCHITECTURES == {
        "tiny": ((64, 64), (128, 128, 128)),
        "small": ((128,) * 4, (256,) * 6),
        "medium": ((256,) * 6, (512,) * 8),
        "deep": ((512,) * 6, (1024,) * 8),
        "deepXL": ((512,) * 12, (1024,) * 14),
    }


# ---------------------------------------------------------------- Distribution


def test_gaussian_log_prob_matches_numpy_and_normalises():
    loc, std = np.array([0.3, -1.0, 2.0]), np.array([0.5, 1.2, 0.1])
    d = make_dist(loc, std, squash=False)
    x = np.array([[0.1, 0.0, 2.05], [1.0, -3.0, 1.9]])
    ref = np.sum(np_gauss_logpdf(x, loc, std), axis=-1)
    np.testing.assert_allclose(jax.vmap(d.log_prob)(jnp.asarray(x)), ref, rtol=1e-5)
    # 1-D density integrates to one.
    d1 = make_dist([0.3], [0.5], squash=False)
    grid = np.linspace(-6, 6, 20001)
    dens = np.exp(np.asarray(jax.vmap(d1.log_prob)(jnp.asarray(grid[:, None]))))
    np.testing.assert_allclose(np.trapezoid(dens, grid), 1.0, rtol=1e-4)


def test_squashed_log_prob_matches_numerical_density_1d():
    loc, std = np.array([0.4]), np.array([0.7])
    d = make_dist(loc, std, squash=True)
    raw = np.linspace(-2.5, 2.5, 11)[:, None]
    y = np.tanh(raw)
    ref = np_squashed_logpdf(y, loc, std)
    got = jax.vmap(d.log_prob)(jnp.asarray(raw, jnp.float32))
    np.testing.assert_allclose(got, ref, rtol=1e-4, atol=1e-4)
    # The squashed density integrates to one over y in (-1, 1).
    yg = np.linspace(-1 + 1e-6, 1 - 1e-6, 200001)
    lp = jax.vmap(d.log_prob)(jnp.asarray(np.arctanh(yg)[:, None], jnp.float32))
    np.testing.assert_allclose(np.trapezoid(np.exp(np.asarray(lp)), yg), 1.0, rtol=1e-3)


def test_squashed_log_prob_matches_numerical_density_multid():
    loc, std = np.array([0.4, -1.1, 0.0, 2.0]), np.array([0.7, 0.3, 1.5, 0.9])
    d = make_dist(loc, std, squash=True)
    raw = np.asarray(jax.random.normal(jax.random.PRNGKey(3), (5, 4))) * 1.5
    ref = np_squashed_logpdf(np.tanh(raw), loc, std)
    got = jax.vmap(d.log_prob)(jnp.asarray(raw, jnp.float32))
    np.testing.assert_allclose(got, ref, rtol=1e-4, atol=1e-3)


def test_squashed_log_prob_stable_for_large_raw():
    d = make_dist([0.0, 0.0], [1.0, 1.0], squash=True)
    raw = np.array([30.0, -45.0])
    # log(1 - tanh(x)^2) = log sech^2 x = 2 (log 2 - logaddexp(x, -x)), in float64.
    log_sech2 = 2 * (np.log(2) - np.logaddexp(raw, -raw))
    ref = np.sum(np_gauss_logpdf(raw, 0.0, 1.0) - log_sech2)
    got = d.log_prob(jnp.asarray(raw, jnp.float32))
    assert np.isfinite(got)
    np.testing.assert_allclose(got, ref, rtol=1e-5)


def test_widened_distribution_scales_the_std_and_keeps_the_mean():
    loc, std = np.array([0.5, -2.0]), np.array([0.3, 1.5])
    for squash in (False, True):
        d = make_dist(loc, std, squash).widened(0.25)
        raw = jax.vmap(d.sample)(jax.random.split(KEY, 40000))
        np.testing.assert_allclose(raw.std(0), 0.25 * std, rtol=0.02)
        np.testing.assert_allclose(d.mode(), np.tanh(loc) if squash else loc, rtol=1e-6)
        ref = make_dist(loc, 0.25 * std, squash)
        np.testing.assert_allclose(jax.vmap(d.log_prob)(raw[:100]),
                                   jax.vmap(ref.log_prob)(raw[:100]), rtol=1e-5)


def test_sample_moments_and_postprocess():
    loc, std = np.array([0.5, -2.0]), np.array([0.3, 1.5])
    for squash in (False, True):
        d = make_dist(loc, std, squash)
        raw = jax.vmap(d.sample)(jax.random.split(KEY, 40000))
        # sample() returns the raw Gaussian draw even when squashed.
        np.testing.assert_allclose(raw.mean(0), loc, atol=0.03)
        np.testing.assert_allclose(raw.std(0), std, rtol=0.02)
        expected = np.tanh(loc) if squash else loc
        np.testing.assert_allclose(d.mode(), expected, rtol=1e-6)
        np.testing.assert_allclose(
            d.postprocess(raw[:5]), np.tanh(raw[:5]) if squash else raw[:5], rtol=1e-6
        )


def test_squashed_sampling_consistent_with_log_prob():
    """E[y^2] by sampling y = tanh(x) equals the integral of y^2 * exp(log_prob)."""
    d = make_dist([0.8], [0.6], squash=True)
    y_mc = jnp.tanh(jax.vmap(d.sample)(jax.random.split(KEY, 100000)))[:, 0]
    yg = np.linspace(-1 + 1e-6, 1 - 1e-6, 200001)
    dens = np.exp(np.asarray(jax.vmap(d.log_prob)(jnp.asarray(np.arctanh(yg)[:, None]))))
    for f in (lambda y: y, lambda y: y**2):
        np.testing.assert_allclose(
            np.mean(f(np.asarray(y_mc))), np.trapezoid(f(yg) * dens, yg), atol=5e-3
        )


def test_entropy_gaussian_closed_form_and_mc():
    loc, std = np.array([0.3, -1.0]), np.array([0.5, 2.0])
    d = make_dist(loc, std, squash=False)
    np.testing.assert_allclose(
        d.entropy(KEY), np.sum(0.5 * np.log(2 * np.pi * np.e * std**2)), rtol=1e-6
    )
    x = jax.vmap(d.sample)(jax.random.split(KEY, 50000))
    np.testing.assert_allclose(-jax.vmap(d.log_prob)(x).mean(), d.entropy(KEY), atol=0.02)


def test_entropy_squashed_single_sample_estimate():
    loc, std = np.array([0.3, -1.0]), np.array([0.5, 1.2])
    d = make_dist(loc, std, squash=True)
    key = jax.random.PRNGKey(7)
    x = np.asarray(d.sample(key), np.float64)
    ref = np.sum(0.5 * np.log(2 * np.pi * np.e * std**2)) + np.sum(np.log(1 - np.tanh(x) ** 2))
    np.testing.assert_allclose(d.entropy(key), ref, rtol=1e-5)
    # Averaged over keys it estimates the true squashed entropy -E[log p(y)].
    keys = jax.random.split(KEY, 50000)
    est = jax.vmap(d.entropy)(keys).mean()
    x = jax.vmap(d.sample)(jax.random.split(jax.random.PRNGKey(11), 50000))
    mc = -jax.vmap(d.log_prob)(x).mean()
    np.testing.assert_allclose(est, mc, atol=0.03)
    assert float(est) < float(make_dist(loc, std, False).entropy(key))  # tanh contracts


@pytest.mark.parametrize("squash", [False, True])
def test_kl_closed_form_and_monte_carlo(squash):
    p = make_dist([0.2, -0.5, 1.0], [0.6, 1.1, 0.4], squash)
    q = make_dist([0.0, 0.3, 0.7], [0.9, 0.8, 0.5], squash)
    mu_p, s_p = np.array([0.2, -0.5, 1.0]), np.array([0.6, 1.1, 0.4])
    mu_q, s_q = np.array([0.0, 0.3, 0.7]), np.array([0.9, 0.8, 0.5])
    ref = np.sum(np.log(s_q / s_p) + (s_p**2 + (mu_p - mu_q) ** 2) / (2 * s_q**2) - 0.5)
    np.testing.assert_allclose(p.kl(q), ref, rtol=1e-5)
    np.testing.assert_allclose(p.kl(p), 0.0, atol=1e-6)
    assert abs(float(p.kl(q)) - float(q.kl(p))) > 1e-3  # KL is asymmetric here
    x = jax.vmap(p.sample)(jax.random.split(KEY, 100000))
    mc = jnp.mean(jax.vmap(p.log_prob)(x) - jax.vmap(q.log_prob)(x))
    np.testing.assert_allclose(mc, p.kl(q), atol=0.02)


# ---------------------------------------------------------------- policies


def test_policy_state_independent_std():
    pol = GaussianPolicy(5, 3, (16,), KEY, state_dependent_std=False, squash=False, init_std=0.3)
    np.testing.assert_allclose(pol.log_std, np.log(0.3) * np.ones(3), rtol=1e-6)
    obs = jax.random.normal(jax.random.PRNGKey(1), (5,))
    d = pol.dist(obs)
    np.testing.assert_allclose(d.loc, pol.mlp(obs), rtol=1e-6)
    np.testing.assert_allclose(d.log_std, np.log(0.3) * np.ones(3), rtol=1e-6)
    assert not d.squash
    np.testing.assert_allclose(pol(obs), d.loc, rtol=1e-6)
    # log_std is a trainable leaf: it receives a gradient through log_prob.
    g = eqx.filter_grad(lambda p: p.dist(obs).log_prob(jnp.ones(3)))(pol)
    assert np.all(np.abs(np.asarray(g.log_std)) > 1e-3)


def test_policy_state_dependent_std_softplus_and_floor():
    pol = GaussianPolicy(5, 2, (16, 16), KEY, state_dependent_std=True, squash=True,
                         init_std=0.8, min_std=1e-2)
    assert pol.log_std is None
    obs = jax.random.normal(jax.random.PRNGKey(1), (4, 5))
    d = jax.vmap(pol.dist)(obs)
    out = np.asarray(jax.vmap(pol.mlp)(obs), np.float64)
    assert out.shape == (4, 4)
    np.testing.assert_allclose(d.loc, out[:, :2], rtol=1e-5)
    np.testing.assert_allclose(
        np.exp(d.log_std), np.log1p(np.exp(out[:, 2:])) + 1e-2, rtol=1e-5
    )
    # Small policy head => initial std close to init_std.
    np.testing.assert_allclose(np.exp(d.log_std), 0.8, rtol=0.05)
    # Squashed deterministic action is tanh(loc), inside (-1, 1).
    np.testing.assert_allclose(jax.vmap(pol)(obs), np.tanh(out[:, :2]), rtol=1e-5)
    # Very negative pre-std hits the min_std floor.
    low = eqx.tree_at(lambda p: p.mlp.biases[-1], pol, jnp.array([0.0, 0.0, -100.0, -100.0]))
    np.testing.assert_allclose(np.exp(low.dist(obs[0]).log_std), 1e-2, rtol=1e-4)


def test_value_net_scalar():
    v = ValueNet(6, (8, 8), KEY)
    obs = jax.random.normal(KEY, (3, 6))
    out = jax.vmap(v)(obs)
    assert v(obs[0]).shape == ()
    np.testing.assert_allclose(out, jax.vmap(v.mlp)(obs)[:, 0], rtol=1e-6)
    assert np.std(np.asarray(out)) > 0  # depends on the observation

"""Tests for walkerjax.algos.bc losses and R^2 against numpy references."""

import jax.numpy as jnp
import numpy as np
import pytest

from walkerjax.algos.bc import bc_loss, r2_per_dim

RNG = np.random.default_rng(0)
TARGET = RNG.normal(size=(64, 3))
# Residuals span both Huber regimes (|e| < 1 and |e| > 1).
PRED = TARGET + RNG.normal(size=(64, 3)) * 1.5


def np_huber(e, delta=1.0):
    a = np.abs(e)
    return np.where(a <= delta, 0.5 * e**2, delta * (a - 0.5 * delta))


def test_bc_losses_match_numpy():
    e = PRED - TARGET
    assert np.any(np.abs(e) < 1) and np.any(np.abs(e) > 1)
    mse, l1, huber = np.mean(e**2), np.mean(np.abs(e)), np.mean(np_huber(e))
    refs = {"mse": mse, "l1": l1, "huber": huber, "combined": (mse + l1 + huber) / 3}
    p, t = jnp.asarray(PRED, jnp.float32), jnp.asarray(TARGET, jnp.float32)
    for kind, ref in refs.items():
        np.testing.assert_allclose(bc_loss(p, t, kind), ref, rtol=1e-5, err_msg=kind)
    assert len({round(float(v), 4) for v in refs.values()}) == 4  # kinds are distinguishable


def test_bc_loss_unknown_kind_names_allowed():
    with pytest.raises(ValueError, match="mse.*huber.*l1.*combined"):
        bc_loss(jnp.zeros(3), jnp.zeros(3), "l2")


def test_r2_per_dim():
    pred = TARGET.copy()
    pred[:, 1] = TARGET[:, 1].mean()  # predicting the mean => R^2 = 0
    pred[:, 2] = PRED[:, 2]
    res = np.sum((TARGET - pred) ** 2, 0)
    tot = np.sum((TARGET - TARGET.mean(0)) ** 2, 0)
    r2 = r2_per_dim(jnp.asarray(pred, jnp.float32), jnp.asarray(TARGET, jnp.float32))
    assert r2.shape == (3,)
    np.testing.assert_allclose(r2, 1 - res / tot, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(r2[:2], [1.0, 0.0], atol=1e-6)
    # Leading dims are flattened into samples.
    r2_3d = r2_per_dim(jnp.asarray(pred.reshape(8, 8, 3)), jnp.asarray(TARGET.reshape(8, 8, 3)))
    np.testing.assert_allclose(r2_3d, r2, rtol=1e-5)

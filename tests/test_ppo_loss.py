"""Tests for walkerjax.algos.ppo.ppo_loss against a numpy re-derivation."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from walkerjax.algos.ppo import PPOBatch, ppo_loss
from walkerjax.networks import GaussianPolicy, ValueNet

OBS, ACT, B = 3, 2, 8
EPS = 0.2
RATIOS = np.array([0.5, 0.6, 0.95, 1.05, 1.3, 2.0, 0.7, 1.5])
ADV = np.array([1.0, -2.0, 0.5, -0.3, 2.0, -1.0, -0.5, 1.5])


def np_log_prob(raw, loc, log_std, squash):
    std = np.exp(log_std)
    lp = -0.5 * ((raw - loc) / std) ** 2 - log_std - 0.5 * np.log(2 * np.pi)
    if squash:
        lp = lp - np.log(1 - np.tanh(raw) ** 2)
    return lp.sum(-1)


def setup(squash, seed=0, ratios=RATIOS, adv=ADV):
    k_pol, k_val, k_obs = jax.random.split(jax.random.PRNGKey(seed), 3)
    policy = GaussianPolicy(OBS, ACT, (8,), k_pol, state_dependent_std=False, squash=squash,
                            init_std=0.6)
    # Give the policy a non-trivial, per-dimension std and mean.
    policy = eqx.tree_at(
        lambda p: (p.log_std, p.mlp.weights[-1]),
        policy,
        (jnp.array([-0.7, 0.2]), policy.mlp.weights[-1] * 100.0),
    )
    value_net = ValueNet(OBS, (8,), k_val)
    rng = np.random.default_rng(seed)
    obs = np.asarray(jax.random.normal(k_obs, (B, OBS)), np.float64) * 2.0
    dist = jax.vmap(policy.dist)(jnp.asarray(obs, jnp.float32))
    loc, log_std = np.asarray(dist.loc, np.float64), np.asarray(dist.log_std, np.float64)
    assert np.abs(loc).max() > 0.5  # large enough that tanh(loc) differs from loc
    raw = loc + np.exp(log_std) * rng.normal(size=(B, ACT))
    new_lp = np_log_prob(raw, loc, log_std, squash)
    batch = dict(
        obs=obs,
        raw_action=raw,
        log_prob=new_lp - np.log(ratios),  # => pi_new / pi_old == ratios
        advantage=adv,
        target=rng.normal(size=B),
        expert_action=np.tanh(rng.normal(size=(B, ACT))),
    )
    values = np.asarray(jax.vmap(value_net)(jnp.asarray(obs, jnp.float32)), np.float64)
    jbatch = PPOBatch(**{k: jnp.asarray(v, jnp.float32) for k, v in batch.items()})
    return policy, value_net, jbatch, batch, loc, log_std, values


def np_ppo(batch, loc, log_std, values, ent_samples, squash, coefs, normalize):
    clip_eps, vf_coef, ent_coef, imitation_coef = coefs
    new_lp = np_log_prob(batch["raw_action"], loc, log_std, squash)
    ratio = np.exp(new_lp - batch["log_prob"])
    adv = batch["advantage"]
    if normalize:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    unclipped, clipped = ratio * adv, np.clip(ratio, 1 - clip_eps, 1 + clip_eps) * adv
    policy_loss = -np.mean(np.minimum(unclipped, clipped))
    value_loss = 0.5 * np.mean((values - batch["target"]) ** 2)
    ent = np.sum(0.5 * np.log(2 * np.pi * np.e) + log_std, -1)
    if squash:
        x = loc + np.exp(log_std) * ent_samples
        ent = ent + np.sum(np.log(1 - np.tanh(x) ** 2), -1)
    entropy = ent.mean()
    mode = np.tanh(loc) if squash else loc
    imitation = np.mean(np.sum((mode - batch["expert_action"]) ** 2, -1))
    total = policy_loss + vf_coef * value_loss - ent_coef * entropy + imitation_coef * imitation
    metrics = dict(
        policy_loss=policy_loss, value_loss=value_loss, entropy=entropy,
        imitation_loss=imitation, approx_kl=np.mean((ratio - 1) - np.log(ratio)),
        clip_fraction=np.mean(np.abs(ratio - 1) > clip_eps),
    )
    return total, metrics, unclipped, clipped


@pytest.mark.parametrize("squash", [False, True])
@pytest.mark.parametrize("normalize", [True, False])
def test_ppo_loss_matches_numpy(squash, normalize):
    policy, value_net, jbatch, batch, loc, log_std, values = setup(squash)
    key = jax.random.PRNGKey(42)
    # Entropy sample i uses split(key, B)[i] (documented contract).
    ent_samples = np.asarray(
        jax.vmap(lambda k: jax.random.normal(k, (ACT,)))(jax.random.split(key, B)), np.float64
    )
    coefs = (EPS, 0.7, 0.05, 0.3)
    loss_fn = jax.jit(
        lambda p, v, b, k, c: ppo_loss(
            p, v, b, k, clip_eps=c[0], vf_coef=c[1], ent_coef=c[2], imitation_coef=c[3],
            normalize_advantage=normalize,
        )
    )
    total, metrics = loss_fn(policy, value_net, jbatch, key, jnp.asarray(coefs))
    ref_total, ref_metrics, unclipped, clipped = np_ppo(
        batch, loc, log_std, values, ent_samples, squash, coefs, normalize
    )
    # Precondition: the data exercises clipping on both sides of the trust region.
    ratio = RATIOS
    active = clipped < unclipped
    assert np.any(active & (ratio > 1 + EPS)) and np.any(active & (ratio < 1 - EPS))
    assert np.any(~active & (np.abs(ratio - 1) > EPS))  # pessimistic unclipped branch too
    np.testing.assert_allclose(total, ref_total, rtol=1e-4, atol=1e-5)
    assert set(metrics) == set(ref_metrics)
    for name, ref in ref_metrics.items():
        np.testing.assert_allclose(metrics[name], ref, rtol=1e-4, atol=1e-5, err_msg=name)
    np.testing.assert_allclose(metrics["clip_fraction"], 6 / 8)  # all but 0.95, 1.05


def test_coefficients_can_be_vmapped():
    policy, value_net, jbatch, *_ = setup(squash=True)
    key = jax.random.PRNGKey(0)

    def total(ent_coef, imitation_coef):
        return ppo_loss(policy, value_net, jbatch, key, clip_eps=EPS, vf_coef=0.5,
                        ent_coef=ent_coef, imitation_coef=imitation_coef)

    ents, imits = jnp.array([0.0, 0.1, 0.2]), jnp.array([0.0, 1.0, 2.0])
    losses, metrics = jax.vmap(total)(ents, imits)
    base = losses[0]
    expected = base - ents * metrics["entropy"][0] + imits * metrics["imitation_loss"][0]
    np.testing.assert_allclose(losses, expected, rtol=1e-5)
    assert not np.allclose(losses[1], losses[0])


def _policy_grad_norm(ratios, adv):
    policy, value_net, jbatch, *_ = setup(squash=False, ratios=ratios, adv=adv)
    grad = eqx.filter_grad(
        lambda p: ppo_loss(p, value_net, jbatch, jax.random.PRNGKey(0), clip_eps=EPS,
                           vf_coef=0.0, ent_coef=0.0, imitation_coef=0.0,
                           normalize_advantage=False)[0]
    )(policy)
    leaves = jax.tree_util.tree_leaves(eqx.filter(grad, eqx.is_inexact_array))
    return float(sum(jnp.sum(g**2) for g in leaves))


def test_clipped_samples_give_no_policy_gradient():
    n = B // 2
    # ratio above 1+eps with A>0 and below 1-eps with A<0: the clipped branch is flat.
    ratios = np.r_[[1.5] * n, [0.5] * n]
    adv = np.r_[[1.0] * n, [-1.0] * n]
    assert _policy_grad_norm(ratios, adv) == 0.0
    # Inside the trust region the surrogate has a gradient.
    assert _policy_grad_norm(np.ones(B), adv) > 1e-8

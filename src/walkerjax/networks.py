"""Equinox policy and value networks.

All modules act on a single (unbatched) observation vector; use ``jax.vmap``
(or ``eqx.filter_vmap``) for batches.
"""

from __future__ import annotations

import math
from typing import Callable

import equinox as eqx
import jax
import jax.numpy as jnp

# Named (policy_hidden, value_hidden) layer sizes.
ARCHITECTURES: dict[str, tuple[tuple[int, ...], tuple[int, ...]]] = {
    "tiny": ((64, 64), (128, 128, 128)),
    "small": ((128,) * 4, (256,) * 6),
    "medium": ((256,) * 6, (512,) * 8),
    "deep": ((512,) * 6, (1024,) * 8),
    "deepXL": ((512,) * 12, (1024,) * 14),
}

# Output-layer gains: a near-zero policy head starts the policy close to its
# mean-zero prior (the usual PPO choice); the value head uses unit gain.
_POLICY_HEAD_SCALE = 0.01
_VALUE_HEAD_SCALE = 1.0
_LOG_2 = math.log(2.0)


class MLP(eqx.Module):
    """Fully connected network with orthogonal weights and zero biases.

    Hidden layers use gain ``sqrt(2)``, the last layer ``final_scale``; the
    activation is applied after every layer except the last.
    """

    weights: tuple[jax.Array, ...]  # each (out, in)
    biases: tuple[jax.Array, ...]
    activation: Callable[[jax.Array], jax.Array] = eqx.field(static=True)

    def __init__(
        self,
        in_size: int,
        out_size: int,
        hidden: tuple[int, ...],
        key: jax.Array,
        activation: Callable[[jax.Array], jax.Array] = jax.nn.tanh,
        final_scale: float = 1.0,
    ):
        sizes = (in_size, *hidden, out_size)
        keys = jax.random.split(key, len(sizes) - 1)
        gains = (math.sqrt(2.0),) * len(hidden) + (final_scale,)
        self.weights = tuple(
            jax.nn.initializers.orthogonal(gain)(k, (n_out, n_in))
            for k, gain, n_in, n_out in zip(keys, gains, sizes[:-1], sizes[1:])
        )
        self.biases = tuple(jnp.zeros(n) for n in sizes[1:])
        self.activation = activation

    def __call__(self, x: jax.Array) -> jax.Array:
        for w, b in zip(self.weights[:-1], self.biases[:-1]):
            x = self.activation(w @ x + b)
        return self.weights[-1] @ x + self.biases[-1]


def _log_det_tanh_jacobian(raw: jax.Array) -> jax.Array:
    """Elementwise ``log(1 - tanh(raw)^2)``, stable for large ``|raw|``."""
    return 2.0 * (_LOG_2 - raw - jax.nn.softplus(-2.0 * raw))


class Distribution(eqx.Module):
    """Diagonal Gaussian over the raw (pre-squash) action, optionally tanh-squashed.

    ``loc`` and ``log_std`` have shape ``(..., action_dim)``; reductions are over
    the last axis, so a batched Distribution (e.g. from ``jax.vmap(policy.dist)``)
    can be used directly. Actions in env space are ``postprocess(raw)``.
    """

    loc: jax.Array
    log_std: jax.Array
    squash: bool = eqx.field(static=True)

    def sample(self, key: jax.Array) -> jax.Array:
        """Draw a raw (pre-squash) action."""
        return self.loc + jnp.exp(self.log_std) * jax.random.normal(
            key, self.loc.shape, self.loc.dtype
        )

    def log_prob(self, raw: jax.Array) -> jax.Array:
        """Log-density of the env-space action ``postprocess(raw)``, summed over dims.

        With ``squash`` this includes the tanh change of variables
        ``-sum log(1 - tanh(raw)^2)``.
        """
        z = (raw - self.loc) * jnp.exp(-self.log_std)
        logp = -0.5 * z**2 - self.log_std - 0.5 * jnp.log(2.0 * jnp.pi)
        if self.squash:
            logp = logp - _log_det_tanh_jacobian(raw)
        return jnp.sum(logp, axis=-1)

    def entropy(self, key: jax.Array) -> jax.Array:
        """Entropy of the action distribution.

        Closed form for the Gaussian; with ``squash`` it adds the single-sample
        estimate of ``E[log|d tanh/dx|]`` at ``sample(key)`` (as Brax does), so
        the result is an unbiased estimate of the squashed entropy.
        """
        ent = jnp.sum(0.5 + 0.5 * jnp.log(2.0 * jnp.pi) + self.log_std, axis=-1)
        if self.squash:
            ent = ent + jnp.sum(_log_det_tanh_jacobian(self.sample(key)), axis=-1)
        return ent

    def postprocess(self, raw: jax.Array) -> jax.Array:
        """Map a raw action to env space (tanh when squashed)."""
        return jnp.tanh(raw) if self.squash else raw

    def mode(self) -> jax.Array:
        """Deterministic env-space action ``postprocess(loc)``."""
        return self.postprocess(self.loc)

    def widened(self, factor: float | jax.Array) -> Distribution:
        """The same mean with the std multiplied by ``factor`` (PPO's ``std_scale``)."""
        return Distribution(self.loc, self.log_std + jnp.log(factor), self.squash)

    def kl(self, other: Distribution) -> jax.Array:
        """Closed-form ``KL(self || other)`` of the underlying Gaussians.

        Also exact for the squashed distributions: KL is invariant under the
        shared tanh bijection.
        """
        var_ratio = jnp.exp(2.0 * (self.log_std - other.log_std))
        mean_term = ((self.loc - other.loc) * jnp.exp(-other.log_std)) ** 2
        return jnp.sum(
            other.log_std - self.log_std + 0.5 * (var_ratio + mean_term) - 0.5,
            axis=-1,
        )


class GaussianPolicy(eqx.Module):
    """Gaussian (optionally tanh-squashed) policy over a continuous action space.

    With ``state_dependent_std`` the MLP outputs ``(loc, pre_std)`` and
    ``std = softplus(pre_std) + min_std`` (Brax's NormalTanhDistribution); the
    ``pre_std`` output biases start at ``softplus^-1(init_std - min_std)`` so the
    initial std is about ``init_std``. Otherwise ``log_std`` is a learned,
    state-independent vector initialised to ``log(init_std)``.
    """

    mlp: MLP
    log_std: jax.Array | None
    action_size: int = eqx.field(static=True)
    state_dependent_std: bool = eqx.field(static=True)
    squash: bool = eqx.field(static=True)
    min_std: float = eqx.field(static=True)

    def __init__(
        self,
        obs_size: int,
        action_size: int,
        hidden: tuple[int, ...],
        key: jax.Array,
        state_dependent_std: bool,
        squash: bool,
        init_std: float = 0.5,
        min_std: float = 1e-3,
    ):
        if state_dependent_std and init_std <= min_std:
            raise ValueError(f"init_std ({init_std}) must exceed min_std ({min_std})")
        out_size = 2 * action_size if state_dependent_std else action_size
        mlp = MLP(obs_size, out_size, hidden, key, final_scale=_POLICY_HEAD_SCALE)
        if state_dependent_std:
            pre_std_bias = math.log(math.expm1(init_std - min_std))
            bias = jnp.zeros(out_size).at[action_size:].set(pre_std_bias)
            mlp = eqx.tree_at(lambda m: m.biases[-1], mlp, bias)
            self.log_std = None
        else:
            self.log_std = jnp.full((action_size,), math.log(init_std))
        self.mlp = mlp
        self.action_size = action_size
        self.state_dependent_std = state_dependent_std
        self.squash = squash
        self.min_std = min_std

    def dist(self, obs: jax.Array) -> Distribution:
        """Action distribution at ``obs``."""
        out = self.mlp(obs)
        if self.state_dependent_std:
            loc, pre_std = out[: self.action_size], out[self.action_size :]
            log_std = jnp.log(jax.nn.softplus(pre_std) + self.min_std)
        else:
            loc, log_std = out, self.log_std
        return Distribution(loc=loc, log_std=log_std, squash=self.squash)

    def __call__(self, obs: jax.Array) -> jax.Array:
        """Deterministic env-space action."""
        return self.dist(obs).mode()


class ValueNet(eqx.Module):
    """State-value function ``V(obs) -> scalar``."""

    mlp: MLP

    def __init__(self, obs_size: int, hidden: tuple[int, ...], key: jax.Array):
        self.mlp = MLP(obs_size, 1, hidden, key, final_scale=_VALUE_HEAD_SCALE)

    def __call__(self, obs: jax.Array) -> jax.Array:
        return self.mlp(obs)[0]

"""Environment registry: ``make_env(name, **overrides)`` builds a wrapped, ready-to-use env."""

from __future__ import annotations

import inspect
from typing import Callable

from walkerjax.envs.base import BACKENDS, Env, MjxEnv, State, check_protocol
from walkerjax.envs.wrappers import AutoResetWrapper, EpisodeWrapper, VmapWrapper, Wrapper

# name -> (constructor, default episode length in seconds, default constructor options)
_REGISTRY: dict[str, tuple[Callable[..., MjxEnv], float, dict]] = {}


def register(name: str, ctor: Callable[..., MjxEnv], episode_seconds: float,
             defaults: dict | None = None) -> None:
    """Registers env ``name``: ``make_env(name, **overrides)`` builds ``ctor(**defaults, **overrides)``
    with an episode limit of ``episode_seconds`` (unless the call gives its own)."""
    _REGISTRY[name] = (ctor, episode_seconds, dict(defaults or {}))


def available() -> list[str]:
    return sorted(_REGISTRY)


def has_expert(name: str) -> bool:
    """Whether env ``name`` provides ``expert_action`` (known from its class, nothing is built)."""
    return callable(getattr(_REGISTRY[name][0], "expert_action", None))


def make_env(name: str, *, episode_seconds: float | None = None, auto_reset: bool = True,
             **overrides) -> Env:
    """Builds env ``name`` with its keyword ``overrides``, an episode limit and auto-reset.

    The returned env acts on one environment; ``jax.vmap`` (or ``VmapWrapper``) batches it. The
    raw env is ``env.unwrapped``; ``env.mj_model`` is the MuJoCo model. An env that breaks the
    :class:`~walkerjax.envs.base.Env` protocol raises ``TypeError`` naming what it lacks.
    """
    if name not in _REGISTRY:
        raise ValueError(f"unknown env {name!r}; available envs: {', '.join(available())}")
    ctor, default_seconds, defaults = _REGISTRY[name]
    allowed = set(inspect.signature(ctor).parameters)
    unknown = sorted(set(overrides) - allowed)
    if unknown:
        raise ValueError(f"unknown option(s) {unknown} for env {name!r}; allowed: {sorted(allowed)}")
    env = check_protocol(ctor(**{**defaults, **overrides}))
    seconds = default_seconds if episode_seconds is None else episode_seconds
    if seconds <= 0:
        raise ValueError(f"episode_seconds must be > 0, got {seconds}")
    env = EpisodeWrapper(env, max(1, round(seconds / env.dt)))
    return AutoResetWrapper(env) if auto_reset else env


def brax_env(name: str, **overrides) -> Env:
    """The raw env ``name`` (no episode limit, no auto-reset), for Brax's trainers, which add
    their own: ``brax.training.agents.ppo.train.train(environment=brax_env(name),
    episode_length=...)``.

    Same ``overrides`` as :func:`make_env`; it is ``make_env(name, **overrides).unwrapped``.
    ``episode_length`` counts control steps (``env.dt`` apart); the env's default episode is
    ``make_env(name).episode_length`` steps. ``env.sys`` is the MJX model that Brax's
    ``randomization_fn`` randomises.
    """
    return make_env(name, auto_reset=False, **overrides).unwrapped


def _register_builtin() -> None:
    from walkerjax.envs.passive_walker import PassiveWalker
    register("passive_walker", PassiveWalker, 10.0)
    from walkerjax.envs.go1 import Go1
    register("go1", Go1, 50.0)
    from walkerjax.envs.bipedal_walker import EPISODE_STEPS, FPS, BipedalWalker
    register("bipedal_walker", BipedalWalker, EPISODE_STEPS[False] / FPS)
    register("bipedal_walker_hardcore", BipedalWalker, EPISODE_STEPS[True] / FPS,
             defaults={"hardcore": True})


_register_builtin()

__all__ = ["BACKENDS", "Env", "MjxEnv", "State", "Wrapper", "EpisodeWrapper", "AutoResetWrapper",
           "VmapWrapper", "make_env", "brax_env", "register", "available", "has_expert"]

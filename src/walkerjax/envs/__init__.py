"""Environment registry: ``make_env(name, **overrides)`` builds a wrapped, ready-to-use env."""

from __future__ import annotations

import importlib.util
import inspect
import re
from typing import Any, Callable

import jax

from walkerjax.envs.base import BACKENDS, STEPPING_MEMBERS, Env, MjxEnv, State, check_protocol
from walkerjax.envs.foreign import BRAX_EPISODE_STEPS, ForeignEnv, adapt, is_foreign
from walkerjax.envs.wrappers import (AutoResetWrapper, EpisodeWrapper, VmapWrapper, Wrapper,
                                     step_batch)

# name -> (constructor, default episode length in seconds or None, default constructor options)
_REGISTRY: dict[str, tuple[Callable[..., Any], float | None, dict]] = {}
_OBJECTS: dict[int, tuple[str, Any]] = {}   # id(env object) -> (its name, the object, kept alive)
_GENERATION: dict[str, int] = {}            # name -> times registered (see registration)


def register(name: str, ctor: Callable[..., Any], episode_seconds: float | None,
             defaults: dict | None = None) -> None:
    """Registers env ``name``: ``make_env(name, **overrides)`` builds ``ctor(**defaults, **overrides)``
    with an episode limit of ``episode_seconds`` (unless the call gives its own).

    ``ctor`` may build a Brax or MuJoCo Playground env: it is adapted (:mod:`walkerjax.envs.foreign`),
    and ``episode_seconds=None`` then takes the env's own episode length. A ``ctor`` without a
    ``backend`` parameter builds an env with its own physics: ``backend`` must stay ``"jax"``."""
    _REGISTRY[name] = (ctor, episode_seconds, dict(defaults or {}))
    _GENERATION[name] = _GENERATION.get(name, 0) + 1


def registration(name: str) -> int:
    """How many times ``name`` has been registered in this process: a program compiled for one
    registration must not serve the env a later ``register(name, ...)`` put in its place."""
    return _GENERATION.get(name, 0)


def is_env_object(env: Any) -> bool:
    """Whether ``env`` is an env object ``TrainConfig(env=...)`` takes: a walkerjax env, or a Brax
    or Playground env."""
    return isinstance(env, Env) or is_foreign(env)


def register_object(env: Any, name: str | None = None) -> str:
    """Registers an env object (a walkerjax env, or a Brax or Playground env, adapted) and returns
    its name: ``name``, else its class name in snake case (``Balance`` -> ``balance``), numbered
    when another env has it. The same object always gets the same name; the registry lives in this
    process only. ``TrainConfig(env=obj)`` calls it."""
    if id(env) in _OBJECTS:
        return _OBJECTS[id(env)][0]
    if not is_env_object(env):
        raise TypeError(f"{type(env).__name__} is not an env: it needs "
                        f"{', '.join(STEPPING_MEMBERS)} (walkerjax, Brax or Playground)")
    if name in _REGISTRY:
        raise ValueError(f"env name {name!r} is taken; choose another")
    adapted = adapt(env.unwrapped if isinstance(env, Env) else env)
    if name is None:
        base = re.sub(r"(?<!^)(?=[A-Z])", "_", type(env).__name__).lower()
        name, k = base, 2
        while name in _REGISTRY:
            name, k = f"{base}_{k}", k + 1
    register(name, lambda: adapted, None)
    _OBJECTS[id(env)] = (name, env)
    return name


def available() -> list[str]:
    return sorted(_REGISTRY)


def has_expert(name: str) -> bool:
    """Whether env ``name`` provides ``expert_action`` (known from its class, nothing is built)."""
    return callable(getattr(_REGISTRY[name][0], "expert_action", None))


def evaluation_options(name: str, options: dict) -> dict:
    """``options`` less env ``name``'s ``training_options``, the options that only shape training
    (BipedalWalker's ``spawn`` and ``fall_reward``): evaluations start and score as the task does."""
    drop = getattr(_REGISTRY[name][0], "training_options", ()) if name in _REGISTRY else ()
    return {k: v for k, v in dict(options).items() if k not in drop}


def supports_native(name: str) -> bool:
    """Whether env ``name`` can run on native C MuJoCo (``backend="mujoco"``)."""
    return bool(getattr(_REGISTRY[name][0], "supports_native", False))


def resolve_backend(name: str, backend: str = "auto", **options) -> str:
    """The physics backend ``backend="auto"`` stands for with env ``name`` and its ``options``
    (any other value is returned as it is): MuJoCo Warp where JAX runs on a GPU and
    ``mujoco_warp`` is installed; on a machine without an accelerator native C MuJoCo
    (``"mujoco"``, faster there for every built-in env: README "Native MuJoCo on CPU") when the
    env supports it with these options; else MJX's JAX implementation. Envs with their own
    physics (Brax, Playground) get ``"jax"``."""
    if backend != "auto":
        return backend
    ctor, _, defaults = _REGISTRY.get(name, (None, None, {}))
    if ctor is None or "backend" not in inspect.signature(ctor).parameters:
        return "jax"
    if jax.default_backend() == "gpu":
        found = all(importlib.util.find_spec(m) is not None for m in ("warp", "mujoco_warp"))
        return "warp" if found else "jax"
    options = {**defaults, **options}
    blocked = any(options.get(k) for k in getattr(ctor, "mjx_only_options", ()))
    return "mujoco" if getattr(ctor, "supports_native", False) and not blocked else "jax"


def make_env(name: str, *, episode_seconds: float | None = None, auto_reset: bool = True,
             **overrides) -> Env:
    """Builds env ``name`` with its keyword ``overrides``, an episode limit and auto-reset.

    The returned env acts on one environment; ``jax.vmap`` (or ``VmapWrapper``) batches it. The
    raw env is ``env.unwrapped``; ``env.mj_model`` is the MuJoCo model. An env that breaks the
    :class:`~walkerjax.envs.base.Env` protocol raises ``TypeError`` naming what it lacks.
    """
    if name not in _REGISTRY:
        raise ValueError(f"unknown env {name!r}; available envs: {', '.join(available())} "
                         "(envs registered at run time, e.g. by TrainConfig(env=<object>), exist "
                         "only in the process that registered them)")
    ctor, default_seconds, defaults = _REGISTRY[name]
    allowed = set(inspect.signature(ctor).parameters)
    if "backend" in overrides:
        overrides["backend"] = resolve_backend(
            name, overrides["backend"], **{k: v for k, v in overrides.items() if k != "backend"})
    if "backend" in overrides and "backend" not in allowed:
        backend = overrides.pop("backend")
        if backend != "jax":
            raise ValueError(f"env {name!r} has its own physics (its constructor takes no "
                             f"backend), so backend={backend!r} does not apply; leave it 'jax'")
    unknown = sorted(set(overrides) - allowed)
    if unknown:
        raise ValueError(f"unknown option(s) {unknown} for env {name!r}; allowed: {sorted(allowed)}")
    env = check_protocol(adapt(ctor(**{**defaults, **overrides})))
    if default_seconds is None:   # the env's own episode length (episode_steps), else Brax's
        default_seconds = (getattr(env, "episode_steps", None) or BRAX_EPISODE_STEPS) * env.dt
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


def _device_put_replicated(x, devices):
    """``jax.device_put_replicated`` as brax 0.14.2's trainers use it: ``x`` with a new leading
    axis, one copy per device (``jax.pmap`` spreads it over them)."""
    return jax.tree.map(lambda a: jax.device_put(
        jax.numpy.broadcast_to(a, (len(devices),) + jax.numpy.shape(a)), devices[0]), x)


def brax_on_this_jax() -> None:
    """Gives ``jax`` the ``device_put_replicated`` that brax 0.14.2's trainers call and newer jax
    removed (a no-op where jax still has it)."""
    if not hasattr(jax, "device_put_replicated"):
        jax.device_put_replicated = _device_put_replicated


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

__all__ = ["BACKENDS", "resolve_backend", "Env", "MjxEnv", "State", "Wrapper", "EpisodeWrapper",
           "AutoResetWrapper", "VmapWrapper", "step_batch", "ForeignEnv", "adapt", "make_env",
           "brax_env", "register", "register_object", "is_env_object", "available", "has_expert"]

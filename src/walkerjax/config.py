"""Training configuration: static settings and traced numeric hyperparameters in one frozen dataclass.

``TrainConfig`` holds everything a run needs. Each field is declared once, with its role, the
values it accepts (a :class:`Rule`) and, for fields only one learner reads, its algorithm:

* **traced** fields (``NUMERIC_FIELDS``: learning rate, clip epsilon, coefficients, gamma,
  lambda, beta0, max KL, ...) become a :class:`HParams` pytree of arrays that the compiled
  training program takes as an *argument*, so ``jax.vmap`` runs many of them (and many seeds)
  at once;
* **static** fields change array shapes or the program (env, backend, algorithm, num_envs,
  rollout length, epochs, minibatches, network sizes, schedules' kinds, reward normalisation,
  the run a warm start reads): a different value means a different compiled program
  (:meth:`TrainConfig.static_key`);
* **run** fields (seed, output, logging, evaluation during training) change neither.

``HParams``, ``NUMERIC_FIELDS``, ``ALGO_FIELDS``, the static key and :meth:`TrainConfig.validate`
are all derived from those declarations. :meth:`TrainConfig.validate` rejects bad values before
anything compiles, naming the field, the value and what is allowed. Files, ``key=value``
overrides and grid axes are parsed into configs by :mod:`walkerjax.config_io`.
"""

from __future__ import annotations

import dataclasses
import numbers
import os
from typing import Any, Callable, Mapping, NamedTuple

import jax.numpy as jnp

from walkerjax.algos.bc import BC_LOSSES
from walkerjax.networks import ARCHITECTURES

ALGOS = ("ppo", "trpo", "bc")
SCHEDULES = ("constant", "linear", "cosine")     # learning rate, entropy coefficient, clip epsilon
BETA_SCHEDULES = ("linear", "exponential")
BACKENDS = ("jax", "warp", "mujoco", "auto")   # walkerjax.envs.base.BACKENDS, and "auto"
LOGGERS = ("none", "csv", "tensorboard", "wandb")   # experiment tracking: walkerjax.loggers
STAGGER = ("off", "clock", "expert")   # first episodes: in step, random step counters, walked by the expert


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and v == v    # not NaN


class ConfigError(ValueError):
    """A bad input (config field, ``env.*`` option, config file, run directory, checkpoint): one
    line naming the field or file, the bad value and what is allowed. The command line prints it
    as ``walkerjax: error: ...`` and exits with code 2, before anything compiles."""


# --- what a field accepts -------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Rule:
    """The values one field accepts: ``problem(value)`` is None for an allowed value, else what is
    allowed, in words (the end of the field's :class:`ConfigError`). ``kind`` tells the file and
    command-line parser (:mod:`walkerjax.config_io`) what to coerce text and lists to."""

    kind: str                                   # "number", "int", "bool", "widths" or "other"
    problem: Callable[[Any], str | None]


def _choice(options: tuple | Callable[[], Any]) -> Rule:
    def problem(v):
        opts = tuple(options() if callable(options) else options)
        return None if isinstance(v, str) and v in opts else f"choose one of {opts}"
    return Rule("other", problem)


def _number(low: float, high: float | None = None, *, open_low: bool = False,
            open_high: bool = False) -> Rule:
    """A number (not NaN) in ``[low, high]``; ``open_*`` exclude an end, ``high=None`` has none."""
    if high is None:
        words = f"must be {'>' if open_low else '>='} {low:g}"
    else:
        words = f"must be in {'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}"

    def problem(v):
        if not _is_number(v):
            hint = (" (a trailing comma makes a tuple)" if isinstance(v, tuple)
                    else " (not NaN)" if isinstance(v, float) else "")
            return f"must be a number{hint}"
        above = v > low if open_low else v >= low
        below = high is None or (v < high if open_high else v <= high)
        return None if above and below else words
    return Rule("number", problem)


def _rule(kind: str, ok: Callable[[Any], bool], allowed: str) -> Rule:
    return Rule(kind, lambda v: None if ok(v) else allowed)


_POSITIVE_INT = _rule("int", lambda v: _is_int(v) and v >= 1, "must be a positive integer")
_COUNT = _rule("int", lambda v: _is_int(v) and v >= 0, "must be a non-negative integer")
_BOOL = _rule("bool", lambda v: isinstance(v, bool), "must be a boolean: true or false")
_SCHEDULE = _choice(SCHEDULES)
_WIDTHS = _rule("widths", lambda v: v is None or (isinstance(v, (tuple, list)) and bool(v) and all(
    _is_int(h) and h >= 1 for h in v)),
    "must be a non-empty tuple of positive layer widths, e.g. (64, 64), or None")


def _available_envs():
    from walkerjax.envs import available
    return available()


def _env_problem(v):
    if isinstance(v, str) and v in _available_envs():
        return None
    return (f"choose one of {tuple(_available_envs())}, or pass an env object (a walkerjax, Brax "
            "or MuJoCo Playground env), or register one (walkerjax.envs.register)")


_ENV = Rule("other", _env_problem)


def _field(role: str, default, rule: Rule, algo: str | None = None):
    """A TrainConfig field of ``role`` (see the module docstring); a dict default is a fresh dict
    per config."""
    kw = dict(default_factory=dict) if isinstance(default, dict) else dict(default=default)
    return dataclasses.field(**kw, metadata={"role": role, "rule": rule, "algo": algo})


def traced(default: float, rule: Rule, algo: str | None = None):
    """A numeric hyperparameter: a leaf of :class:`HParams`, traced in the compiled program."""
    return _field("traced", default, rule, algo)


def static(default, rule: Rule, algo: str | None = None):
    """A setting of the compiled program: part of :meth:`TrainConfig.static_key`."""
    return _field("static", default, rule, algo)


def run(default, rule: Rule):
    """A setting of the run around the program (seed, output): in neither the key nor HParams."""
    return _field("run", default, rule)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run. See the module docstring for traced, static and run fields."""

    # --- what to train ---------------------------------------------------------------------------
    env: str = static("passive_walker", _ENV)    # a registered name; an env object is registered (__post_init__)
    env_overrides: Mapping[str, Any] = static({}, _rule(
        "other", lambda v: isinstance(v, Mapping) and all(isinstance(k, str) for k in v),
        "must be a mapping of env constructor options (env.NAME=...)"))
    episode_seconds: float | None = static(None, _rule(   # None: the env's default episode length
        "number", lambda v: v is None or (_is_number(v) and v > 0),
        "must be a number > 0, or None (the env's episode length)"))
    backend: str = static("auto", _choice(BACKENDS))   # "auto": Warp on GPU, native on CPU (resolve_backend)
    algo: str = static("ppo", _choice(ALGOS))              # "ppo", "trpo", or "bc" (behaviour cloning only)
    # --- budget and batch shapes ---------------------------------------------------------------------
    total_steps: int = static(1_000_000, _POSITIVE_INT)   # env (control) steps over all envs
    num_envs: int = static(256, _POSITIVE_INT)
    rollout_length: int = static(32, _POSITIVE_INT)       # control steps per env per iteration
    stagger_episodes: str = static("off", _choice(STAGGER))   # "clock"/"expert": first episodes at random steps (Program.init)
    epochs: int = static(4, _POSITIVE_INT)                # PPO epochs (TRPO: value-function epochs)
    minibatches: int = static(8, _POSITIVE_INT)
    segments: int = static(10, _POSITIVE_INT)             # compiled calls the run is split into (progress/checkpoints)
    seed: int = run(0, _rule("int", lambda v: _is_int(v) and 0 <= v < 2 ** 32,
                             "must be an integer in [0, 2**32)"))
    # --- networks ------------------------------------------------------------------------------------
    arch: str = static("tiny", _choice(lambda: sorted(ARCHITECTURES)))   # walkerjax.networks.ARCHITECTURES
    policy_hidden: tuple[int, ...] | None = static(None, _WIDTHS)         # overrides arch when set
    value_hidden: tuple[int, ...] | None = static(None, _WIDTHS)
    state_dependent_std: bool = static(True, _BOOL)
    squash: bool = static(True, _BOOL)
    init_std: float = static(0.5, _number(0, open_low=True))
    normalize_obs: bool = static(True, _BOOL)
    freeze_obs_stats: bool = static(False, _BOOL)         # keep the starting observation statistics (bc_init / init_from ones)
    normalize_advantage: bool = static(True, _BOOL)
    normalize_reward: bool = static(False, _BOOL)         # divide rewards by a running discounted-return std (SB3 VecNormalize)
    # --- schedules (their kinds) ---------------------------------------------------------------------
    lr_schedule: str = static("constant", _SCHEDULE)
    ent_schedule: str = static("constant", _SCHEDULE, "ppo")    # entropy coefficient from ent_coef to ent_coef_final
    clip_schedule: str = static("constant", _SCHEDULE, "ppo")   # PPO clip epsilon from clip_eps to clip_eps_final
    std_schedule: str = static("constant", _SCHEDULE, "ppo")    # factor on the policy's std from std_scale to std_scale_final
    beta_schedule: str = static("linear", _choice(BETA_SCHEDULES), "ppo")
    # --- TRPO ----------------------------------------------------------------------------------------
    cg_iters: int = static(10, _POSITIVE_INT, "trpo")
    max_backtracks: int = static(10, _POSITIVE_INT, "trpo")
    # --- behaviour cloning ---------------------------------------------------------------------------
    bc_init: bool = static(False, _BOOL)                  # PPO/TRPO: start the policy from BC on expert data
    bc_steps: int = static(100_000, _POSITIVE_INT)        # expert transitions collected for BC
    bc_loss: str = static("mse", _choice(BC_LOSSES))
    bc_epochs: int = static(20, _POSITIVE_INT)
    bc_batch_size: int = static(256, _POSITIVE_INT)
    bc_holdout: float = static(0.1, _number(0, 1, open_low=True, open_high=True))   # fraction held out for R^2
    bc_dagger_rounds: int = static(0, _COUNT)             # DAgger after the first fit: the clone drives, the expert labels, refit on all
    # --- warm start ----------------------------------------------------------------------------------
    init_from: str | None = static(None, _rule(           # a train() run directory: policy, value, normalisers
        "other", lambda v: v is None or (isinstance(v, str) and bool(v)),
        "must be a run directory written by train (a path), or None"))
    # --- numeric hyperparameters (traced; see HParams) -----------------------------------------------
    learning_rate: float = traced(3e-4, _number(0, open_low=True))
    clip_eps: float = traced(0.2, _number(0, open_low=True), "ppo")
    clip_eps_final: float = traced(0.0, _number(0), "ppo")      # at the end of a linear / cosine clip_schedule
    std_scale: float = traced(1.0, _number(0, open_low=True), "ppo")         # PPO samples and scores actions with std x this
    std_scale_final: float = traced(1.0, _number(0, open_low=True), "ppo")   # at the end of a linear / cosine std_schedule
    value_warmup: float = traced(0.0, _number(0, 1, open_high=True), "ppo")  # first fraction of training: the value net learns, the policy waits
    vf_coef: float = traced(0.5, _number(0), "ppo")
    ent_coef: float = traced(1e-3, _number(0), "ppo")
    ent_coef_final: float = traced(1e-3, _number(0), "ppo")
    gamma: float = traced(0.99, _number(0, 1))
    gae_lambda: float = traced(0.95, _number(0, 1))
    max_grad_norm: float = traced(0.5, _number(0, open_low=True))
    reward_scale: float = traced(1.0, _number(0, open_low=True))   # multiplies the learner's (normalised, when normalize_reward) reward
    reward_clip: float = traced(10.0, _number(0, open_low=True))   # normalize_reward: normalised rewards clipped to +-reward_clip
    obs_stats_count: float = traced(float("inf"), _number(0, open_low=True))   # cap on the starting (init_from / bc_init) observation statistics' sample count: the new env's data moves them sooner
    beta0: float = traced(0.0, _number(0), "ppo")               # imitation weight at the start (0: no imitation term)
    beta_decay: float = traced(0.5, _number(0, open_low=True), "ppo")   # linear: fraction of training until beta = 0; exponential: e-folding fraction
    max_kl: float = traced(0.01, _number(0, open_low=True), "trpo")
    cg_damping: float = traced(0.1, _number(0), "trpo")
    backtrack_coef: float = traced(0.8, _number(0, 1, open_low=True, open_high=True), "trpo")
    bc_learning_rate: float = traced(1e-3, _number(0, open_low=True))
    # --- output and monitoring -----------------------------------------------------------------------
    out_dir: str | None = run(None, _rule(
        "other", lambda v: v is None or (isinstance(v, (str, os.PathLike)) and bool(str(v))),
        "must be a directory path, or None"))
    checkpoint: bool = run(True, _BOOL)                   # orbax checkpoint after each segment (needs out_dir)
    keep_checkpoints: int = run(1, _POSITIVE_INT)         # newest segment checkpoints kept (orbax CheckpointManager max_to_keep)
    logger: str = run("none", _choice(LOGGERS))           # experiment tracking (walkerjax.loggers): none, csv, tensorboard, wandb
    eval_every: int = run(0, _rule(                       # deterministic evaluation every N segments, best kept (walkerjax.best_on_eval)
        "int", lambda v: _is_int(v) and v >= 0,
        "must be an integer >= 0 (segments between evaluations; 0: none)"))
    eval_episodes: int = run(8, _POSITIVE_INT)            # episodes per evaluation during training

    # ---------------------------------------------------------------------------------------------
    def __post_init__(self):
        """An env object (walkerjax, Brax or Playground) becomes its registered name
        (:func:`walkerjax.envs.register_object`), so the config stays plain data."""
        if not isinstance(self.env, str):
            from walkerjax.envs import is_env_object, register_object
            if is_env_object(self.env):
                object.__setattr__(self, "env", register_object(self.env))

    def hparams(self) -> "HParams":
        return HParams(*(jnp.asarray(getattr(self, f), jnp.float32) for f in NUMERIC_FIELDS))

    @property
    def networks(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        pol, val = ARCHITECTURES[self.arch]
        return tuple(self.policy_hidden or pol), tuple(self.value_hidden or val)

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.rollout_length

    @property
    def iterations(self) -> int:
        """Training iterations: ``total_steps`` in whole iterations, rounded up to fill the segments."""
        return self.iterations_per_segment * self.num_segments

    @property
    def iterations_per_segment(self) -> int:
        wanted = max(1, self.total_steps // self.batch_size)
        return -(-wanted // max(1, min(self.segments, wanted)))

    @property
    def num_segments(self) -> int:
        wanted = max(1, self.total_steps // self.batch_size)
        return -(-wanted // self.iterations_per_segment)

    def replace(self, **changes) -> "TrainConfig":
        return dataclasses.replace(self, **changes)

    def static_key(self) -> tuple:
        """The static fields' values: equal keys share one compiled program."""
        return tuple((f, _freeze(getattr(self, f))) for f in STATIC_FIELDS)

    def program_key(self) -> tuple:
        """:meth:`static_key` with ``init_from`` reduced to whether there is one: the run a warm
        start reads is an argument of the compiled program, not part of it, so configs that differ
        only there share one program (and one vmapped sweep group)."""
        return tuple((f, v is not None) if f == "init_from" else (f, v) for f, v in self.static_key())

    def to_dict(self) -> dict:
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @property
    def updates_obs_stats(self) -> bool:
        """Whether training updates the observation normaliser from its rollouts. With
        ``freeze_obs_stats`` it keeps the statistics it starts with: after ``bc_init`` the expert
        data's, after ``init_from`` the earlier run's (from scratch: none, so it needs a start)."""
        return self.normalize_obs and not self.freeze_obs_stats

    def validate(self) -> "TrainConfig":
        """Raises :class:`ConfigError` (one line) naming the field, its value and what is
        allowed. Types are strict: integers are ``int`` (not 2.5, not ``True``), booleans ``bool``,
        numbers ``int`` or ``float``; every field is checked (its declared :class:`Rule`) before
        any rule across fields."""
        def bad(field, allowed):
            raise ConfigError(f"TrainConfig.{field}={getattr(self, field)!r} is invalid: {allowed}")

        for f in dataclasses.fields(self):
            problem = f.metadata["rule"].problem(getattr(self, f.name))
            if problem:
                bad(f.name, problem)
        if self.batch_size % self.minibatches:
            bad("minibatches", f"must divide the batch num_envs*rollout_length = {self.batch_size}")
        if self.algo != "bc" and self.total_steps < self.batch_size:
            bad("total_steps", f"must be at least one iteration, num_envs*rollout_length = {self.batch_size}")
        if self.logger in ("csv", "tensorboard") and self.out_dir is None:
            bad("logger", "writes into the run directory: set out_dir too (the CLI's --out)")
        for algo, fields in ALGO_FIELDS.items():   # a field the chosen learner ignores changes nothing
            if self.algo in ALGO_FIELDS and self.algo != algo:
                for f in fields:
                    default = _FIELDS[f].default
                    if getattr(self, f) != default:
                        bad(f, f"only {algo} uses it and algo={self.algo!r}: set algo={algo!r} "
                               f"or leave {f} at its default {default!r}")
        if self.freeze_obs_stats and not self.normalize_obs:
            bad("freeze_obs_stats", "only matters with normalize_obs=True: set normalize_obs=True "
                                    "or leave freeze_obs_stats=False")
        if self.freeze_obs_stats and not (self.bc_init or self.init_from is not None):
            bad("freeze_obs_stats", "would keep empty statistics (mean 0, variance 1): it is for "
                                    "a policy that starts trained, with bc_init=True or init_from")
        if self.bc_dagger_rounds and not (self.bc_init or self.algo == "bc"):
            bad("bc_dagger_rounds", "refines a behaviour-cloned policy: it needs bc_init=True "
                                    "(or algo='bc'), or leave bc_dagger_rounds=0")
        if self.obs_stats_count != float("inf") and not (
                self.updates_obs_stats and (self.bc_init or self.init_from is not None)):
            bad("obs_stats_count", "caps the sample count of observation statistics a run starts "
                                   "with and then updates: it needs normalize_obs=True, "
                                   "freeze_obs_stats=False and bc_init=True or init_from")
        if self.init_from is not None:
            for f, clash in (("bc_init", self.bc_init), ("algo", self.algo == "bc")):
                if clash:
                    bad("init_from", f"cannot be combined with {f}={getattr(self, f)!r} "
                                     "(both set the initial policy); leave one of them unset")
        return self

    def check_env(self) -> "TrainConfig":
        """Checks ``env_overrides`` against the env's constructor (names, types, the env's own
        range checks) by building the env once, uncompiled; raises :class:`ConfigError` naming
        the ``env.NAME`` option. Call after :meth:`validate`."""
        check_env_options(self.env, self.env_overrides, backend=self.backend,
                          episode_seconds=self.episode_seconds)
        return self


_FIELDS = {f.name: f for f in dataclasses.fields(TrainConfig)}
NUMERIC_FIELDS = tuple(n for n, f in _FIELDS.items() if f.metadata["role"] == "traced")
STATIC_FIELDS = tuple(n for n, f in _FIELDS.items() if f.metadata["role"] == "static")
# Fields one learner reads and the other ignores: setting one away from its default with the other
# algorithm is an error (it would change nothing).
ALGO_FIELDS = {a: tuple(n for n, f in _FIELDS.items() if f.metadata["algo"] == a)
               for a in ("ppo", "trpo")}


def field_kind(name: str) -> str:
    """The declared :class:`Rule` kind of a field ("number", "int", "bool", "widths", "other")."""
    return _FIELDS[name].metadata["rule"].kind


HParams = NamedTuple("HParams", [(f, Any) for f in NUMERIC_FIELDS])
HParams.__doc__ = """Numeric hyperparameters (the traced fields of :class:`TrainConfig`, in
declaration order), traced and vmappable inside the compiled training program."""


def check_env_options(env: str, overrides: Mapping[str, Any], *, backend: str = "jax",
                      episode_seconds: float | None = None) -> None:
    """Raises :class:`ConfigError` naming ``env.NAME=value`` when env ``env`` has no such
    constructor option, the value's type differs from the option's default (strict: an int
    option takes an int, a bool option a bool), or the env's constructor rejects it. Builds the
    env (no compilation)."""
    import inspect

    from walkerjax.envs import _REGISTRY, make_env
    ctor, _, defaults = _REGISTRY[env]
    params = inspect.signature(ctor).parameters
    for k, v in overrides.items():
        shown = f"env.{k}={v!r}"
        if k in ("backend", "warp_worlds") and k in params:
            raise ConfigError(f"{shown} is set by TrainConfig (backend=..., num_envs=...), not "
                              "as an env option")
        if k not in params:
            close = [p for p in params if k.split("_")[0] in p and p != "self"]
            hint = f" (did you mean {close[:3]}?)" if close else ""
            raise ConfigError(f"{shown} is not an option of env {env!r}{hint}; options: "
                              f"{', '.join(p for p in params if p not in ('backend', 'warp_worlds'))}")
        default = defaults.get(k, params[k].default)
        kind = ("a boolean: true or false" if isinstance(default, bool) and not isinstance(v, bool)
                else "an integer" if isinstance(default, int) and not isinstance(default, bool)
                and not _is_int(v)
                else "a number" if isinstance(default, float) and not _is_number(v)
                else "a string" if isinstance(default, str) and not isinstance(v, str)
                else None)
        if kind:
            raise ConfigError(f"{shown} is invalid for env {env!r}: must be {kind} "
                              f"(default {default!r})")
    try:
        make_env(env, backend=backend, episode_seconds=episode_seconds, **dict(overrides))
    except (ValueError, TypeError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        named = [k for k in overrides if k in msg] or list(overrides)
        what = ", ".join(f"env.{k}={overrides[k]!r}" for k in named) or f"env {env!r}"
        raise ConfigError(f"{what} is invalid for env {env!r}: {msg}") from None


def _freeze(v):
    if isinstance(v, Mapping):
        return tuple(sorted((k, _freeze(x)) for k, x in v.items()))
    if isinstance(v, list):
        return tuple(_freeze(x) for x in v)
    return v


def _plain(v):
    if isinstance(v, tuple):
        return list(v)
    if isinstance(v, Mapping):
        return dict(v)
    return v

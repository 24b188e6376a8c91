"""Training configuration: static settings and traced numeric hyperparameters in one frozen dataclass.

``TrainConfig`` holds everything a run needs. Its fields fall in two groups:

* **static** fields change array shapes or the program (env, backend, algorithm, num_envs, rollout
  length, epochs, minibatches, network sizes, schedules' kinds, reward normalisation, the run a
  warm start reads). A different value means a different compiled program.
* **numeric** fields (``NUMERIC_FIELDS``: learning rate, clip epsilon, coefficients, gamma,
  lambda, beta0, max KL, ...) become a :class:`HParams` pytree of arrays that the compiled training
  program takes as an *argument*, so ``jax.vmap`` runs many of them (and many seeds) at once.

Configs build from Python, from a YAML/JSON file (:func:`load_config`) and from ``key=value``
overrides (:func:`apply_overrides`). :meth:`TrainConfig.validate` rejects bad values before
anything compiles, naming the field, the value and what is allowed.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import numbers
import os
from pathlib import Path
from typing import Any, Mapping, NamedTuple

import jax.numpy as jnp

from walkerjax.algos.bc import BC_LOSSES
from walkerjax.networks import ARCHITECTURES

ALGOS = ("ppo", "trpo", "bc")
LR_SCHEDULES = ENT_SCHEDULES = CLIP_SCHEDULES = ("constant", "linear", "cosine")
BETA_SCHEDULES = ("linear", "exponential")


_POSITIVE_INTS = ("num_envs", "rollout_length", "epochs", "minibatches", "segments", "cg_iters",
                  "max_backtracks", "bc_epochs", "bc_batch_size", "total_steps", "bc_steps",
                  "eval_episodes", "keep_checkpoints")
_BOOLS = ("state_dependent_std", "squash", "normalize_obs", "normalize_advantage",
          "normalize_reward", "bc_init", "checkpoint")
BACKENDS = ("jax", "warp", "mujoco")   # must match walkerjax.envs.base.BACKENDS
LOGGERS = ("none", "csv", "tensorboard", "wandb")   # experiment tracking: walkerjax.loggers
_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")
# Fields one learner reads and the other ignores: setting one away from its default with the other
# algorithm is an error (it would change nothing).
ALGO_FIELDS = {
    "ppo": ("clip_eps", "clip_eps_final", "clip_schedule", "vf_coef", "ent_coef", "ent_coef_final",
            "ent_schedule", "beta0", "beta_decay", "beta_schedule"),
    "trpo": ("max_kl", "cg_damping", "backtrack_coef", "cg_iters", "max_backtracks"),
}


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and v == v    # not NaN


class ConfigError(ValueError):
    """A bad input (config field, ``env.*`` option, config file, run directory, checkpoint): one
    line naming the field or file, the bad value and what is allowed. The command line prints it
    as ``walkerjax: error: ...`` and exits with code 2, before anything compiles."""


class HParams(NamedTuple):
    """Numeric hyperparameters, traced (and vmappable) inside the compiled training program."""

    learning_rate: Any
    clip_eps: Any
    clip_eps_final: Any
    vf_coef: Any
    ent_coef: Any
    ent_coef_final: Any
    gamma: Any
    gae_lambda: Any
    max_grad_norm: Any
    reward_scale: Any
    reward_clip: Any
    beta0: Any
    beta_decay: Any
    max_kl: Any
    cg_damping: Any
    backtrack_coef: Any
    bc_learning_rate: Any


NUMERIC_FIELDS = HParams._fields


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run. See the module docstring for static vs numeric fields."""

    # --- what to train ---------------------------------------------------------------------------
    env: str = "passive_walker"
    env_overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    episode_seconds: float | None = None     # None: the env's default episode length
    backend: str = "jax"                     # MJX implementation: "jax" or "warp"
    algo: str = "ppo"                        # "ppo", "trpo", or "bc" (behaviour cloning only)
    # --- budget and batch shapes (static) ----------------------------------------------------------
    total_steps: int = 1_000_000             # env (control) steps over all envs
    num_envs: int = 256
    rollout_length: int = 32                 # control steps per env per iteration
    epochs: int = 4                          # PPO epochs (TRPO: value-function epochs)
    minibatches: int = 8
    segments: int = 10                       # compiled calls the run is split into (progress/checkpoints)
    seed: int = 0
    # --- networks (static) -------------------------------------------------------------------------
    arch: str = "tiny"                       # named architecture, see walkerjax.networks.ARCHITECTURES
    policy_hidden: tuple[int, ...] | None = None   # overrides arch when set
    value_hidden: tuple[int, ...] | None = None
    state_dependent_std: bool = True
    squash: bool = True
    init_std: float = 0.5
    normalize_obs: bool = True
    normalize_advantage: bool = True
    normalize_reward: bool = False           # divide rewards by a running discounted-return std (SB3 VecNormalize)
    # --- schedules (static kinds) --------------------------------------------------------------------
    lr_schedule: str = "constant"
    ent_schedule: str = "constant"           # entropy coefficient from ent_coef to ent_coef_final
    clip_schedule: str = "constant"          # PPO clip epsilon from clip_eps to clip_eps_final
    beta_schedule: str = "linear"
    # --- TRPO (static) -------------------------------------------------------------------------------
    cg_iters: int = 10
    max_backtracks: int = 10
    # --- behaviour cloning (static) ------------------------------------------------------------------
    bc_init: bool = False                    # PPO/TRPO: start the policy from BC on expert data
    bc_steps: int = 100_000                  # expert transitions collected for BC
    bc_loss: str = "mse"
    bc_epochs: int = 20
    bc_batch_size: int = 256
    bc_holdout: float = 0.1                  # fraction of expert data held out for R^2
    # --- warm start (static) -------------------------------------------------------------------------
    init_from: str | None = None             # a train() run directory: start from its policy, value, normalisers
    # --- numeric hyperparameters (traced; see HParams) -------------------------------------------------
    learning_rate: float = 3e-4
    clip_eps: float = 0.2
    clip_eps_final: float = 0.0              # clip epsilon at the end of a linear / cosine clip_schedule
    vf_coef: float = 0.5
    ent_coef: float = 1e-3
    ent_coef_final: float = 1e-3
    gamma: float = 0.99
    gae_lambda: float = 0.95
    max_grad_norm: float = 0.5
    reward_scale: float = 1.0                # multiplies the learner's (normalised, when normalize_reward) reward
    reward_clip: float = 10.0                # normalize_reward: normalised rewards are clipped to +-reward_clip
    beta0: float = 0.0                       # imitation weight at the start (0: no imitation term)
    beta_decay: float = 0.5                  # linear: fraction of training until beta = 0; exponential: e-folding fraction
    max_kl: float = 0.01
    cg_damping: float = 0.1
    backtrack_coef: float = 0.8
    bc_learning_rate: float = 1e-3
    # --- output --------------------------------------------------------------------------------------
    out_dir: str | None = None
    checkpoint: bool = True                  # orbax checkpoint after each segment (needs out_dir)
    keep_checkpoints: int = 1                # newest segment checkpoints kept (orbax CheckpointManager max_to_keep)
    logger: str = "none"                     # experiment tracking (walkerjax.loggers): none, csv, tensorboard, wandb
    eval_every: int = 0                      # deterministic evaluation every N segments, best kept (walkerjax.best_on_eval); 0: none
    eval_episodes: int = 8                   # episodes per evaluation during training

    # ---------------------------------------------------------------------------------------------
    def hparams(self) -> HParams:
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
        """Everything except numeric hyperparameters and the seed: equal keys share one program."""
        skip = set(NUMERIC_FIELDS) | {"seed", "out_dir", "checkpoint", "keep_checkpoints",
                                      "logger", "eval_every", "eval_episodes"}
        return tuple((f.name, _freeze(getattr(self, f.name))) for f in dataclasses.fields(self)
                     if f.name not in skip)

    def to_dict(self) -> dict:
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def validate(self) -> "TrainConfig":
        """Raises :class:`ConfigError` (one line) naming the field, its value and what is
        allowed. Types are strict: integers are ``int`` (not 2.5, not ``True``), booleans ``bool``,
        numbers ``int`` or ``float``; every field is checked before any cross-field rule."""
        from walkerjax.envs import available

        def bad(field, allowed):
            raise ConfigError(f"TrainConfig.{field}={getattr(self, field)!r} is invalid: {allowed}")

        # --- types and ranges of single fields ---------------------------------------------------
        for f, options in (("env", available()), ("backend", BACKENDS), ("algo", ALGOS),
                           ("arch", sorted(ARCHITECTURES)), ("lr_schedule", LR_SCHEDULES),
                           ("ent_schedule", ENT_SCHEDULES), ("clip_schedule", CLIP_SCHEDULES),
                           ("beta_schedule", BETA_SCHEDULES), ("bc_loss", BC_LOSSES),
                           ("logger", LOGGERS)):
            v = getattr(self, f)
            if not isinstance(v, str) or v not in options:
                bad(f, f"choose one of {tuple(options)}")
        for f in _POSITIVE_INTS:
            if not _is_int(getattr(self, f)) or getattr(self, f) < 1:
                bad(f, "must be a positive integer")
        if not _is_int(self.eval_every) or self.eval_every < 0:
            bad("eval_every", "must be an integer >= 0 (segments between evaluations; 0: none)")
        if not _is_int(self.seed) or not 0 <= self.seed < 2 ** 32:
            bad("seed", "must be an integer in [0, 2**32)")
        for f in _BOOLS:
            if not isinstance(getattr(self, f), bool):
                bad(f, "must be a boolean: true or false")
        for f in ("policy_hidden", "value_hidden"):
            v = getattr(self, f)
            if v is not None and (not isinstance(v, (tuple, list)) or not v
                                  or not all(_is_int(h) and h >= 1 for h in v)):
                bad(f, "must be a non-empty tuple of positive layer widths, e.g. (64, 64), or None")
        for f in (*NUMERIC_FIELDS, "init_std", "bc_holdout"):
            v = getattr(self, f)
            if not _is_number(v):
                hint = (" (a trailing comma makes a tuple)" if isinstance(v, tuple)
                        else " (not NaN)" if isinstance(v, float) else "")
                bad(f, f"must be a number{hint}")
        positive = ("learning_rate", "clip_eps", "max_grad_norm", "reward_scale", "reward_clip",
                    "max_kl", "bc_learning_rate", "init_std", "beta_decay")
        for f in positive:
            if not getattr(self, f) > 0:
                bad(f, "must be > 0")
        for f in ("vf_coef", "ent_coef", "ent_coef_final", "clip_eps_final", "beta0", "cg_damping"):
            if not getattr(self, f) >= 0:
                bad(f, "must be >= 0")
        for f in ("gamma", "gae_lambda"):
            if not 0 <= getattr(self, f) <= 1:
                bad(f, "must be in [0, 1]")
        if not 0 < self.backtrack_coef < 1:
            bad("backtrack_coef", "must be in (0, 1)")
        if not 0 < self.bc_holdout < 1:
            bad("bc_holdout", "must be in (0, 1)")
        if self.episode_seconds is not None and not (_is_number(self.episode_seconds)
                                                     and self.episode_seconds > 0):
            bad("episode_seconds", "must be a number > 0, or None (the env's episode length)")
        if not isinstance(self.env_overrides, Mapping) or not all(
                isinstance(k, str) for k in self.env_overrides):
            bad("env_overrides", "must be a mapping of env constructor options (env.NAME=...)")
        if self.init_from is not None and (not isinstance(self.init_from, str) or not self.init_from):
            bad("init_from", "must be a run directory written by train (a path), or None")
        if self.out_dir is not None and (not isinstance(self.out_dir, (str, os.PathLike))
                                         or not str(self.out_dir)):
            bad("out_dir", "must be a directory path, or None")
        # --- rules across fields -----------------------------------------------------------------
        if self.batch_size % self.minibatches:
            bad("minibatches", f"must divide the batch num_envs*rollout_length = {self.batch_size}")
        if self.algo != "bc" and self.total_steps < self.batch_size:
            bad("total_steps", f"must be at least one iteration, num_envs*rollout_length = {self.batch_size}")
        if self.logger in ("csv", "tensorboard") and self.out_dir is None:
            bad("logger", "writes into the run directory: set out_dir too (the CLI's --out)")
        for algo, fields in ALGO_FIELDS.items():
            if self.algo in ALGO_FIELDS and self.algo != algo:
                for f in fields:
                    default = TrainConfig.__dataclass_fields__[f].default
                    if getattr(self, f) != default:
                        bad(f, f"only {algo} uses it and algo={self.algo!r}: set algo={algo!r} "
                               f"or leave {f} at its default {default!r}")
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


_FIELD_TYPES = {f.name: f for f in dataclasses.fields(TrainConfig)}

# Brax's PPO argument names (brax.training.agents.ppo.train, MuJoCo Playground's configs) that
# config files, --set and grid axes accept for the TrainConfig field of the same meaning; the
# config (config.json) keeps the field's own name. learning_rate, num_envs, gae_lambda,
# max_grad_norm and seed are spelled alike. unroll_length is rollout_length when Brax's
# batch_size * num_minibatches == num_envs (one unroll per env per iteration; see the README).
# Not aliases: Brax's episode_length (env steps; TrainConfig.episode_seconds is seconds) and
# batch_size (trajectories per minibatch; SB3's is samples per minibatch; TrainConfig.batch_size
# is num_envs * rollout_length).
ALIASES = {
    "num_timesteps": "total_steps",
    "unroll_length": "rollout_length",
    "discounting": "gamma",
    "entropy_cost": "ent_coef",
    "num_minibatches": "minibatches",
    "num_updates_per_batch": "epochs",
    "reward_scaling": "reward_scale",
    "clipping_epsilon": "clip_eps",
    "normalize_observations": "normalize_obs",
}
# Names users know that are not fields or aliases: what the unknown-field error says instead.
_NOT_ALIASES = {
    "episode_length": "Brax's episode_length counts env steps; set episode_seconds (seconds) "
                      "or leave it None for the env's own length",
    "batch_size": "the batch is num_envs*rollout_length env steps, split into minibatches "
                  "(SB3's batch_size, samples per minibatch, is num_envs*rollout_length/"
                  "minibatches; Brax's, trajectories per minibatch, is num_envs/minibatches "
                  "with one unroll per env)",
    "n_steps": "SB3's n_steps is rollout_length (steps per env per iteration)",
    "n_epochs": "SB3's n_epochs is epochs",
    "clip_range": "SB3's clip_range is clip_eps",
}


def _coerce(name: str, value: Any) -> Any:
    """Converts a parsed value to the field's type where that is exact (YAML/CLI give lists for
    tuples, ints for floats, strings for YAML 1.1 floats like ``1e-3``, ``true``/``yes``/``1`` for
    booleans); anything else is left as it is for :meth:`TrainConfig.validate` to name (so
    ``bc_init=ture`` is an error, not False, and ``seed=1.5`` is not truncated)."""
    default = _FIELD_TYPES[name].default
    if name in ("policy_hidden", "value_hidden"):
        if isinstance(value, list):
            return tuple(value)
        return (value,) if _is_int(value) else value
    if isinstance(default, bool):
        if isinstance(value, str) and value.strip().lower() in _TRUE + _FALSE:
            return value.strip().lower() in _TRUE
        if _is_int(value) and value in (0, 1):
            return bool(value)
        return value
    if name in NUMERIC_FIELDS or name in ("init_std", "bc_holdout", "episode_seconds"):
        if _is_number(value):
            return float(value)
        if isinstance(value, str):        # YAML 1.1 reads 1e-3 as a string
            try:
                return float(value)
            except ValueError:
                return value
        return value
    if _is_int(default):
        if isinstance(value, float) and value.is_integer():
            return int(value)             # 16.0, YAML's 1.0e+6
        if isinstance(value, str):        # YAML 1.1 reads 1e6 as a string
            try:
                f = float(value)
            except ValueError:
                return value
            return int(f) if f.is_integer() else value
    return value


def from_dict(d: Mapping[str, Any], base: TrainConfig | None = None) -> TrainConfig:
    """Builds a config from a mapping; ``env.KEY`` entries (or an ``env_overrides`` dict) go to
    the env; Brax's names (:data:`ALIASES`) set their fields. The one parser of config files,
    ``--set`` and grid points."""
    base = base or TrainConfig()
    changes: dict[str, Any] = {}
    env_over = dict(base.env_overrides)
    for key, value in d.items():
        field = ALIASES.get(key, key)
        if field != key and field in d:
            raise ConfigError(f"config fields {key!r} (Brax's name for {field!r}) and {field!r} "
                              "are both set; use one of them")
        if key.startswith("env."):
            env_over[key[4:]] = value
        elif key == "env_overrides":
            if not isinstance(value, (Mapping, type(None))):
                raise ConfigError(f"TrainConfig.env_overrides={value!r} is invalid: must be a "
                                  "mapping of env constructor options (env.NAME=...)")
            env_over.update(value or {})
        elif field in _FIELD_TYPES:
            changes[field] = _coerce(field, value)
        else:
            import difflib
            word = key.split("_")[0]       # near spellings first; a Brax name suggests its field
            near = difflib.get_close_matches(key, [*_FIELD_TYPES, *ALIASES], n=3, cutoff=0.7)
            close = list(dict.fromkeys([ALIASES.get(f, f) for f in near]
                                       + [f for f in _FIELD_TYPES if word in f]
                                       + [f for a, f in ALIASES.items() if word in a]))
            hint = (f" ({_NOT_ALIASES[key]})" if key in _NOT_ALIASES
                    else f" (did you mean {close[:3]}?)" if close else "")
            raise ConfigError(f"unknown config field {key!r}{hint}; use env.NAME=... for env options")
    return dataclasses.replace(base, env_overrides=env_over, **changes)


def parse_value(text: str) -> Any:
    """CLI value: a Python literal when it parses as one, else the string itself."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def parse_axis(spec: str) -> tuple[str, list]:
    """A grid axis ``key=v1,v2,...`` (CLI ``--grid``): the key and its parsed values."""
    key, sep, values = spec.partition("=")
    if not sep or not values or not key.strip():
        raise ValueError(f"expected key=v1,v2,..., got {spec!r}")
    return key.strip(), [parse_value(v.strip()) for v in values.split(",")]


def apply_overrides(config: TrainConfig, pairs: list[str]) -> TrainConfig:
    """Applies ``key=value`` strings (CLI ``--set``)."""
    d = {}
    for pair in pairs:
        if "=" not in pair:
            raise ConfigError(f"--set expects key=value, got {pair!r}")
        key, text = pair.split("=", 1)
        if not key.strip() or key.strip().endswith("."):
            raise ConfigError(f"--set {pair!r}: the key before '=' is "
                              f"{'empty' if not key.strip() else 'incomplete'}; write key=value, "
                              "e.g. learning_rate=3e-4 or env.ctrl_hz=50")
        d[key.strip()] = parse_value(text.strip())
    return from_dict(d, config)


def read_mapping(path: str | Path, what: str = "config fields") -> dict:
    """A YAML (``.yaml``/``.yml``) or JSON file's top-level mapping; a missing or unreadable file,
    a parse error (with its line and column) or another top level raise :class:`ConfigError`
    naming the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: cannot read it ({e})") from None
    if path.suffix in (".yaml", ".yml"):
        import yaml
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
            where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else str(path)
            problem = getattr(e, "problem", None) or str(e).splitlines()[0]
            raise ConfigError(f"{where}: invalid YAML: {problem}") from None
        data = {} if data is None else data
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise ConfigError(f"{path}:{e.lineno}:{e.colno}: invalid JSON: {e.msg}") from None
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: expected a mapping of {what} at the top level, "
                          f"got {type(data).__name__}")
    return dict(data)


def load_config(path: str | Path, base: TrainConfig | None = None, with_grid: bool = False):
    """Reads a YAML or JSON file of config fields; a top-level ``grid`` mapping (for sweeps) is
    returned alongside when ``with_grid``, else rejected. Errors (:class:`ConfigError`) name the
    file."""
    path = Path(path)
    data = read_mapping(path)
    grid = data.pop("grid", None) or {}
    if grid and not with_grid:
        raise ConfigError(f"{path}: has a 'grid' mapping; use walkerjax.sweep / 'walkerjax sweep'")
    if not isinstance(grid, Mapping):
        raise ConfigError(f"{path}: 'grid' must be a mapping of field: [values], got {grid!r}")
    try:
        config = from_dict(data, base)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
    return (config, dict(grid)) if with_grid else config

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
from pathlib import Path
from typing import Any, Mapping, NamedTuple

import jax.numpy as jnp

from walkerjax.algos.bc import BC_LOSSES
from walkerjax.networks import ARCHITECTURES

ALGOS = ("ppo", "trpo", "bc")
LR_SCHEDULES = ENT_SCHEDULES = CLIP_SCHEDULES = ("constant", "linear", "cosine")
BETA_SCHEDULES = ("linear", "exponential")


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
        skip = set(NUMERIC_FIELDS) | {"seed", "out_dir", "checkpoint"}
        return tuple((f.name, _freeze(getattr(self, f.name))) for f in dataclasses.fields(self)
                     if f.name not in skip)

    def to_dict(self) -> dict:
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def validate(self) -> "TrainConfig":
        """Raises ValueError naming the field, its value and what is allowed."""
        from walkerjax.envs import available

        def bad(field, allowed):
            raise ValueError(f"TrainConfig.{field}={getattr(self, field)!r} is invalid: {allowed}")

        if self.env not in available():
            bad("env", f"choose one of {available()}")
        if self.backend not in ("jax", "warp"):
            bad("backend", "choose 'jax' or 'warp'")
        if self.algo not in ALGOS:
            bad("algo", f"choose one of {ALGOS}")
        if self.arch not in ARCHITECTURES:
            bad("arch", f"choose one of {sorted(ARCHITECTURES)}")
        for f, options in (("lr_schedule", LR_SCHEDULES), ("ent_schedule", ENT_SCHEDULES),
                           ("clip_schedule", CLIP_SCHEDULES), ("beta_schedule", BETA_SCHEDULES),
                           ("bc_loss", BC_LOSSES)):
            if getattr(self, f) not in options:
                bad(f, f"choose one of {options}")
        for f in ("num_envs", "rollout_length", "epochs", "minibatches", "segments", "cg_iters",
                  "max_backtracks", "bc_epochs", "bc_batch_size", "total_steps", "bc_steps"):
            if not isinstance(getattr(self, f), int) or getattr(self, f) < 1:
                bad(f, "must be a positive integer")
        if self.batch_size % self.minibatches:
            bad("minibatches", f"must divide the batch num_envs*rollout_length = {self.batch_size}")
        if self.algo != "bc" and self.total_steps < self.batch_size:
            bad("total_steps", f"must be at least one iteration, num_envs*rollout_length = {self.batch_size}")
        for f in ("policy_hidden", "value_hidden"):
            v = getattr(self, f)
            if v is not None and (not v or any(int(h) < 1 for h in v)):
                bad(f, "must be a non-empty tuple of positive layer widths, or None")
        for f in (*NUMERIC_FIELDS, "init_std"):
            v = getattr(self, f)
            if v is None or isinstance(v, (str, bytes)):
                bad(f, "must be a number")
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
        if self.episode_seconds is not None and not self.episode_seconds > 0:
            bad("episode_seconds", "must be > 0 or None")
        if not isinstance(self.env_overrides, Mapping):
            bad("env_overrides", "must be a mapping of env constructor options")
        if self.init_from is not None:
            if not isinstance(self.init_from, str) or not self.init_from:
                bad("init_from", "must be a run directory written by train (a path), or None")
            for f, clash in (("bc_init", self.bc_init), ("algo", self.algo == "bc")):
                if clash:
                    bad("init_from", f"cannot be combined with {f}={getattr(self, f)!r} "
                                     "(both set the initial policy); leave one of them unset")
        return self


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


def _coerce(name: str, value: Any) -> Any:
    """Converts a parsed value to the field's type (YAML/CLI give lists, ints for floats, ...)."""
    default = _FIELD_TYPES[name].default
    if name in ("policy_hidden", "value_hidden") and value is not None:
        return tuple(int(v) for v in (value if isinstance(value, (list, tuple)) else [value]))
    if isinstance(default, bool):
        if isinstance(value, str):
            return value.lower() in ("1", "true", "yes", "on")
        return bool(value)
    if isinstance(default, float) and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if isinstance(default, float) and isinstance(value, str):   # YAML 1.1 reads 1e-3 as a string
        try:
            return float(value)
        except ValueError:
            return value    # validate() names the field
    if isinstance(default, int) and isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def from_dict(d: Mapping[str, Any], base: TrainConfig | None = None) -> TrainConfig:
    """Builds a config from a mapping; ``env.KEY`` entries (or an ``env_overrides`` dict) go to the env."""
    base = base or TrainConfig()
    changes: dict[str, Any] = {}
    env_over = dict(base.env_overrides)
    for key, value in d.items():
        if key.startswith("env."):
            env_over[key[4:]] = value
        elif key == "env_overrides":
            env_over.update(value or {})
        elif key in _FIELD_TYPES:
            changes[key] = _coerce(key, value)
        else:
            close = [f for f in _FIELD_TYPES if key.split("_")[0] in f]
            hint = f" (did you mean {close[:3]}?)" if close else ""
            raise ValueError(f"unknown config field {key!r}{hint}; use env.NAME=... for env options")
    return dataclasses.replace(base, env_overrides=env_over, **changes)


def parse_value(text: str) -> Any:
    """CLI value: a Python literal when it parses as one, else the string itself."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def apply_overrides(config: TrainConfig, pairs: list[str]) -> TrainConfig:
    """Applies ``key=value`` strings (CLI ``--set``)."""
    d = {}
    for pair in pairs:
        if "=" not in pair:
            raise ValueError(f"--set expects key=value, got {pair!r}")
        key, text = pair.split("=", 1)
        d[key.strip()] = parse_value(text.strip())
    return from_dict(d, config)


def load_config(path: str | Path, base: TrainConfig | None = None, with_grid: bool = False):
    """Reads a YAML or JSON file of config fields; a top-level ``grid`` mapping (for sweeps) is
    returned alongside when ``with_grid``, else rejected."""
    path = Path(path)
    text = path.read_text()
    if path.suffix in (".yaml", ".yml"):
        import yaml
        data = yaml.safe_load(text) or {}
    else:
        data = json.loads(text)
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: expected a mapping of config fields at the top level")
    data = dict(data)
    grid = data.pop("grid", None) or {}
    if grid and not with_grid:
        raise ValueError(f"{path}: has a 'grid' mapping; use walkerjax.sweep / 'walkerjax sweep'")
    config = from_dict(data, base)
    return (config, dict(grid)) if with_grid else config

"""Configs from files and command lines: YAML/JSON files (:func:`load_config`), ``key=value``
pairs (:func:`parse_pairs`, :func:`apply_overrides`: the CLI's ``--set``) and grid axes
(:func:`parse_axis`: ``--grid``), all through one mapping parser (:func:`from_dict`) that also
accepts Brax's names (:data:`ALIASES`). Values are coerced to each field's declared kind
(:func:`walkerjax.config.field_kind`); :meth:`TrainConfig.validate` then judges them.
"""

from __future__ import annotations

import ast
import dataclasses
import glob
import json
from pathlib import Path
from typing import Any, Mapping

from walkerjax.config import ConfigError, TrainConfig, _is_int, _is_number, field_kind

_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")

_FIELD_NAMES = tuple(f.name for f in dataclasses.fields(TrainConfig))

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
    """Converts a parsed value to the field's declared kind where that is exact (YAML/CLI give
    lists for tuples, ints for floats, strings for YAML 1.1 floats like ``1e-3``,
    ``true``/``yes``/``1`` for booleans); anything else is left as it is for
    :meth:`TrainConfig.validate` to name (so ``bc_init=ture`` is an error, not False, and
    ``seed=1.5`` is not truncated)."""
    kind = field_kind(name)
    if kind == "widths":
        if isinstance(value, list):
            return tuple(value)
        return (value,) if _is_int(value) else value
    if kind == "bool":
        if isinstance(value, str) and value.strip().lower() in _TRUE + _FALSE:
            return value.strip().lower() in _TRUE
        if _is_int(value) and value in (0, 1):
            return bool(value)
        return value
    if kind == "number":
        if _is_number(value):
            return float(value)
        if isinstance(value, str):        # YAML 1.1 reads 1e-3 as a string
            try:
                return float(value)
            except ValueError:
                return value
        return value
    if kind == "int":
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
        elif field in _FIELD_NAMES:
            changes[field] = _coerce(field, value)
        else:
            import difflib
            word = key.split("_")[0]       # near spellings first; a Brax name suggests its field
            near = difflib.get_close_matches(key, [*_FIELD_NAMES, *ALIASES], n=3, cutoff=0.7)
            close = list(dict.fromkeys([ALIASES.get(f, f) for f in near]
                                       + [f for f in _FIELD_NAMES if word in f]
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
    """A grid axis ``key=v1,v2,...`` (CLI ``--grid``): the key and its parsed values. An
    ``init_from`` value with a wildcard (``runs/a/jobs/*``, ``runs/a/jobs/00[024]_*``) stands for
    every directory it matches, sorted: each job of an earlier sweep's ``--save-jobs``."""
    key, sep, values = spec.partition("=")
    if not sep or not values or not key.strip():
        raise ValueError(f"expected key=v1,v2,..., got {spec!r}")
    texts = [v.strip() for v in values.split(",")]
    if key.strip() == "init_from":
        texts = [d for text in texts for d in _matching_dirs(text)]
    return key.strip(), [parse_value(v) for v in texts]


def _matching_dirs(pattern: str) -> list[str]:
    """``pattern`` itself, or with a wildcard the sorted directories it matches (at least one)."""
    if not any(c in pattern for c in "*?["):
        return [pattern]
    found = sorted(p for p in glob.glob(pattern) if Path(p).is_dir())
    if not found:
        raise ValueError(f"init_from={pattern} matches no directory")
    return found


def parse_pairs(pairs: list[str], flag: str = "--set") -> dict[str, Any]:
    """``["key=value", ...]`` -> ``{key: value}``, each value a Python literal when it parses as
    one (:func:`parse_value`); a pair without ``=`` or with an empty or incomplete key raises
    :class:`ConfigError` quoting it. The command line's one ``key=value`` parser."""
    d = {}
    for pair in pairs:
        if "=" not in pair:
            raise ConfigError(f"{flag} expects key=value, got {pair!r}")
        key, text = pair.split("=", 1)
        if not key.strip() or key.strip().endswith("."):
            raise ConfigError(f"{flag} {pair!r}: the key before '=' is "
                              f"{'empty' if not key.strip() else 'incomplete'}; write key=value, "
                              "e.g. learning_rate=3e-4 or env.ctrl_hz=50")
        d[key.strip()] = parse_value(text.strip())
    return d


def apply_overrides(config: TrainConfig, pairs: list[str]) -> TrainConfig:
    """Applies ``key=value`` strings (CLI ``--set``)."""
    return from_dict(parse_pairs(pairs), config)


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

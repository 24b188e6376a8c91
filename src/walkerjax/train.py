"""``train(config)``: one call from a config to trained parameters, metrics, checkpoints and plots."""

from __future__ import annotations

import dataclasses
import shutil
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

import jax
import numpy as np

from walkerjax import best_on_eval, checkpoint as ckpt, loggers, normalization
from walkerjax.best_on_eval import BestOnEval
from walkerjax.config import ConfigError, TrainConfig
from walkerjax.config_io import read_mapping
from walkerjax.envs import registration
from walkerjax.reporting import ProgressPrinter, run_info, write_json, write_metrics_csv
from walkerjax.training import Program, TrainState


@dataclasses.dataclass
class TrainResult:
    """What a run returns.

    ``params`` holds ``policy``, ``value`` (array leaves; rebuild with ``program.policy(...)``),
    ``obs_stats`` and ``reward_stats`` (the observation and return normalisers); ``metrics`` maps
    names to per-iteration numpy arrays (``env_steps`` as int64, ``episode_return`` in raw reward,
    losses, ...); ``bc_metrics`` the behaviour-cloning
    curves and held-out R^2 when BC ran. ``compile_seconds`` is the ahead-of-time compile time of
    the init and segment programs (0 when an earlier ``train`` call in this process with the same
    static settings compiled them); ``steps_per_second`` the steady-state env steps per second
    (segments after the first, wall clock, compile excluded). With ``config.eval_every``,
    ``evals`` lists the evaluations during training and ``best_params`` is the best of them
    (:mod:`walkerjax.best_on_eval`); ``params`` stays the final policy.
    """

    config: TrainConfig
    params: dict
    metrics: dict
    bc_metrics: dict
    compile_seconds: float
    steps_per_second: float
    wall_seconds: float
    program: Program = dataclasses.field(repr=False)
    evals: list[dict] = dataclasses.field(default_factory=list)   # eval_every > 0: each evaluation
    best_params: dict | None = None                              # ... and the best policy's params

    def policy_fn(self) -> Callable:
        """Deterministic policy ``state -> action`` for :func:`walkerjax.evaluation.evaluate`."""
        return self.program.policy_fn(self.params)

    @property
    def final_return(self) -> float:
        r = self.metrics.get("episode_return")
        return float(r[-1]) if r is not None and len(r) else float("nan")


# Compiled init / segment programs of this process (``train``'s and ``sweep``'s), by name, static
# configuration, the env's registration (a name registered again is another env), argument types
# and the caller's extra key (a sweep's devices and Warp worlds): ``train`` or ``sweep`` called
# again with the same static settings (other seeds, other numeric hyperparameters) compiles
# nothing. An entry keeps its Program alive: a compiled program may call back into its env
# (native MuJoCo, Warp), which must outlive it.
_PROGRAMS: dict = {}
_MAX_PROGRAMS = 8


def compile_once(program: Program, fn, *args, name: str = "program", extra: tuple = (),
                 log: Callable[[str], None] | None = None, heartbeat_s: float = 30.0):
    """(compiled, seconds): an ahead-of-time compile of ``jax.jit(fn)`` for ``args``, or the
    compiled program of an earlier call with the same ``name``, ``program`` key, argument
    types and ``extra`` (then 0 s). With ``log``, a line when a compile starts, one every
    ``heartbeat_s`` seconds while it lasts, one with its time."""
    c = program.config
    key = (name, c.program_key(), registration(c.env), jax.tree.structure(args),
           tuple(jax.typeof(x) for x in jax.tree.leaves(args)), extra)
    if key in _PROGRAMS:
        _PROGRAMS[key] = _PROGRAMS.pop(key)          # most recently used last
        if log:
            log(f"reusing the compiled {name} (same static configuration)")
        return _PROGRAMS[key][1], 0.0
    t = time.perf_counter()
    stop = threading.Event()
    if log:
        log(f"compiling the {name}...")

        def beat():
            while not stop.wait(heartbeat_s):
                log(f"still compiling the {name} ({time.perf_counter() - t:.0f} s so far)...")

        threading.Thread(target=beat, daemon=True).start()
    try:
        compiled = jax.jit(fn).lower(*args).compile()
    finally:
        stop.set()
    dt = time.perf_counter() - t
    if log:
        log(f"compiling the {name}: done in {dt:.1f} s")
    if len(_PROGRAMS) >= _MAX_PROGRAMS:
        _PROGRAMS.pop(next(iter(_PROGRAMS)))
    _PROGRAMS[key] = (program, compiled)
    return compiled, dt


def clear_compiled() -> None:
    """Forgets the compiled programs ``train`` and ``sweep`` keep (to time a compile again, or free memory)."""
    _PROGRAMS.clear()


def _stderr_log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def train(config: TrainConfig, *, progress: bool | None = None,
          callback: Callable[[dict], Any] | None = None, resume: bool = False,
          log: Callable[[str], None] | None = None) -> TrainResult:
    """Trains one job; see :class:`walkerjax.TrainConfig` for the knobs.

    The whole loop is one compiled program run in ``config.segments`` calls (compiled once per
    process for each static configuration: another seed or numeric hyperparameter reuses it);
    between calls it reports progress (a line per segment on stderr when ``progress``; default: on
    when the run has more than one segment), calls ``callback(info_dict)``, writes an orbax checkpoint and, with
    ``resume=True``, continues from the last checkpoint in ``config.out_dir``. With
    ``config.init_from`` the run starts from that run's params (:func:`load_warm_start`).

    ``log`` receives status lines: each compile's start, a heartbeat during long compiles, its
    time, and "resumed from segment N of M" (default: stderr when progress lines are on). A
    resume without a checkpoint starts from scratch with a notice (the command line refuses it
    instead); a garbled checkpoint raises :class:`walkerjax.checkpoint.CheckpointError`.

    ``config.logger`` (:mod:`walkerjax.loggers`: csv, tensorboard, wandb) records the config and
    run_info at the start and each segment's per-iteration metrics when the segment ends; the
    ``callback``'s info dict holds those as ``info["metrics"]`` too.
    """
    t_start = time.perf_counter()
    program = Program(config)
    tracker = loggers.make(program.config)
    try:
        return _train(program, tracker, t_start, progress=progress, callback=callback,
                      resume=resume, log=log)
    finally:
        tracker.close()


def _train(program: Program, tracker: loggers.Logger, t_start: float, *, progress, callback,
           resume, log) -> TrainResult:
    c = program.config
    show = (c.num_segments > 1) if progress is None else progress
    log = log or (_stderr_log if show else None)
    hp = c.hparams()
    key = jax.random.PRNGKey(c.seed)
    start = load_warm_start(program)
    out = Path(c.out_dir) if c.out_dir else None
    info_at_start = dict(run_info(), physics_backend=program.backend)
    if out:
        save_run(c, None, out)
        write_json(out / "run_info.json", info_at_start)

    init, t_init = compile_once(program, program.init, key, hp, start, log=log,
                                name="init program" + (" (with behaviour cloning)"
                                                       if c.bc_init or c.algo == "bc" else ""))
    state, bc_metrics = init(key, hp, start)
    if c.algo == "bc":
        tracker.start(c, info_at_start, {})
        return _finish(program, state, {}, jax.device_get(bc_metrics), t_init, float("nan"),
                       t_start, out)

    segment, t_seg = compile_once(program, program.run_segment, state, hp, log=log,
                                  name=f"training segment ({program.iterations_per_segment} "
                                       "iterations)")
    start_segment = 0
    history: list[dict] = []
    if resume and out and ckpt.latest(out) is not None:
        state, start_segment = ckpt.restore(out, state)
        ckpt.check_finite({k: getattr(state, k) for k in _LEARNED}, str(ckpt.latest(out)))
        history = _load_history(out, start_segment * program.iterations_per_segment)
        if log:
            left = c.num_segments - start_segment
            log(f"resumed from segment {start_segment} of {c.num_segments} "
                f"({start_segment * program.iterations_per_segment * c.batch_size:,d} env steps "
                f"done); " + (f"{left} segment(s) to go" if left > 0 else "nothing left to train"))
    elif resume and log:
        log(f"no checkpoint in {out}: starting from scratch")
    tracker.start(c, info_at_start, _concat(history))
    keeper = BestOnEval(program, out, log, resume_segment=start_segment)
    if keeper.due(start_segment):
        keeper(start_segment, start_segment * program.iterations_per_segment * c.batch_size,
               jax.device_get(program.params(state)))
    printer = ProgressPrinter(c.iterations * c.batch_size, enabled=show,
                              start_steps=start_segment * program.iterations_per_segment * c.batch_size)
    timed_steps, timed_seconds = 0, 0.0
    for seg in range(start_segment, c.num_segments):
        t0 = time.perf_counter()
        state, metrics = segment(state, hp)
        metrics = program.with_env_steps(jax.device_get(metrics))
        dt = time.perf_counter() - t0
        steps = program.iterations_per_segment * c.batch_size
        if seg > start_segment or c.num_segments == 1:
            timed_steps, timed_seconds = timed_steps + steps, timed_seconds + dt
        history.append(metrics)
        info = {"segment": seg + 1, "segments": c.num_segments,
                "env_steps": int(metrics["env_steps"][-1]),
                "episode_return": float(metrics["episode_return"][-1]),
                "episode_distance": float(metrics["episode_distance"][-1]),
                "steps_per_second": steps / dt, "metrics": metrics,
                "info_metrics": {k: float(metrics[k][-1])
                                 for k in program.env.unwrapped.info_metrics}}
        printer.update(info)
        tracker.log_segment(info)
        if callback is not None:
            callback(info)
        if out and c.checkpoint:
            _save_history(out, history)     # before the state: a resume takes its prefix
            ckpt.save(out, seg + 1, state, keep=c.keep_checkpoints)
        if keeper.due(seg + 1):             # after the checkpoint: a resume never repeats it
            keeper(seg + 1, info["env_steps"], jax.device_get(program.params(state)))
    sps = timed_steps / timed_seconds if timed_seconds > 0 else float("nan")
    result = _finish(program, state, _concat(history), jax.device_get(bc_metrics), t_init + t_seg,
                     sps, t_start, out, write_csv=not tracker.writes_metrics_csv)
    result.evals = keeper.evals
    result.best_params = keeper.best_params(lambda name: _load_params(program, out, name))
    return result


def _concat(history: list[dict]) -> dict:
    """Per-segment metric dicts as one dict of per-iteration arrays ({} for none)."""
    return {k: np.concatenate([h[k] for h in history]) for k in history[0]} if history else {}


# The learned parts of a TrainState: a resumed checkpoint must hold finite values there.
_LEARNED = ("policy", "value", "opt_state", "obs_stats", "reward_stats")


def _history_path(out: Path) -> Path:
    return Path(out) / "checkpoints" / "metrics.npz"


def _save_history(out: Path, history: list[dict]) -> None:
    """Per-iteration metrics so far, next to the checkpoints, so a resumed run reports them all."""
    path = _history_path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name("metrics.tmp.npz")
    np.savez(tmp, **_concat(history))
    tmp.replace(path)


def _load_history(out: Path, iterations: int) -> list[dict]:
    """The first ``iterations`` rows of the saved metrics ([] when missing or too short)."""
    path = _history_path(out)
    if not path.exists():
        return []
    with np.load(path) as f:
        full = {k: f[k] for k in f.files}
    if not full or any(len(v) < iterations for v in full.values()):
        return []
    return [{k: v[:iterations] for k, v in full.items()}]


def _finish(program, state: TrainState, metrics, bc_metrics, compile_s, sps, t_start, out,
            write_csv: bool = True):
    params = program.params(state)
    result = TrainResult(program.config, params, metrics, bc_metrics, compile_s, sps,
                         time.perf_counter() - t_start, program)
    if out:
        save_run(program.config, params, out)
        summary = {"final_return": result.final_return, "compile_seconds": compile_s,
                   "steps_per_second": sps, "wall_seconds": result.wall_seconds}
        if metrics:
            summary["final_distance"] = float(metrics["episode_distance"][-1])
            summary["env_steps"] = int(metrics["env_steps"][-1])
            if write_csv:         # else the csv logger wrote it, segment by segment
                write_metrics_csv(out / "metrics.csv", metrics)
            from walkerjax.viz import learning_curve
            learning_curve(metrics, out / "learning_curve.png",
                           ys=("episode_return", "episode_distance"))
        if bc_metrics:
            summary["bc_test_r2"] = np.asarray(bc_metrics["bc_test_r2"]).tolist()
            summary["bc_final_test_loss"] = float(np.asarray(bc_metrics["bc_test_loss"])[-1])
        write_json(out / "result.json", summary)
    return result


class NoRunError(ConfigError, FileNotFoundError):
    """A directory that holds no finished ``train`` run (config.json and params/)."""


def read_run_config(run_dir: str | Path) -> TrainConfig:
    """The validated config of a run directory's ``config.json``; :class:`ConfigError` naming the
    file when it is unreadable or holds a bad config."""
    from walkerjax.config_io import from_dict
    cfg_path = Path(run_dir) / "config.json"
    try:
        return from_dict(read_mapping(cfg_path, "TrainConfig fields")).validate()
    except ConfigError as e:
        msg = str(e)
        raise ConfigError(msg if msg.startswith(str(cfg_path)) else f"{cfg_path}: {msg}") from None


def _run_program(run_dir: Path) -> Program:
    cfg_path = run_dir / "config.json"
    if not cfg_path.is_file() or not (run_dir / "params").is_dir():
        raise NoRunError(f"{run_dir} holds no finished run (config.json and params/)")
    return Program(read_run_config(run_dir))


# What train() writes into a run directory (and ``walkerjax eval`` under eval/).
RUN_FILES = ("config.json", "run_info.json", "metrics.csv", "learning_curve.png", "result.json",
             "checkpoints", "params", "eval.json", "eval_gait.png", "eval_episode.gif",
             "eval_episode.mp4", "eval", "tensorboard", "wandb", "best_params", "evals.json")


def run_files(out: str | Path) -> list[str]:
    """The entries of :data:`RUN_FILES` present in ``out`` (empty when it is no run)."""
    out = Path(out)
    return [n for n in RUN_FILES if (out / n).exists()] if out.is_dir() else []


def remove_run(out: str | Path) -> list[str]:
    """Deletes a run's files (:data:`RUN_FILES`) from ``out``, nothing else; returns their names."""
    gone = run_files(out)
    for name in gone:
        p = Path(out) / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()
    return gone


def _load_params(program: Program, run_dir: Path, name: str = "params") -> dict:
    state, _ = jax.eval_shape(program.init, jax.random.PRNGKey(0), program.config.hparams())
    params = ckpt.load_params(run_dir, program.params(state), name)
    params.setdefault("reward_stats", normalization.init(1))   # runs saved before reward stats
    return params


def save_run(config: TrainConfig, params: dict | None, out: str | Path,
             best: tuple[dict, list[dict]] | None = None) -> Path:
    """Writes a run directory: ``config.json`` and, with ``params``, ``params/`` (orbax); with
    ``best=(best_params, evals)`` also ``best_params/`` and ``evals.json``, as a run trained with
    ``eval_every`` has them. Such a directory is what :func:`load_run`, ``walkerjax eval`` and
    ``init_from`` read; a sweep job's ``(config, params)`` becomes one this way."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "config.json", config.to_dict(), default=str)
    if params is not None:
        ckpt.save_params(out, params)
    if best is not None:
        ckpt.save_params(out, best[0], best_on_eval.BEST_DIR)
        best_on_eval.write_evals(out, config.eval_episodes, best[1])
    return out


def load_run(run_dir: str | Path, name: str = "params") -> tuple[Program, dict]:
    """The program and final parameters (:data:`walkerjax.training.PARAM_KEYS`) of a finished
    ``train`` run directory; ``name="best_params"``: its best-on-eval policy instead
    (:mod:`walkerjax.best_on_eval`)."""
    program = _run_program(Path(run_dir))
    return program, _load_params(program, Path(run_dir), name)


def load_checkpoint(run_dir: str | Path) -> tuple[Program, dict, int]:
    """The program, parameters and segment count of a run directory's latest training checkpoint:
    a run still training, or one that was interrupted (``walkerjax eval --checkpoint``)."""
    run_dir = Path(run_dir)
    if not (run_dir / "config.json").is_file() or ckpt.latest(run_dir) is None:
        raise NoRunError(f"{run_dir} holds no training checkpoint (config.json and "
                         "checkpoints/segment_*)")
    program = Program(read_run_config(run_dir))
    like, _ = jax.eval_shape(program.init, jax.random.PRNGKey(0), program.config.hparams())
    state, segment = ckpt.restore(run_dir, like)
    return program, program.params(state), segment


class WarmStartError(ConfigError):
    """``init_from`` names no finished run, or one whose networks or env sizes do not fit."""


# What a warm start's source and target must share: the policy and value networks' shapes and
# heads, and what the policy's input is.
_WARM_START_KEYS = {
    "observation size": lambda p: p.env.observation_size,
    "action size": lambda p: p.env.action_size,
    "policy/value hidden sizes": lambda p: p.config.networks,
    "state_dependent_std": lambda p: p.config.state_dependent_std,
    "squash": lambda p: p.config.squash,
    "normalize_obs": lambda p: p.config.normalize_obs,
}


def warm_start_source(run_dir: str | Path) -> Program:
    """The program of the run ``init_from`` names; :class:`WarmStartError` (one line) when the
    directory holds no finished run or its config.json is unreadable or invalid."""
    try:
        return _run_program(Path(run_dir))
    except ConfigError as e:
        raise WarmStartError(f"TrainConfig.init_from={str(run_dir)!r} is invalid: {e}") from None


def load_warm_start(program: Program, run_dir: str | Path | None = None) -> dict | None:
    """The params of the run ``run_dir`` (default: ``program.config.init_from``) names (policy,
    value, obs and reward normaliser statistics), or None without one.

    Only the params travel: the optimiser starts fresh, and the hyperparameters and env are
    ``program.config``'s. Raises :class:`WarmStartError` (one line) when the directory holds no
    finished run, or naming both sides when the two runs' observation or action sizes, networks or
    observation normalisation differ."""
    run_dir = program.config.init_from if run_dir is None else run_dir
    if run_dir is None:
        return None
    run_dir = Path(run_dir)
    source = warm_start_source(run_dir)
    diffs = [f"{name} {get(source)} there vs {get(program)} here"
             for name, get in _WARM_START_KEYS.items() if get(source) != get(program)]
    if diffs:
        raise WarmStartError(f"TrainConfig.init_from={str(run_dir)!r} cannot warm-start this "
                             f"config ({source.config.env} -> {program.config.env}): "
                             + "; ".join(diffs))
    return _load_params(source, run_dir)

"""Command line: ``walkerjax <command> ...`` (also ``python -m walkerjax``).

Each subcommand is one ``_add_<name>(subparsers)`` function that builds its parser and sets
``func`` to a ``cmd_<name>(args) -> int`` handler; list the adder in :data:`COMMANDS`. Handlers
report usage problems (unknown env, bad option) with :class:`UsageError`, which :func:`main`
prints as one line and turns into exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import re
import runpy
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from walkerjax.config import ConfigError
from walkerjax.config_io import parse_axis, parse_pairs

PROG = "walkerjax"


class UsageError(Exception):
    """A user error: printed as one line, exit code 2 (as is any
    :class:`walkerjax.config.ConfigError`: bad config fields, env options, files, checkpoints)."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``prog: error: ...``) instead of usage + error."""

    def error(self, message):
        raise UsageError(f"{message} (see '{self.prog} --help')")


# --- shared helpers --------------------------------------------------------------------------
def log(msg: str) -> None:
    print(f"[{PROG}] {msg}", flush=True)


def _flatten(groups) -> list[str]:
    return [x for g in (groups or ()) for x in (g if isinstance(g, list) else [g])]


def check_env_name(name: str) -> None:
    from walkerjax.envs import available
    if name not in available():
        raise UsageError(f"unknown env {name!r}; available envs: {', '.join(available())} "
                         "(an env of your own: --import the module or .py file that registers it)")


def import_user_code(specs: Sequence[str]) -> None:
    """Runs each ``--import`` target, so the envs it registers have names here: a ``.py`` file
    (run as a module would be, not as ``__main__``), else a module on ``sys.path``."""
    for spec in specs:
        if spec.endswith(".py") or os.sep in spec:
            if not Path(spec).is_file():
                raise UsageError(f"--import {spec}: no such file")
            runpy.run_path(spec)
            continue
        try:
            importlib.import_module(spec)
        except ModuleNotFoundError as e:
            if e.name is None or not spec.startswith(e.name):
                raise                     # the module exists; something it imports does not
            raise UsageError(f"--import {spec}: no module {e.name!r} on the Python path; give "
                             "an importable module name or the path of a .py file") from None


def check_out_dir(path: str | Path, flag: str = "--out") -> Path:
    """Fails (one line) unless ``path`` is a directory, or can be made one, that this process can
    write: no file in its place or above it. Creates nothing."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag} {path} is a file, not a directory; choose a directory path")
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    if p.exists() and not p.is_dir():
        raise UsageError(f"{flag} {path}: {p} is a file, so no directory can be made there")
    if not os.access(p, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {path}: {p} is not writable")
    return path


def _check_positive(flag: str, value, minimum=1) -> None:
    if value is not None and value < minimum:
        raise UsageError(f"{flag} must be >= {minimum}, got {value}")


def setup_compilation_cache() -> None:
    """Persistent XLA cache (MJX compiles take tens of seconds on CPU), unless already configured.
    Location: ``$WALKERJAX_CACHE_DIR`` or ``~/.cache/walkerjax/jax``; ``WALKERJAX_CACHE_DIR=off``
    disables it."""
    import jax
    if jax.config.jax_compilation_cache_dir:
        return
    where = os.environ.get("WALKERJAX_CACHE_DIR", str(Path.home() / ".cache" / PROG / "jax"))
    if where.lower() in ("", "0", "off", "none", "false"):
        return
    try:
        Path(where).mkdir(parents=True, exist_ok=True)
    except OSError:
        return
    jax.config.update("jax_compilation_cache_dir", where)


def print_table(title: str, rows: Sequence[tuple[str, str]]) -> None:
    width = max(len(k) for k, _ in rows)
    vwidth = max(len(v) for _, v in rows)
    line = "-" * (width + vwidth + 5)
    print(line)
    print(f"  {title}")
    print(line)
    for k, v in rows:
        print(f"  {k:<{width}}  {v:>{vwidth}}")
    print(line, flush=True)


# --- expert ----------------------------------------------------------------------------------
def _add_expert(sub) -> None:
    p = sub.add_parser("expert", help="evaluate an env's built-in expert controller",
                       description="Roll out the env's expert (e.g. the passive walker's FSM) on "
                                   "seeded episodes; write result.json, gait.png and a video.")
    p.add_argument("env", help="environment name (see 'walkerjax envs')")
    p.add_argument("--episodes", type=int, default=100, help="number of episodes (default 100)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the resets (default 0)")
    p.add_argument("--seconds", type=float, default=None,
                   help="episode length in seconds (default: the env's)")
    p.add_argument("--set", dest="overrides", action="append", nargs="+", metavar="KEY=VALUE",
                   help="env option override, value parsed as a Python literal (repeatable)")
    p.add_argument("--video", choices=("auto", "gif", "mp4", "none"), default="auto",
                   help="video of episode 0: mp4 when an ffmpeg writer is installed (auto), gif, "
                        "or none")
    p.add_argument("--render", choices=("auto", "gl", "stick"), default="auto",
                   help="video frames from MuJoCo's OpenGL renderer, a matplotlib stick figure, "
                        "or GL with stick fallback (auto); the bipedal walkers get a 2-D view of "
                        "the terrain, the walker and its lidar (auto or stick)")
    p.add_argument("--fps", type=float, default=30.0,
                   help="video frame rate; the episode is subsampled to it (default 30)")
    p.set_defaults(func=cmd_expert)


def cmd_expert(args) -> int:
    from walkerjax.envs import available
    check_env_name(args.env)
    if args.episodes < 1:
        raise UsageError(f"--episodes must be >= 1, got {args.episodes}")
    if not args.fps > 0:
        raise UsageError(f"--fps must be > 0, got {args.fps}")
    if args.seconds is not None and not args.seconds > 0:
        raise UsageError(f"--seconds must be > 0, got {args.seconds}")
    check_out_dir(args.out)
    overrides = parse_pairs(_flatten(args.overrides))
    from walkerjax.config import check_env_options
    check_env_options(args.env, overrides, episode_seconds=args.seconds)
    setup_compilation_cache()

    from walkerjax import evaluation, reports

    try:
        env = evaluation.get_eval_env(args.env, args.seconds, **overrides)
    except (ValueError, TypeError) as e:
        raise UsageError(str(e).splitlines()[0]) from None
    if env.unwrapped.expert_action is None:
        with_expert = [n for n in available() if _has_expert(n)]
        raise UsageError(f"env {args.env!r} has no expert controller (expert_action); envs with "
                         f"an expert: {', '.join(with_expert) or 'none'}")
    _report(reports.expert_report, args.env, args.out, episodes=args.episodes, seed=args.seed,
            seconds=args.seconds, overrides=overrides, video=args.video, render=args.render,
            fps=args.fps)
    return 0


def _report(run: Callable[..., dict], *args, **kwargs) -> dict:
    """``run(*args, **kwargs)``, a :mod:`walkerjax.reports` function, with the status lines and
    table printed; a video that cannot be rendered (``--render gl`` without GL) is a usage error."""
    from walkerjax.reports import VideoError
    try:
        return run(*args, log=log, table=print_table, **kwargs)
    except VideoError as e:
        raise UsageError(str(e)) from None


def _has_expert(name: str) -> bool:
    from walkerjax.envs import has_expert
    return has_expert(name)



# --- train / sweep / eval --------------------------------------------------------------------
def _add_config_args(p) -> None:
    p.add_argument("env", help="environment name (see 'walkerjax envs')")
    p.add_argument("--config", help="YAML or JSON file of TrainConfig fields")
    p.add_argument("--set", dest="overrides", action="append", nargs="+", metavar="KEY=VALUE",
                   help="TrainConfig field (or env.OPTION) override, value parsed as a Python "
                        "literal (repeatable), e.g. --set total_steps=200000 learning_rate=1e-3")
    p.add_argument("--out", help="output directory (default: a new runs/<env>-<algo>-<date>-<time>)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="TrainConfig.seed, the training PRNG seed (same as --set seed=N; "
                        "default 0); in a sweep the seed of every job (a grid axis seed=... "
                        "varies it instead)")


def _load_train_config(args, resume: bool = False):
    """The validated config (``validate`` and the env options' ``check_env``) and grid of a
    train/sweep command line. With ``resume`` the run's own ``config.json`` is the base, and any
    ``--config``/``--set`` value must agree with it."""
    from walkerjax.config import TrainConfig
    from walkerjax.config_io import apply_overrides, from_dict, load_config
    check_env_name(args.env)

    def build(base):
        cfg, grid = base, {}
        if args.config:
            cfg, grid = load_config(args.config, base=cfg, with_grid=True)
        cfg = from_dict({"env": args.env}, cfg)
        return apply_overrides(cfg, _flatten(args.overrides) + _flag_overrides(args)), grid

    try:
        cfg, grid = build(TrainConfig())
        if resume and not args.out:
            raise UsageError("--resume needs --out RUN, the run directory to continue")
        out = args.out or str(_stamped(Path("runs"), f"{cfg.env}-{cfg.algo}-"))
        if resume:
            saved = _resume_base(Path(out))
            cfg, grid = build(saved)
            diffs = [f"{f}={getattr(cfg, f)!r} (the run has {getattr(saved, f)!r})"
                     for f in saved.to_dict() if f not in ("out_dir", "logger")
                     and getattr(cfg, f) != getattr(saved, f)]
            if diffs:
                raise UsageError(f"--resume: this command's values differ from {out}/config.json: "
                                 f"{', '.join(diffs)}; a resumed run keeps its config: drop those "
                                 "values, or start a new run with another --out")
        cfg = cfg.replace(out_dir=out).validate().check_env()
        grid.update(_cli_grid(args))
        from walkerjax.train import warm_start_source
        # each start a finished run with a valid config.json: a grid axis's, else the config's
        for source in grid.get("init_from", [cfg.init_from]):
            if source is not None:
                warm_start_source(source)
        return cfg, grid
    except (UsageError, ConfigError):
        raise
    except (ValueError, TypeError, OSError) as e:
        raise UsageError(str(e).splitlines()[0]) from None


def _stamped(parent: Path, prefix: str = "") -> Path:
    """``parent/<prefix>YYYYmmdd-HHMMSS``, with ``-2``, ``-3``, ... when that exists: a run or
    evaluation without a name of its own never lands in an earlier one's directory."""
    stamp = f"{prefix}{time.strftime('%Y%m%d-%H%M%S')}"
    out, i = parent / stamp, 1
    while out.exists():
        i += 1
        out = parent / f"{stamp}-{i}"
    return out


def _flag_overrides(args) -> list[str]:
    """The config fields that flags set (``--logger NAME`` is ``--set logger=NAME``, ``--seed N``
    is ``--set seed=N``), as ``key=value`` pairs applied after ``--set``."""
    return [f"{field}={getattr(args, field)}" for field in ("seed", "logger")
            if getattr(args, field, None) is not None]


def _resume_base(out: Path):
    """The config a ``--resume`` of ``out`` continues; fails unless ``out`` holds a run with a
    checkpoint whose files match their checksums."""
    from walkerjax import checkpoint as ckpt
    from walkerjax.train import read_run_config
    if not (out / "config.json").is_file():
        what = "does not exist" if not out.exists() else "holds no run (no config.json)"
        raise UsageError(f"--resume: {out} {what}; there is nothing to resume (run without "
                         "--resume to start a run there)")
    last = ckpt.latest(out)
    if last is None:
        raise UsageError(f"--resume: {out} holds no checkpoint (checkpoints/segment_*) to resume "
                         "from; pass --force instead of --resume to train it again from scratch")
    ckpt.verify(last)
    return read_run_config(out)


def _check_train_out(args, out: Path) -> None:
    """The run directory may be written: not a file, no sweep, and no earlier run unless
    ``--resume`` (continue it) or ``--force`` (replace it)."""
    from walkerjax.train import run_files
    check_out_dir(out)
    sweep_files = [n for n in SWEEP_FILES if (out / n).exists()]
    if sweep_files:
        raise UsageError(f"--out {out} holds a sweep ({', '.join(sweep_files)}); choose another "
                         "--out for the run")
    found = run_files(out)
    if found and not (args.resume or args.force):
        raise UsageError(f"--out {out} already holds a run ({', '.join(found[:5])}"
                         f"{', ...' if len(found) > 5 else ''}); pass --resume to continue it, "
                         "--force to replace it, or choose another --out")


SWEEP_FILES = ("sweep.csv", "sweep.json", "sweep.png")


def _add_train(sub) -> None:
    p = sub.add_parser("train", help="train a policy (PPO, TRPO or BC) on an env",
                       description="One compiled training program run in segments; writes "
                                   "config, versions, metrics.csv, learning_curve.png, result.json, "
                                   "orbax checkpoints, then evaluates the policy (eval.json, video).")
    _add_config_args(p)
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its last checkpoint, with its config.json "
                        "(an error when --out holds no checkpoint)")
    p.add_argument("--force", action="store_true",
                   help="replace the run already in --out (its files are deleted first)")
    p.add_argument("--eval-episodes", type=int, default=8, help="deterministic eval episodes (0: skip)")
    p.add_argument("--video", choices=("auto", "gif", "mp4", "none"), default="auto")
    p.add_argument("--logger", metavar="NAME", default=None,
                   help="experiment tracking, TrainConfig.logger (same as --set logger=NAME): "
                        "none (default), csv (metrics.csv rows after each segment), tensorboard "
                        "(event files in OUT/tensorboard/; needs tensorboardX), wandb (needs "
                        "wandb); a --resume may change it")
    p.set_defaults(func=cmd_train)


def cmd_train(args) -> int:
    if args.resume and args.force:
        raise UsageError("--resume and --force exclude each other: --resume continues the run in "
                         "--out, --force replaces it")
    _check_positive("--eval-episodes", args.eval_episodes, 0)
    if args.out:
        check_out_dir(args.out)
    cfg, _ = _load_train_config(args, resume=args.resume)
    from walkerjax import loggers
    loggers.check(cfg)              # its package is installed: before --force deletes anything
    out = Path(cfg.out_dir)
    _check_train_out(args, out)
    setup_compilation_cache()
    from walkerjax.train import remove_run, train
    if args.force and not args.resume:
        gone = remove_run(out)
        if gone:
            log(f"--force: deleted the previous run in {out}/ ({', '.join(gone)})")
    log(f"training {cfg.algo} on {cfg.env}: {cfg.iterations * cfg.batch_size:,d} env steps "
        f"({cfg.num_envs} envs x {cfg.rollout_length} steps x {cfg.iterations} iterations) "
        f"in {cfg.num_segments} segments")
    result = train(cfg, progress=True, resume=args.resume, log=log)
    rows = [("compile [s]", f"{result.compile_seconds:.1f}"),
            ("wall [s]", f"{result.wall_seconds:.1f}")]
    if result.metrics:
        rows += [("env steps", f"{int(result.metrics['env_steps'][-1]):,d}"),
                 ("final episode return", f"{result.final_return:.3f}"),
                 ("steady-state env steps/s", f"{result.steps_per_second:,.0f}")]
    if result.bc_metrics:
        r2 = ", ".join(f"{v:.3f}" for v in result.bc_metrics["bc_test_r2"])
        rows.append(("BC held-out R^2 per action", r2))
    print_table(f"{cfg.algo} on {cfg.env}", rows)
    log(f"wrote {cfg.out_dir}/ (config.json, metrics.csv, learning_curve.png, result.json, checkpoints)")
    from walkerjax.checkpoint import CheckpointError, check_finite
    try:
        check_finite(result.params, f"{cfg.out_dir}/params")
    except CheckpointError as e:    # diverged: say so, exit 1, and evaluate nothing
        print(f"{PROG}: error: training diverged: {str(e).split(': ', 1)[1]} (see "
              f"{cfg.out_dir}/metrics.csv)", file=sys.stderr, flush=True)
        return 1
    if args.eval_episodes > 0:
        from walkerjax import reports
        _report(reports.evaluate_trained, result, episodes=args.eval_episodes, video=args.video)
    return 0


def _add_sweep(sub) -> None:
    p = sub.add_parser("sweep", help="run a hyperparameter grid as vmapped compiled calls",
                       description="Seeds and numeric hyperparameters are vmapped in one compiled "
                                   "call; static axes (arch, num_envs, ...) give one call each. "
                                   "Writes sweep.csv, sweep.json and sweep.png.")
    _add_config_args(p)
    p.add_argument("--grid", action="append", nargs="+", metavar="KEY=V1,V2",
                   help="grid axis, e.g. --grid seed=0,1,2 learning_rate=1e-3,1e-4 (adds to the "
                        "config file's 'grid' mapping); init_from=DIR/jobs/* is every saved job "
                        "of an earlier sweep")
    p.add_argument("--devices", type=int, default=None,
                   help="shard the jobs over the first N local devices (default: all)")
    p.add_argument("--chunk-size", type=int, default=None, help="max jobs per compiled call")
    p.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                   help="do not start a segment that would end past this wall-clock budget, compile "
                        "included (the jobs keep what they learned; chunks not begun are left out)")
    p.add_argument("--eval-episodes", type=int, default=0, metavar="N",
                   help="evaluate every job's final policy on N deterministic episodes of held-out "
                        "courses (reset seed 10,000 + the job's seed), add eval_* columns, rank "
                        "by eval_return and write the best job's run directory to --out/best_job "
                        "(default 0: rank by the last training return); with --set eval_every=K "
                        "(best-on-eval during training, on eval_episodes courses of reset seed "
                        "1000) each job's best policy too: eval_best_* columns, ranked by "
                        "eval_best_return, best_job/best_params")
    p.add_argument("--save-jobs", action="store_true",
                   help="also write every job's run directory (config, final params; with "
                        "eval_every its best_params) to --out/jobs/<row>_<grid values>, to "
                        "continue each job with init_from or evaluate it later (by default only "
                        "--eval-episodes' best_job is written)")
    p.add_argument("--force", action="store_true",
                   help="overwrite the sweep.csv/json/png already in --out")
    p.set_defaults(func=cmd_sweep)


def _cli_grid(args) -> dict:
    """The ``--grid`` axes of a sweep command line (none for train)."""
    grid = {}
    for spec in _flatten(getattr(args, "grid", None)):
        try:
            key, values = parse_axis(spec)
        except ValueError as e:
            raise UsageError(f"--grid: {e}") from None
        grid[key] = values
    return grid


def cmd_sweep(args) -> int:
    _check_positive("--chunk-size", args.chunk_size)
    _check_positive("--devices", args.devices)
    _check_positive("--time-limit", args.time_limit, minimum=0)
    _check_positive("--eval-episodes", args.eval_episodes, minimum=0)
    if args.out:
        check_out_dir(args.out)
    cfg, grid = _load_train_config(args)
    if args.seed is not None and "seed" in grid:
        raise UsageError(f"--seed {args.seed} and the grid axis seed={grid['seed']} both set the "
                         "seed; pass one of them")
    if not grid:
        raise UsageError("no grid axes: pass --grid key=v1,v2 or a config file with a 'grid' mapping")
    from walkerjax.sweep import expand_grid, save, sweep
    from walkerjax.train import run_files, save_run
    try:
        jobs = expand_grid(cfg, grid)
    except ConfigError:
        raise
    except ValueError as e:
        raise UsageError(str(e).splitlines()[0]) from None
    checked = set()
    for _, job in jobs:             # env options (a grid may vary them): names, types, ranges
        key = (job.env, job.backend, job.episode_seconds, repr(sorted(job.env_overrides.items())))
        if key not in checked:
            job.check_env()
            checked.add(key)
    out = check_out_dir(cfg.out_dir)
    found = run_files(out)
    if found:
        raise UsageError(f"--out {out} holds a training run ({', '.join(found[:5])}); choose "
                         "another --out for the sweep")
    done = [n for n in SWEEP_FILES if (out / n).exists()]
    if done and not args.force:
        raise UsageError(f"--out {out} already holds a sweep ({', '.join(done)}); pass --force to "
                         "overwrite it, or choose another --out")
    n_jobs = len(jobs)
    setup_compilation_cache()
    import jax
    devices = None
    if args.devices is not None:
        if not 1 <= args.devices <= jax.local_device_count():
            raise UsageError(f"--devices must be in 1..{jax.local_device_count()}")
        devices = jax.local_devices()[: args.devices]
    log(f"sweep of {n_jobs} jobs on {cfg.env}; out {cfg.out_dir}")
    if cfg.logger != "none":
        log(f"logger={cfg.logger} is for train runs; the sweep writes sweep.csv and sweep.json")
    evaluate = args.eval_episodes > 0     # a BC sweep too: a clone's R^2 does not say it walks
    res = sweep(cfg.replace(out_dir=None, logger="none"), grid, devices=devices,
                chunk_size=args.chunk_size, out_dir=cfg.out_dir, time_limit_s=args.time_limit,
                keep_params=evaluate or args.save_jobs)
    metric = "bc_test_r2" if cfg.algo == "bc" else "final_return"  # R^2 compares across bc_loss
    if evaluate:
        metric = "eval_best_return" if res.best_params else "eval_return"
        _add_evaluations(res, args.eval_episodes)
        save(res, Path(cfg.out_dir), grid)   # the sweep saved its rows as it went; now with eval_*
    best = _best_row(res.rows, metric)

    def save_job(j: int, where: Path) -> None:
        save_run(res.configs[j], res.params[j], where,
                 (res.best_params[j], res.evals[j]) if res.best_params else None)
    if evaluate and best is not None:
        save_job(res.rows.index(best), Path(cfg.out_dir) / "best_job")
    if args.save_jobs:
        for j, row in enumerate(res.rows):
            save_job(j, Path(cfg.out_dir) / "jobs" / job_dir_name(j, row, grid))
    if cfg.algo == "bc":   # no env steps
        score = [("its BC test R^2" if evaluate else "best BC test R^2",
                  f"{best['bc_test_r2']:.3f}" if best else "nan"),
                 ("its BC test loss", f"{best['final_bc_test_loss']:.4g}" if best else "nan")]
    else:
        score = [("env steps/s (all jobs)", f"{res.steps_per_second:,.0f}")]
    if metric != "bc_test_r2":
        score.append((f"best {metric.replace('_', ' ')}", f"{best[metric]:.3f}" if best else "nan"))
        if evaluate and best:
            pre = metric[:-len("return")]     # eval_ or eval_best_
            score += [(f"its {pre.replace('_', ' ')}distance [m]",
                       f"{best[pre + 'distance']:.2f} +- {best[pre + 'distance_std']:.2f}"),
                      (f"its {pre.replace('_', ' ')}falls", f"{best[pre + 'fall_rate']:.0%}")]
    print_table(f"sweep: {n_jobs} jobs in {res.programs} compiled program(s)", [
        ("compile + cloning [s]" if cfg.algo == "bc" else "compile [s]",
         f"{res.compile_seconds:.1f}"), ("wall [s]", f"{res.wall_seconds:.1f}"),
        ("best job", ", ".join(f"{k}={best[k]}" for k in grid) if best else
         f"none (no job has a finite {metric}: no episode ended yet?)"), *score])
    log(f"wrote {cfg.out_dir}/sweep.csv, sweep.json, sweep.png"
        + (", best_job/ (the best job's run directory)" if evaluate and best else "")
        + (f", jobs/ ({len(res.rows)} run directories)" if args.save_jobs else ""))
    return 0


def job_dir_name(index: int, row: dict, grid: dict) -> str:
    """``--save-jobs``' directory name of a job: its row number and grid values, e.g.
    ``003_seed=1_learning_rate=0.0001``; a path value (``init_from``) by its last part, so that
    fine-tuning an earlier sweep's jobs gives ``003_init_from=001_seed=1_...`` wherever they lay
    (characters a path cannot hold become ``_``)."""
    def shown(v):
        return Path(v).name if isinstance(v, str) and "/" in v else v
    label = "_".join(f"{k}={shown(row.get(k))}" for k in grid)
    return f"{index:03d}_" + re.sub(r"[^\w.=+-]+", "_", label)[:120]


EVAL_COLUMNS = {"eval_return": "mean_return", "eval_return_std": "std_return",
                "eval_distance": "mean_distance", "eval_distance_std": "std_distance",
                "eval_fall_rate": "fall_rate", "eval_finish_rate": "finish_rate",
                "eval_finish_return": "finish_return", "eval_finish_time_s": "finish_time_s"}


def _add_evaluations(res, episodes: int) -> None:
    """Adds each job's deterministic held-out evaluation to its row (``EVAL_COLUMNS``), and with
    best-on-eval (``eval_every``) that of its best params too (``eval_best_*``)."""
    log(f"evaluating {len(res.rows)} jobs x {episodes} deterministic episodes")
    t = time.perf_counter()
    policies = [("final", "eval_")] + ([("best", "eval_best_")] if res.best_params else [])
    for which, prefix in policies:
        for row, summary in zip(res.rows, res.evaluate(episodes=episodes, which=which)):
            row.update({prefix + col[len("eval_"):]: summary[key]
                        for col, key in EVAL_COLUMNS.items() if key in summary})
    log(f"evaluated in {time.perf_counter() - t:.0f} s")


def _best_row(rows: list[dict], metric: str) -> dict | None:
    """The row with the largest finite ``metric`` (NaN: no episode ended yet), or None."""
    finite = [r for r in rows if math.isfinite(r[metric])]
    return max(finite, key=lambda r: r[metric]) if finite else None


def _add_eval(sub) -> None:
    p = sub.add_parser("eval", help="evaluate a trained run (reads RUN_DIR/config.json and params)",
                       description="Evaluates a run's final policy deterministically; writes "
                                   "eval.json, eval_gait.png and a video into "
                                   "RUN_DIR/eval/NAME/ (the training's own evaluation in RUN_DIR "
                                   "is left as it is).")
    p.add_argument("run_dir", help="output directory of 'walkerjax train'")
    p.add_argument("--episodes", type=int, default=20, help="number of episodes (default 20)")
    p.add_argument("--seed", type=int, default=1, help="PRNG seed of the resets (default 1)")
    p.add_argument("--name", default=None,
                   help="subdirectory of RUN_DIR/eval/ to write (default: the date and time, "
                        "e.g. 20261215-142501)")
    p.add_argument("--force", action="store_true", help="overwrite RUN_DIR/eval/NAME/ if it exists")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--checkpoint", action="store_true",
                       help="evaluate the latest training checkpoint instead of the final params "
                            "(a run still training, or interrupted)")
    which.add_argument("--best", action="store_true",
                       help="evaluate best_params/, the best policy of the evaluations during "
                            "training (a run trained with eval_every > 0)")
    p.add_argument("--video", choices=("auto", "gif", "mp4", "none"), default="auto")
    p.add_argument("--video-episode", default="0", metavar="E|longest|best",
                   help="the episode the video and the gait plot show: its index (default 0), "
                        "'longest' (the farthest walk) or 'best' (the highest return)")
    p.set_defaults(func=cmd_eval)


def _eval_out(run_dir: Path, name: str | None, force: bool) -> Path:
    if name is not None:
        if not name or name in (".", "..") or "/" in name or os.sep in name:
            raise UsageError(f"--name {name!r} must be a plain directory name (no '/')")
        out = run_dir / "eval" / name
        check_out_dir(out, "--name")
        if out.exists() and any(out.iterdir()) and not force:
            raise UsageError(f"{out} already holds an evaluation; pass --force to overwrite it, "
                             "or choose another --name")
        return out
    out = _stamped(run_dir / "eval")
    check_out_dir(out, "RUN_DIR")
    return out


def cmd_eval(args) -> int:
    _check_positive("--episodes", args.episodes)
    if not 0 <= args.seed < 2 ** 32:
        raise UsageError(f"--seed must be in [0, 2**32), got {args.seed}")
    video_episode = _video_episode(args.video_episode, args.episodes)
    run_dir = Path(args.run_dir)
    from walkerjax.train import NoRunError, read_run_config
    if not args.checkpoint and (not (run_dir / "config.json").is_file()
                                or not (run_dir / "params").is_dir()):
        raise NoRunError(f"{run_dir} holds no finished run (config.json and params/); "
                         "--checkpoint evaluates the latest checkpoint of an unfinished one")
    from walkerjax.best_on_eval import BEST_DIR
    if args.best and not (run_dir / BEST_DIR).is_dir():
        raise UsageError(f"{run_dir} has no {BEST_DIR}/: only a run trained with eval_every > 0 "
                         "keeps its best policy")
    if (run_dir / "config.json").is_file():
        read_run_config(run_dir).check_env()
    out = _eval_out(run_dir, args.name, args.force)
    setup_compilation_cache()
    from walkerjax import reports
    which = "checkpoint" if args.checkpoint else "best" if args.best else "params"
    _report(reports.evaluate_saved, run_dir, out, which, episodes=args.episodes,
            video=args.video, seed=args.seed, video_episode=video_episode)
    return 0


def _video_episode(text: str, episodes: int) -> int | str:
    """``--video-episode``, checked before anything is loaded: an index, 'longest' or 'best'."""
    from walkerjax.reports import check_video_episode
    try:
        return check_video_episode(text, episodes)
    except ValueError as e:
        raise UsageError(f"--video-episode: {e}") from None


# --- bench -----------------------------------------------------------------------------------
def _add_bench(sub) -> None:
    p = sub.add_parser("bench", help="measure physics and training throughput (table, JSON, plot)",
                       description="Physics and PPO training env steps/s per env x backend x "
                                   "batch, compile time cold and from the persistent cache, a "
                                   "vmapped sweep against one job of the same batch, and native "
                                   "MuJoCo alone as the CPU anchor (walkerjax.bench). Writes "
                                   "bench.json, bench.md and bench.png to --out.")
    p.add_argument("--envs", nargs="+", default=["passive_walker"], metavar="ENV")
    p.add_argument("--backends", nargs="+", default=["auto"],
                   choices=("auto", "jax", "warp", "mujoco"),
                   help="physics backends (default: auto, the one training would pick here)")
    p.add_argument("--batches", nargs="+", type=int, default=[256], metavar="N",
                   help="envs per measurement")
    p.add_argument("--jobs", type=int, default=4,
                   help="seeds of the sweep row (batch / jobs envs each; 1: no sweep row)")
    p.add_argument("--iterations", type=int, default=10, help="training iterations per run")
    p.add_argument("--rollout-length", type=int, default=32)
    p.add_argument("--physics-steps", type=int, default=100, help="control steps per physics call")
    p.add_argument("--set", dest="overrides", nargs="+", default=[], metavar="KEY=VALUE",
                   help="TrainConfig fields of the training rows (default: arch=tiny epochs=4 "
                        "minibatches=8)")
    p.add_argument("--no-cached-run", action="store_true",
                   help="skip the second training run that times the compile from the cache")
    p.add_argument("--no-native", action="store_true", help="skip the mujoco.rollout rows")
    p.add_argument("--no-brax", action="store_true",
                   help="skip the rows of Brax's PPO (measured when brax is installed)")
    p.add_argument("--out", default="bench", help="directory for bench.json, bench.md, bench.png")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args) -> int:
    for name in args.envs:
        check_env_name(name)
    for batch in args.batches:
        _check_positive("--batches", batch)
    _check_positive("--jobs", args.jobs)
    _check_positive("--rollout-length", args.rollout_length)
    _check_positive("--physics-steps", args.physics_steps)
    if args.iterations < 2:
        raise UsageError("--iterations must be >= 2: the first of two segments holds the warm-up")
    out = check_out_dir(args.out)
    from walkerjax import bench
    from walkerjax.config_io import apply_overrides
    recipe = apply_overrides(bench.RECIPE, args.overrides).validate()
    partial = out / "bench.partial.jsonl"
    partial.unlink(missing_ok=True)

    def save_partial(row):      # a cut run keeps what it measured
        out.mkdir(parents=True, exist_ok=True)
        with partial.open("a") as f:
            f.write(json.dumps(row, default=float) + "\n")

    result = bench.run(args.envs, args.backends, args.batches, rollout_length=args.rollout_length,
                       iterations=args.iterations, jobs=args.jobs,
                       physics_steps=args.physics_steps, recipe=recipe,
                       cached_run=not args.no_cached_run, native=not args.no_native,
                       brax=False if args.no_brax else None, log=log, on_row=save_partial)
    paths = bench.write_report(result, out)
    partial.unlink(missing_ok=True)
    print(bench.markdown(result))
    log(f"wrote {', '.join(str(p) for p in paths)}")
    return 0


# --- envs ------------------------------------------------------------------------------------
def _add_envs(sub) -> None:
    p = sub.add_parser("envs", help="list the registered environments")
    p.set_defaults(func=cmd_envs)


def cmd_envs(args) -> int:
    from walkerjax.envs import available
    for name in available():
        print(f"{name}{'  (expert)' if _has_expert(name) else ''}")
    return 0


# --- entry point -----------------------------------------------------------------------------
# One adder per subcommand: it builds the subparser and sets ``func``.
COMMANDS: list[Callable[[Any], None]] = [_add_train, _add_sweep, _add_eval, _add_expert,
                                          _add_bench, _add_envs]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="JAX legged-locomotion RL on MuJoCo MJX")
    from walkerjax.reporting import package_version
    parser.add_argument("--version", action="version",
                        version=f"{PROG} {package_version(PROG) or 'unknown (not installed)'}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for add in COMMANDS:
        add(sub)
    for p in sub.choices.values():
        p.add_argument("--import", dest="imports", action="append", default=[],
                       metavar="MODULE|FILE.py",
                       help="import a module or run a .py file first, e.g. one that registers an "
                            "env of your own (repeatable)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the command line; returns 0 on success, raises ``SystemExit(2)`` on usage errors."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        import_user_code(args.imports)
        return int(args.func(args) or 0)
    except (UsageError, ConfigError) as e:
        msg = " ".join(str(e).split("\n")[0].split()) or type(e).__name__
        print(f"{PROG}: error: {msg}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        raise SystemExit(130) from None


if __name__ == "__main__":
    sys.exit(main())

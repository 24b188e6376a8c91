"""BipedalWalker with PPO: normal terrain from scratch, hardcore from scratch, and hardcore
warm-started from each normal policy (smaller learning rate, larger clip epsilon), seeds vmapped.

    python examples/bipedal_transfer.py --out runs/bipedal_transfer            # GPU scale
    python examples/bipedal_transfer.py --num-envs 32 --rollout-length 256 \\
        --normal-steps 3000000 --hardcore-steps 3000000 --out runs/bipedal_cpu   # CPU scale

The recipe is ``examples/bipedal_walker.yaml`` / ``bipedal_walker_hardcore.yaml``. Every phase is
one ``walkerjax.sweep`` call (seeds, and for the transfer the learning rate x clip epsilon grid);
each job's final policy is evaluated like the field reports it: ``--eval-episodes`` deterministic
episodes on fresh terrain, mean +- std of the Gymnasium return and the fraction reaching the
finish. Writes ``transfer_<phases>.json`` (every job's evaluation), ``curves_<phases>.npz`` and
``.png``, a run directory per normal seed (``normal_seed<S>/``, usable as ``init_from``) and one
per hardcore job (``hardcore_scratch/job<j>/``, ``hardcore_transfer/job<j>/``).
``--phases`` runs a subset (``transfer`` reads the ``normal_seed<S>/`` an earlier call wrote);
``--set key=value`` changes a field in every phase's recipe, ``--normal-grid key=v1,v2`` adds
axes to the normal phase, ``--transfer-from`` names the normal runs to warm-start from (each
with every ``--seeds``). All transfer jobs (sources x seeds x learning rates x clips) are one
sweep, one compiled program.

``--curriculum obstacle_scale=0.3:2000000 obstacle_prob=0.5:2000000 ...`` puts stages of easier
hardcore courses before the full one: each stage sets env options (``obstacle_scale``, a factor
on the obstacles' heights; ``obstacle_prob``, the chance that a grass stretch ends in an
obstacle; several joined by commas) for its env steps, every job warm-started from its own job
of the stage before (a zipped ``(init_from, seed, learning_rate, clip_eps)`` grid axis), then
``--hardcore-steps`` on Gymnasium's hardcore. The curriculum applies to both hardcore phases:
from scratch it starts from a fresh policy on the first stage's courses. Each stage's jobs are
saved as run directories (``curriculum<k>/job<j>/``, from scratch ``scratch_curriculum<k>/``)
and evaluated on that stage's courses (``--stage-eval-episodes``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import walkerjax as wj
from walkerjax.config_io import apply_overrides, load_config, parse_axis, parse_pairs
from walkerjax.sweep import grid_axes
from walkerjax.train import save_run

EXAMPLES = Path(__file__).resolve().parent


def phase(name: str, config, grid: dict, eval_episodes: int, log,
          time_limit_s: float | None = None) -> list[dict]:
    """One sweep; returns a row per job with its grid values, evaluation and curve."""
    axes = list(grid_axes(grid))
    log(f"--- {name}: {config.env}, grid {grid}, {config.total_steps:,} steps per job")
    t = time.perf_counter()
    result = wj.sweep(config, grid, keep_params=True, progress=True, time_limit_s=time_limit_s)
    wall = time.perf_counter() - t
    t_eval = time.perf_counter()    # all jobs side by side, each on the physics it trained on
    summaries = result.evaluate(episodes=eval_episodes)   # held-out courses
    best = [None] * len(summaries)    # with eval_every: each job's best-on-eval params, held out
    if result.best_params:
        best = result.evaluate(episodes=eval_episodes, which="best")
    log(f"{name}: evaluated {len(summaries)} jobs x {eval_episodes} episodes in "
        f"{time.perf_counter() - t_eval:.0f} s")
    rows = []
    for j, (row, cfg, metrics, summary) in enumerate(zip(result.rows, result.configs,
                                                         result.metrics, summaries)):
        rows.append({"phase": name, **{k: row[k] for k in axes}, "eval": summary,
                     "env_steps": np.asarray(metrics["env_steps"]).tolist(),
                     "episode_return": np.asarray(metrics["episode_return"]).tolist(),
                     "config": cfg, "params": result.params[j]})
        log(f"{name} {dict((k, row[k]) for k in axes)} after {row['env_steps']:,} steps: "
            + _scores(summary))
        if best[j] is not None:
            rows[-1].update(best_eval=best[j], evals=result.evals[j],
                            best=(result.best_params[j], result.evals[j]))
            log(f"  its best policy (after {row['best_eval_env_steps']:,} steps, "
                f"{row['best_eval_return']:.1f} on the courses that picked it): "
                + _scores(best[j]))
    log(f"{name}: {wall:.0f} s wall (compile {result.compile_seconds:.0f} s), "
        f"{result.steps_per_second:,.0f} env steps/s over all jobs")
    for r in rows:
        r["wall_seconds"] = wall
    return rows


def staged(name: str, prefix: str, config, grid: dict, stages: list, args, log, budget,
           out: Path) -> list[dict]:
    """The sweep ``grid`` over ``stages`` [(env options, steps), ...] one after another, the last
    one named ``name``, the others ``<prefix><k>``; each job is saved as ``out/<stage>/job<j>/``
    and continues its own job of the stage before, with its own grid values."""
    rows, steps_before = [], 0
    keys = ("init_from", *(k for k in grid_axes(grid) if k != "init_from"))
    for k, (options, steps) in enumerate(stages):
        final = k == len(stages) - 1
        cfg = config.replace(total_steps=steps, env_overrides={**config.env_overrides, **options})
        stage_name = name if final else f"{prefix}{k}"
        if options:
            log(f"curriculum stage {k}: {options}")
        stage = phase(stage_name, cfg, grid,
                      args.eval_episodes if final else args.stage_eval_episodes, log, budget())
        for r in stage:
            r["steps_before"] = steps_before
        steps_before += max(r["env_steps"][-1] for r in stage)   # a time limit may cut it
        rows += stage
        dirs = [str(save_run(r["config"], r["params"], out / stage_name / f"job{j}", r.get("best")))
                for j, r in enumerate(stage)]
        grid = {keys: [(d, *(r[key] for key in keys[1:])) for d, r in zip(dirs, stage)]}
    return rows


def _scores(summary: dict) -> str:
    finished = ("" if summary["finish_return"] is None else
                f", finished episodes {summary['finish_return']:.1f} in "
                f"{summary['finish_time_s']:.1f} s")
    return (f"return {summary['mean_return']:.1f} +- {summary['std_return']:.1f}, finish "
            f"{summary['finish_rate']:.2f}, falls {summary['fall_rate']:.2f}{finished}")


PHASES = ("normal", "scratch", "transfer")


def run(args, log=print) -> dict:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    shape = {k: v for k, v in dict(num_envs=args.num_envs, rollout_length=args.rollout_length,
                                   segments=args.segments).items() if v is not None}
    shape["checkpoint"] = False

    def recipe(name: str, steps: int | None):     # None: the YAML recipe's own total_steps
        base = load_config(EXAMPLES / name)
        return apply_overrides(base.replace(total_steps=steps or base.total_steps, **shape),
                               args.overrides)

    normal = recipe("bipedal_walker.yaml", args.normal_steps)
    # From scratch, hardcore gets the normal recipe; the transfer its own (smaller lr, larger clip).
    transfer = recipe("bipedal_walker_hardcore.yaml", args.hardcore_steps)
    scratch = normal.replace(env="bipedal_walker_hardcore", total_steps=transfer.total_steps)
    rows = []
    sources = [Path(p) for p in args.transfer_from] or [out / f"normal_seed{s}" for s in args.seeds]
    deadline = None if args.time_limit is None else time.perf_counter() + args.time_limit
    stages = [*args.curriculum, ({}, transfer.total_steps)]     # (env options, steps)
    left = ("normal" in args.phases) + (("scratch" in args.phases)
                                        + ("transfer" in args.phases)) * len(stages)  # sweeps to run

    def budget():   # a sweep's training time: an equal share of what is left, less its evaluation
        nonlocal left
        share = None if deadline is None else max(
            0.0, (deadline - time.perf_counter()) / left - args.eval_reserve)
        left -= 1
        return share

    if "normal" in args.phases:
        grid = {**args.normal_grid, "seed": args.seeds}
        rows += phase("normal", normal, grid, args.eval_episodes, log, budget())
        for r in rows:
            save_run(r["config"], r["params"], out / ("normal_" + "_".join(f"{k}{r[k]}" for k in grid)),
                     r.get("best"))
    if "scratch" in args.phases:
        rows += staged("hardcore_scratch", "scratch_curriculum", scratch, {"seed": args.seeds},
                       stages, args, log, budget, out)
    if "transfer" in args.phases:
        missing = [str(src) for src in sources if not (src / "params").exists()]
        if missing:
            raise SystemExit(f"the transfer phase needs the normal runs {', '.join(missing)}: "
                             "run --phases normal with the same --out first, or pass --transfer-from")
        # named sources: each is warm-started with every seed; else each with its own seed
        starts = [(str(src), seed) for src in sources
                  for seed in (args.seeds if args.transfer_from else
                               [json.loads((src / "config.json").read_text())["seed"]])]
        grid = {("init_from", "seed"): starts, "learning_rate": args.transfer_lrs,
                "clip_eps": args.transfer_clips}
        rows += staged("hardcore_transfer", "curriculum", transfer, grid, stages, args, log,
                       budget, out)
    tag = "_".join(p for p in PHASES if p in args.phases)
    report = [{k: v for k, v in r.items() if k not in ("config", "params", "best", "env_steps",
                                                        "episode_return")} for r in rows]
    (out / f"transfer_{tag}.json").write_text(json.dumps(report, indent=2, default=float))
    np.savez(out / f"curves_{tag}.npz", **{f"{r['phase']}_{i}_{k}": np.asarray(r[k])
                                          for i, r in enumerate(rows) for k in ("env_steps",
                                                                                "episode_return")})
    _plot(rows, out / f"curves_{tag}.png")
    log(f"wrote {out}/transfer_{tag}.json, curves_{tag}.npz, curves_{tag}.png")
    return {"rows": report}


def _plot(rows: list[dict], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(7, 4), layout="constrained")   # no pyplot: no global backend switch
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    styles = {"normal": ("tab:blue", "normal"),
              "hardcore_scratch": ("tab:red", "hardcore from scratch")}
    for r in rows:
        c, label = styles.get(r["phase"], ("tab:green", "hardcore by transfer"))
        if r["phase"].startswith("curriculum"):   # its stages one after another on the step axis
            c, label = "tab:olive", "transfer curriculum (easier courses)"
        elif r["phase"].startswith("scratch_curriculum"):
            c, label = "tab:orange", "scratch curriculum (easier courses)"
        steps = np.asarray(r["env_steps"]) + r.get("steps_before", 0)
        ax.plot(steps / 1e6, r["episode_return"], color=c, alpha=0.7, label=label)
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    ax.legend(unique.values(), unique.keys())
    ax.axhline(300, color="k", ls=":", lw=1)
    ax.set(xlabel="env steps per job [M]", ylabel="training episode return",
           title=f"BipedalWalker PPO: {', '.join(unique)}")
    fig.savefig(path, dpi=120)


def _axis(text: str) -> tuple[str, list]:
    try:
        return parse_axis(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _stage(text: str) -> tuple[dict, int]:
    """``OPTION=V[,OPTION=V...]:STEPS`` -> ({option: value}, steps)."""
    spec, _, steps = text.rpartition(":")
    try:
        stage = parse_pairs(spec.split(","), "--curriculum"), int(float(steps))
    except ValueError:    # ConfigError included
        raise argparse.ArgumentTypeError(
            f"a curriculum stage is OPTION=V[,OPTION=V...]:STEPS, e.g. obstacle_scale=0.3:2000000, "
            f"got {text!r}") from None
    if stage[1] <= 0:
        raise argparse.ArgumentTypeError(f"stage {text!r}: STEPS must be > 0")
    return stage


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/bipedal_transfer")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--num-envs", type=int, default=None, help="default: the YAML recipe's")
    p.add_argument("--rollout-length", type=int, default=None, help="default: the YAML recipe's")
    p.add_argument("--segments", type=int, default=None, help="default: the YAML recipe's")
    p.add_argument("--normal-steps", type=int, default=None,
                   help="env steps per normal job (default: the YAML recipe's, 8 M)")
    p.add_argument("--hardcore-steps", type=int, default=None,
                   help="env steps per hardcore job (default: the YAML recipe's, 100 M)")
    p.add_argument("--transfer-lrs", type=float, nargs="+", default=[1e-4, 3e-5])
    p.add_argument("--transfer-clips", type=float, nargs="+", default=[0.3, 0.4])
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--curriculum", nargs="+", default=[], metavar="OPTION=V:STEPS", type=_stage,
                   help="stages before the full hardcore, for the scratch and the transfer "
                        "phase: env options (obstacle_scale, obstacle_prob; comma-joined) for "
                        "STEPS env steps each, every job continuing its own job of the stage before")
    p.add_argument("--stage-eval-episodes", type=int, default=20,
                   help="episodes evaluating each curriculum stage's jobs on its own courses")
    p.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                   help="wall-clock budget for all phases: each sweep gets an equal share of "
                        "what is left, less --eval-reserve, stops before a segment that would "
                        "end past it and is evaluated as it is")
    p.add_argument("--eval-reserve", type=float, default=60.0, metavar="SECONDS",
                   help="time kept back from --time-limit for each sweep's evaluation")
    p.add_argument("--phases", nargs="+", choices=PHASES, default=list(PHASES),
                   help="which phases to run (transfer reads --out/normal_seed<S>/ of an earlier "
                        "normal phase)")
    p.add_argument("--normal-grid", nargs="+", default=[], metavar="KEY=V1,V2", type=_axis,
                   help="more grid axes for the normal phase (its run dirs are then named "
                        "normal_<key><value>..._seed<S>)")
    p.add_argument("--transfer-from", nargs="+", default=[], metavar="RUN_DIR",
                   help="normal runs to warm-start from, each with every --seeds (default: "
                        "--out/normal_seed<S>/, each with its own seed)")
    p.add_argument("--set", dest="overrides", nargs="+", default=[], metavar="KEY=VALUE",
                   help="TrainConfig fields for every phase, on top of the YAML recipes")
    args = p.parse_args()
    args.normal_grid = dict(args.normal_grid)
    run(args)


if __name__ == "__main__":
    main()

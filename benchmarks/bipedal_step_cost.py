"""The BipedalWalker's physics step at cheaper settings, checked against the default one.

    python benchmarks/bipedal_step_cost.py --settings 4/4/8 2/4/8 1/4/8 --backend mujoco \\
        --runs examples/results/bw_normal_gpu_h200/normal_seed{0,1,2,3,4,5} --episodes 100
A setting is ``substeps/iterations/ls_iterations`` (``4/4/8``: the env's default, 4 x 5 ms steps
per 20 ms env step with Newton 4 / 8 iterations). For each setting, on this machine:
hardcore env steps/s under the heuristic controller at ``--batch`` (compile excluded); the
heuristic's return over ``--episodes`` episodes of each terrain (Gymnasium's own run in
``results/gymnasium_bipedal_reference.json``); and the deterministic return of each trained
policy in ``--runs`` (trained on the default physics; one compiled evaluation for all, reset
seed 1). A cheaper setting is as good as the default for training when the trained policies
score the same on it, within their seed-to-seed spread. The native backend raises
``ls_iterations`` to at least 20 (see ``walkerjax.envs.bipedal_walker``), so vary the solver
iterations on ``--backend jax``. Prints a table and writes ``bipedal_step_cost.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from common import table, write

from walkerjax import evaluation
from walkerjax.bench import physics_rate
from walkerjax.train import load_run
from walkerjax.training import Program

REFERENCE = Path(__file__).resolve().parent / "results" / "gymnasium_bipedal_reference.json"


def physics(setting: str) -> dict:
    substeps, iterations, ls = (int(x) for x in setting.split("/"))
    return {"substeps": substeps, "iterations": iterations, "ls_iterations": ls}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--settings", nargs="+", default=["4/4/8", "2/4/8", "1/4/8"])
    p.add_argument("--backend", default="mujoco")
    p.add_argument("--batch", type=int, default=256, help="envs of the throughput measurement")
    p.add_argument("--steps", type=int, default=200, help="env steps per timed call")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--runs", nargs="*", default=[], help="bipedal_walker run directories")
    args = p.parse_args()
    loaded = [load_run(r) for r in args.runs]
    reference = json.loads(REFERENCE.read_text())["heuristic"]
    results, rows = [], []
    for setting in args.settings:
        opts = physics(setting)
        t = time.perf_counter()
        speed = physics_rate("bipedal_walker_hardcore", args.backend, args.batch, args.steps, **opts)
        heuristic = {}
        for mode, env_name in (("normal", "bipedal_walker"), ("hardcore", "bipedal_walker_hardcore")):
            summary, _ = evaluation.evaluate(env_name, "expert", episodes=args.episodes, seed=0,
                                             env_overrides={"backend": args.backend, **opts})
            heuristic[mode] = {k: summary[k] for k in ("mean_return", "std_return", "fall_rate",
                                                       "finish_rate")}
        policies = []
        if loaded:
            cfg = loaded[0][0].config
            program = Program(cfg.replace(backend=args.backend,
                                          env_overrides={**cfg.env_overrides, **opts}))
            done = program.evaluate([prm for _, prm in loaded], [1] * len(loaded), args.episodes)
            policies = [{"run": r, **{k: s[k] for k in ("mean_return", "std_return", "fall_rate",
                                                        "finish_rate")}}
                        for r, (s, _) in zip(args.runs, done)]
        returns = np.array([q["mean_return"] for q in policies])
        results.append({"setting": setting, **opts, "backend": args.backend, "batch": args.batch,
                        "hardcore_env_steps_per_s": speed["env_steps_per_s"],
                        "compile_s": speed["compile_s"], "heuristic": heuristic,
                        "policies": policies, "wall_s": time.perf_counter() - t})
        rows.append([setting, speed["env_steps_per_s"],
                     *(f"{heuristic[m]['mean_return']:.1f} ± {heuristic[m]['std_return']:.1f} "
                       f"({heuristic[m]['fall_rate']:.0%} falls)" for m in ("normal", "hardcore")),
                     " ".join(f"{r:.0f}" for r in returns),
                     f"{returns.mean():.1f} ± {returns.std(ddof=1):.1f}" if returns.size > 1 else "-"])
        print(rows[-1], flush=True)
    rows.append(["Gymnasium", "-", *(f"{reference[m]['return_mean']:.1f} ± "
                                     f"{reference[m]['return_std']:.1f} "
                                     f"({reference[m]['fall_fraction']:.0%} falls)"
                                     for m in ("normal", "hardcore")), "-", "-"])
    table(f"BipedalWalker physics settings ({args.backend}, {args.episodes} episodes each)",
          ["substeps/iter/ls", "hardcore env steps/s", "heuristic normal", "heuristic hardcore",
           "policies", "policies mean ± std"], rows)
    write("bipedal_step_cost", {"episodes": args.episodes, "runs": args.runs,
                                "settings": results})


if __name__ == "__main__":
    main()

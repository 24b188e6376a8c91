"""Evaluating a sweep's jobs: one compiled program for all jobs against one job at a time.

Loads trained runs of one static configuration (default: the three committed BipedalWalker
normal-terrain seeds), and times :meth:`walkerjax.training.Program.evaluate` of all of them in one
call (one vmapped rollout program) and of one of them alone. Each is called twice: the first call
compiles and runs, the second runs the cached program. One job at a time costs one compile plus
``jobs`` runs of the single program; the table shows that next to the batched cost.

    python benchmarks/eval_jobs.py --backend jax --episodes 100
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
from common import device_tag, table, write

from walkerjax.sweep import EVAL_SEED_OFFSET
from walkerjax.train import load_run
from walkerjax.training import Program

ROOT = Path(__file__).resolve().parents[1]
RUNS = [ROOT / f"examples/results/bw_normal_cpu_native/normal_seed{s}" for s in range(3)]


def timed(program: Program, params: list, seeds: list, episodes: int) -> tuple[float, float, list]:
    """(first call s, second call s, summaries)."""
    times = []
    for _ in range(2):
        t = time.perf_counter()
        out = program.evaluate(params, seeds, episodes)
        times.append(time.perf_counter() - t)
    return times[0], times[1], [s for s, _ in out]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="*", default=[str(r) for r in RUNS])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--backend", default=None, help="physics to evaluate on (default: each run's own)")
    args = p.parse_args()
    loaded = [load_run(r) for r in args.runs]
    configs = [prog.config for prog, _ in loaded]
    if args.backend:
        configs = [c.replace(backend=args.backend) for c in configs]
    if len({c.static_key() for c in configs}) != 1:
        raise SystemExit("the runs must share one static configuration (network, env, backend)")
    program = Program(configs[0])
    params = [prm for _, prm in loaded]
    seeds = [EVAL_SEED_OFFSET + c.seed for c in configs]
    jobs = len(params)
    first_b, second_b, together = timed(program, params, seeds, args.episodes)
    first_1, second_1, alone = timed(program, params[:1], seeds[:1], args.episodes)
    sequential = (first_1 - second_1) + jobs * second_1     # one compile, then a run per job
    # the same episodes; a batched matmul rounds differently, which chaotic gaits amplify
    drift = abs(together[0]["mean_return"] - alone[0]["mean_return"])
    rows = [["all jobs in one program", jobs, first_b - second_b, second_b, first_b],
            ["one job at a time", jobs, first_1 - second_1, jobs * second_1, sequential]]
    table(f"evaluating {jobs} jobs x {args.episodes} episodes of {program.config.env} "
          f"({program.backend} physics) on {device_tag()}",
          ["how", "jobs", "compile_s", "run_s", "total_s"], rows)
    print(f"one program for all jobs: {sequential / first_b:.2f}x faster in total, "
          f"{jobs * second_1 / second_b:.2f}x in run time; job 0's mean return batched vs alone: "
          f"{together[0]['mean_return']:.2f} vs {alone[0]['mean_return']:.2f}", flush=True)
    write(f"{device_tag()}_eval_jobs", {
        "env": program.config.env, "backend": program.backend, "jobs": jobs,
        "episodes": args.episodes, "runs": args.runs,
        "batched": {"first_call_s": first_b, "cached_call_s": second_b},
        "single": {"first_call_s": first_1, "cached_call_s": second_1},
        "sequential_total_s": sequential, "speedup_total": sequential / first_b,
        "speedup_run": jobs * second_1 / second_b,
        "mean_returns": [s["mean_return"] for s in together],
        "job0_mean_return_alone": alone[0]["mean_return"], "job0_return_drift": drift,
        "jax_backend": jax.default_backend()})


if __name__ == "__main__":
    main()

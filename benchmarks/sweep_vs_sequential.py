"""A sweep slice as one compiled vmapped call vs the same jobs one by one.

Default slice: 3 seeds x 2 reward scales x 4 learning rates = 24 PPO jobs on the passive walker.
The sequential baseline is the best case for one-by-one runs: one compiled program, called per job
with that job's hyperparameters (no recompiles).

    python benchmarks/sweep_vs_sequential.py --num-envs 1024 --iterations 20 [--backend warp]
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from common import table, write

import walkerjax as wj
from walkerjax.training import Program

GRID = {"seed": [0, 1, 2], "reward_scale": [0.5, 1.0], "learning_rate": [1e-3, 5e-4, 1e-4, 1e-5]}


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--rollout-length", type=int, default=32)
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--backend", default="jax", choices=("jax", "warp", "mujoco"))
    args = p.parse_args()
    cfg = wj.TrainConfig(env="passive_walker", num_envs=args.num_envs, backend=args.backend,
                         rollout_length=args.rollout_length,
                         total_steps=args.num_envs * args.rollout_length * args.iterations, segments=1)
    t = time.perf_counter()
    res = wj.sweep(cfg, GRID, progress=False)
    sweep_wall = time.perf_counter() - t
    n_jobs = len(res.rows)
    steps_per_job = res.rows[0]["env_steps"]

    # one by one: a single compiled program, run per job
    program = Program(cfg)
    jobs = [c for c in res.configs]
    key, hp = jax.random.PRNGKey(0), cfg.hparams()
    t = time.perf_counter()
    init = jax.jit(program.init).lower(key, hp).compile()
    state, _ = init(key, hp)
    seg = jax.jit(program.run_segment).lower(state, hp).compile()
    seq_compile = time.perf_counter() - t
    finals = []
    t = time.perf_counter()
    for c in jobs:
        k, h = jax.random.PRNGKey(c.seed), c.hparams()
        s, _ = init(k, h)
        s, m = seg(s, h)
        finals.append(float(m["episode_return"][-1]))
    seq_run = time.perf_counter() - t
    diff = float(np.nanmax(np.abs(np.array(finals) - np.array([r["final_return"] for r in res.rows]))))
    total = n_jobs * steps_per_job
    rows = [["vmapped sweep (1 call)", n_jobs, res.compile_seconds, sweep_wall - res.compile_seconds,
             total / (sweep_wall - res.compile_seconds)],
            ["one by one (1 program)", n_jobs, seq_compile, seq_run, total / seq_run]]
    table(f"{n_jobs} jobs x {steps_per_job:,d} env steps, num_envs {args.num_envs}, "
          f"backend {args.backend}",
          ["mode", "jobs", "compile s", "run s", "env steps/s (all jobs)"], rows)
    print(f"speed-up of the vmapped sweep: {seq_run / (sweep_wall - res.compile_seconds):.2f}x; "
          f"max |final_return| difference sweep vs one-by-one: {diff:.2e}")
    write(f"sweep_vs_sequential_{args.backend}", {
        "grid": GRID, "backend": args.backend, "num_envs": args.num_envs, "rollout_length": args.rollout_length,
        "iterations": args.iterations, "jobs": n_jobs, "env_steps_per_job": steps_per_job,
        "sweep": {"compile_s": res.compile_seconds, "run_s": sweep_wall - res.compile_seconds,
                  "env_steps_per_s": total / (sweep_wall - res.compile_seconds)},
        "sequential": {"compile_s": seq_compile, "run_s": seq_run, "env_steps_per_s": total / seq_run},
        "speedup": seq_run / (sweep_wall - res.compile_seconds),
        "max_final_return_diff": diff, "rows": res.rows})


if __name__ == "__main__":
    main()

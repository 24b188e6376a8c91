"""Env throughput: MJX (jax / warp backends, solver settings) and the native-MuJoCo backend
(``--backends mujoco``: C MuJoCo inside the compiled loop, all CPU threads) at several batch
sizes, each env driven by its expert with auto-reset, vs native MuJoCo alone (mujoco.rollout, all
CPU threads, from the model's default state with zero controls) for the passive walker on the same
machine. ``benchmarks/native_backend.py`` compares the native backend in more detail.

    python benchmarks/env_throughput.py --envs passive_walker bipedal_walker_hardcore \
        --batches 256 4096 16384 --steps 200
    python benchmarks/env_throughput.py --backends jax mujoco --solver 4/8     # CPU
Prints a table and writes env_throughput.json (under $OUT or benchmarks/results/), rewritten after
every measurement (``"complete": false`` until the last), so a run cut short keeps its rows.
Env steps are control steps (passive walker: 5 ms = 5 physics steps; BipedalWalker: 20 ms = 4
physics steps).
"""

from __future__ import annotations

import argparse
import os

import jax

from common import table, write

from walkerjax.bench import native_rate, physics_rate


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--envs", nargs="+", default=["passive_walker"])
    p.add_argument("--batches", type=int, nargs="+", default=[256])
    p.add_argument("--steps", type=int, default=200, help="control steps per timed call")
    p.add_argument("--backends", nargs="+", default=["jax"])
    p.add_argument("--solver", nargs="+", default=["4/8", "100/50"],
                   help="iterations/ls_iterations settings to compare")
    args = p.parse_args()
    rows, results = [], []
    dev = jax.devices()[0]

    def save(complete: bool):
        write("env_throughput", {"steps_per_call": args.steps, "complete": complete,
                                 "results": results})
    for env_name in args.envs:
        for batch in args.batches:
            for backend in args.backends:
                for solver in args.solver:
                    it, ls = (int(x) for x in solver.split("/"))
                    try:
                        r = physics_rate(env_name, backend, batch, args.steps, iterations=it,
                                         ls_iterations=ls)
                    except Exception as e:  # noqa: BLE001 - record unavailable backends
                        print(f"{env_name} {backend} {solver} batch {batch}: "
                              f"{type(e).__name__}: {e}"[:300])
                        continue
                    engine = (f"mujoco-in-loop ({os.cpu_count()} threads)" if backend == "mujoco"
                              else f"mjx-{backend}")
                    rows.append([env_name, engine, solver, batch, r["env_steps_per_s"],
                                 r["physics_steps_per_s"], r["compile_s"]])
                    results.append({"env": env_name, "engine": engine, "solver": solver,
                                    "batch": batch, **r,
                                    "device": getattr(dev, "device_kind", dev.platform)})
                    print(rows[-1], flush=True)
                    save(complete=False)
            if env_name == "passive_walker":
                r = native_rate(env_name, batch, min(args.steps, 200))
                rows.append([env_name, f"native-mujoco ({r['threads']} threads)", "4/8", batch,
                             r["env_steps_per_s"], r["physics_steps_per_s"], 0.0])
                results.append({"env": env_name, "engine": "native-mujoco", "solver": "4/8",
                                "batch": batch, **r})
    table("env throughput, expert-driven with auto-reset (median of 3 timed calls)",
          ["env", "engine", "solver", "batch", "env steps/s", "physics steps/s", "compile s"],
          rows)
    save(complete=True)


if __name__ == "__main__":
    main()

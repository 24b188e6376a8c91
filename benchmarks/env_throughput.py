"""Env throughput: MJX (jax / warp backends, solver settings) and the native-MuJoCo backend
(``--backends mujoco``: C MuJoCo inside the compiled loop, all CPU threads) at several batch
sizes, each env driven by its expert with auto-reset, vs native MuJoCo alone (mujoco.rollout, all
CPU threads, from the model's default state with zero controls) for the passive walker on the same
machine. ``benchmarks/native_backend.py`` compares the native backend in more detail.

    python benchmarks/env_throughput.py --envs passive_walker bipedal_walker_hardcore \
        --batches 256 4096 16384 --steps 200
    python benchmarks/env_throughput.py --backends jax mujoco --solver 4/8     # CPU
Prints a table and writes env_throughput.json (under $OUT or benchmarks/results/). Env steps are
control steps (passive walker: 5 ms = 5 physics steps; BipedalWalker: 20 ms = 4 physics steps).
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import numpy as np

from common import compile_and_time, table, write

import walkerjax as wj
from walkerjax.envs import step_batch
from walkerjax.envs.passive_walker import load_model


def mjx_rate(env_name: str, batch: int, steps: int, backend: str, iterations: int,
             ls_iterations: int):
    """(env steps/s, physics steps/s, compile s) of ``batch`` expert-driven envs."""
    extra = {"warp_worlds": batch} if backend == "warp" else {}
    env = wj.make_env(env_name, backend=backend, iterations=iterations,
                      ls_iterations=ls_iterations, **extra)
    expert = jax.vmap(env.unwrapped.expert_action)

    def run(keys):
        s = jax.vmap(env.reset)(keys)
        def body(s, _):
            return step_batch(env, s, expert(s)), None
        s, _ = jax.lax.scan(body, s, None, length=steps)
        return s.obs

    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    _, compile_s, median_s, _ = compile_and_time(run, keys, repeats=3)
    env_steps = batch * steps
    return env_steps / median_s, env_steps * env.unwrapped.n_substeps / median_s, compile_s


def native_rate(batch: int, steps: int):
    import mujoco
    from mujoco import rollout
    m = load_model()
    d = mujoco.MjData(m)
    nthread = os.cpu_count()
    state0 = np.zeros((batch, mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    mujoco.mj_getState(m, d, state0[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state0[:] = state0[0]
    ctrl = np.zeros((batch, steps * 5, m.nu))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    with rollout.Rollout(nthread=nthread) as r:
        r.rollout([m] * batch, datas, state0, ctrl)   # warm-up
        t = time.perf_counter()
        r.rollout([m] * batch, datas, state0, ctrl)
        dt = time.perf_counter() - t
    return batch * steps * 5 / dt, nthread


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
    for env_name in args.envs:
        for batch in args.batches:
            for backend in args.backends:
                for solver in args.solver:
                    it, ls = (int(x) for x in solver.split("/"))
                    try:
                        esps, psps, comp = mjx_rate(env_name, batch, args.steps, backend, it, ls)
                    except Exception as e:  # noqa: BLE001 - record unavailable backends
                        print(f"{env_name} {backend} {solver} batch {batch}: "
                              f"{type(e).__name__}: {e}"[:300])
                        continue
                    engine = (f"mujoco-in-loop ({os.cpu_count()} threads)" if backend == "mujoco"
                              else f"mjx-{backend}")
                    rows.append([env_name, engine, solver, batch, esps, psps, comp])
                    results.append({"env": env_name, "engine": engine, "solver": solver,
                                    "batch": batch, "env_steps_per_s": esps,
                                    "physics_steps_per_s": psps, "compile_s": comp,
                                    "device": getattr(dev, "device_kind", dev.platform)})
                    print(rows[-1], flush=True)
            if env_name == "passive_walker":
                sps, nthread = native_rate(batch, min(args.steps, 200))
                rows.append([env_name, f"native-mujoco ({nthread} threads)", "4/8", batch,
                             sps / 5, sps, 0.0])
                results.append({"env": env_name, "engine": "native-mujoco", "threads": nthread,
                                "solver": "4/8", "batch": batch, "env_steps_per_s": sps / 5,
                                "physics_steps_per_s": sps})
    table("env throughput, expert-driven with auto-reset (median of 3 timed calls)",
          ["env", "engine", "solver", "batch", "env steps/s", "physics steps/s", "compile s"],
          rows)
    write("env_throughput", {"steps_per_call": args.steps, "results": results})


if __name__ == "__main__":
    main()

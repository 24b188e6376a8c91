"""Physics throughput of the passive walker: MJX (jax / warp backends, two solver settings) at
several batch sizes vs native MuJoCo (mujoco.rollout, all CPU threads) on the same machine.

    python benchmarks/env_throughput.py --batches 256 4096 16384 --steps 200
Prints a table and writes env_throughput.json (under $OUT or benchmarks/results/).
Steps are physics steps (1 ms); each control step is 5 of them at the default 200 Hz.
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import numpy as np

from common import compile_and_time, table, write

import walkerjax as wj
from walkerjax.envs.passive_walker import load_model


def mjx_rate(batch: int, steps: int, backend: str, iterations: int, ls_iterations: int):
    env = wj.make_env("passive_walker", backend=backend, iterations=iterations,
                      ls_iterations=ls_iterations)
    expert = jax.vmap(env.unwrapped.expert_action)

    def run(keys):
        s = jax.vmap(env.reset)(keys)
        def body(s, _):
            return jax.vmap(env.step)(s, expert(s)), None
        s, _ = jax.lax.scan(body, s, None, length=steps)
        return s.obs

    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    _, compile_s, median_s, _ = compile_and_time(run, keys, repeats=3)
    physics_steps = batch * steps * env.unwrapped.n_substeps
    return physics_steps / median_s, compile_s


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
    p.add_argument("--batches", type=int, nargs="+", default=[256])
    p.add_argument("--steps", type=int, default=200, help="control steps per timed call")
    p.add_argument("--backends", nargs="+", default=["jax"])
    p.add_argument("--solver", nargs="+", default=["4/8", "100/50"],
                   help="iterations/ls_iterations settings to compare")
    args = p.parse_args()
    rows, results = [], []
    dev = jax.devices()[0]
    for batch in args.batches:
        for backend in args.backends:
            for solver in args.solver:
                it, ls = (int(x) for x in solver.split("/"))
                try:
                    sps, comp = mjx_rate(batch, args.steps, backend, it, ls)
                except Exception as e:  # noqa: BLE001 - record unavailable backends
                    print(f"{backend} {solver} batch {batch}: {type(e).__name__}: {e}"[:300])
                    continue
                rows.append([f"mjx-{backend}", solver, batch, sps, comp])
                results.append({"engine": f"mjx-{backend}", "solver": solver, "batch": batch,
                                "physics_steps_per_s": sps, "compile_s": comp,
                                "device": getattr(dev, "device_kind", dev.platform)})
        sps, nthread = native_rate(batch, min(args.steps, 200))
        rows.append([f"native-mujoco ({nthread} threads)", "4/8", batch, sps, 0.0])
        results.append({"engine": "native-mujoco", "threads": nthread, "solver": "4/8",
                        "batch": batch, "physics_steps_per_s": sps})
    table("passive walker physics throughput (median of 3 timed calls)",
          ["engine", "solver", "batch", "physics steps/s", "compile s"], rows)
    write("env_throughput", {"steps_per_call": args.steps, "results": results})


if __name__ == "__main__":
    main()

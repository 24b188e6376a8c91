"""What carrying a :class:`walkerjax.envs.base.PhysicsState` between control steps saves on MJX-JAX,
against carrying the whole ``mjx.Data`` (as walkerjax did before, and as MuJoCo Warp still does).

Two programs per row, compiled apart from the same config and timed interleaved in one process
(median of ``repeats`` runs), so a slow spell of a shared machine hits both: the env as it is, and
the same env with its whole ``mjx.Data`` carried (``MjxEnv._blank`` unset, the Warp path). Rows:
the env's auto-reset steps under its expert, returning the final env state (what a training
segment carries on), and whole PPO training iterations (:meth:`walkerjax.training.Program.iteration`).
The script checks that one control step of both lands in the same state. Prints a table and writes
``carried_state.json`` under ``$OUT`` (default ``benchmarks/results``).

    python benchmarks/carried_state.py --env passive_walker --batches 512
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
import numpy as np
from common import add_recipe_args, recipe, table, write

from walkerjax.envs import step_batch
from walkerjax.training import Program


def programs(config, whole_data: bool, iterations: int):
    """(physics, training) programs of ``config`` and the state they start from."""
    program = Program(config)
    if whole_data:
        program.env.unwrapped._blank = None
    hp = config.hparams()
    ts, _ = jax.jit(program.init)(jax.random.PRNGKey(config.seed), hp)
    expert = jax.vmap(program.env.unwrapped.expert_action)
    steps = iterations * config.rollout_length

    def physics(ts):
        return jax.lax.scan(lambda s, _: (step_batch(program.env, s, expert(s)), None),
                            ts.env_state, None, length=steps)[0]

    def training(ts):
        return jax.lax.scan(lambda t, _: program.iteration(t, hp), ts, None, length=iterations)
    first = jax.jit(lambda s: step_batch(program.env, s, expert(s)).pipeline_state.qpos)(ts.env_state)
    return {"physics": jax.jit(physics).lower(ts).compile(),
            "training": jax.jit(training).lower(ts).compile()}, ts, first


def measure(config, iterations: int, repeats: int) -> dict:
    compiled, start, first = {}, {}, {}
    for name, whole in (("carried", False), ("whole_data", True)):
        t = time.perf_counter()
        compiled[name], start[name], first[name] = programs(config, whole, iterations)
        print(f"  {name}: compiled in {time.perf_counter() - t:.1f} s", flush=True)
    # the same physics: one control step from the same state lands in the same place (to float
    # rounding: XLA fuses the two programs differently; over many steps a chaotic gait amplifies it)
    np.testing.assert_allclose(np.asarray(first["carried"]), np.asarray(first["whole_data"]),
                               atol=1e-5)
    runs = {(v, k): [] for v in compiled for k in compiled[v]}
    for _ in range(repeats + 1):                 # the first round warms up
        for (v, k), times in runs.items():
            t = time.perf_counter()
            jax.block_until_ready(compiled[v][k](start[v]))
            times.append(time.perf_counter() - t)
    steps = config.num_envs * config.rollout_length * iterations
    out = {}
    for k in ("physics", "training"):
        s = {v: statistics.median(runs[v, k][1:]) for v in ("carried", "whole_data")}
        out[k] = {"carried_env_steps_per_s": steps / s["carried"],
                  "whole_data_env_steps_per_s": steps / s["whole_data"],
                  "speedup": s["whole_data"] / s["carried"],
                  "runs_s": {v: runs[v, k][1:] for v in ("carried", "whole_data")}}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_recipe_args(ap)
    ap.add_argument("--batches", nargs="+", type=int, default=[512])
    ap.add_argument("--iterations", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--name", default="carried_state")
    args = ap.parse_args()
    base = recipe(args)
    rows, results = [], []
    for batch in args.batches:
        cfg = base.replace(backend="jax", num_envs=batch, checkpoint=False)
        r = measure(cfg, args.iterations, args.repeats)
        results.append({"env": args.env, "backend": "jax", "batch": batch, **r})
        for k, v in r.items():
            rows.append([k, batch, v["whole_data_env_steps_per_s"], v["carried_env_steps_per_s"],
                         f"{v['speedup']:.2f}x"])
        table(f"{args.env}, MJX-JAX: env steps/s carrying the whole mjx.Data or a PhysicsState",
              ["program", "batch", "whole mjx.Data", "PhysicsState", "speed-up"], rows)
        write(args.name, {"settings": {"iterations": args.iterations, "repeats": args.repeats,
                                       "recipe": base.to_dict()}, "rows": results})


if __name__ == "__main__":
    main()

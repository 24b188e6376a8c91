"""Why MJX physics costs more under a learner's actions than under the expert: the solver's early exit.

MJX's Newton solver stops once its improvement or gradient falls under ``opt.tolerance``, or at
``opt.iterations``. Vmapped over a batch, its loop runs until the last env of the batch is done, so
one env that needs the cap makes every env pay for it. Four programs per env and batch, compiled
apart and timed interleaved in one process (median of ``repeats`` runs of ``steps`` auto-reset
control steps): the env's expert driving, and noise like an initial policy's samples
(``tanh(0.5 N(0, 1))`` per action), each with the model's tolerance and with tolerance 0 (every
physics step runs all ``opt.iterations``). If the noise row at the model's tolerance equals both
tolerance-0 rows, the extra cost is the solver running to its cap, not the actions themselves.
Prints a table and writes ``solver_iterations.json`` under ``$OUT`` (default ``benchmarks/results``).

    python benchmarks/solver_iterations.py --env passive_walker --batches 512
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
import jax.numpy as jnp
from common import table, write

from walkerjax.envs import make_env, step_batch

ACTIONS = ("expert", "noise")


def program(env_name: str, batch: int, steps: int, actions: str, tolerance: float | None):
    """The jitted ``steps`` control steps of ``batch`` envs under ``actions``, and its argument."""
    env = make_env(env_name, backend="jax")
    u = env.unwrapped
    if tolerance is not None:
        u.mjx_model = u.mjx_model.replace(opt=u.mjx_model.opt.replace(tolerance=tolerance))
    expert = jax.vmap(u.expert_action)

    def act(s, key):
        if actions == "expert":
            return expert(s)
        return jnp.tanh(0.5 * jax.random.normal(key, (batch, u.action_size)))

    def run(s):
        def body(carry, _):
            s, key = carry
            key, k = jax.random.split(key)
            return (step_batch(env, s, act(s, k)), key), None
        return jax.lax.scan(body, (s, jax.random.PRNGKey(1)), None, length=steps)[0][0].obs

    s0 = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), batch))
    return jax.jit(run), s0, float(u.mj_model.opt.tolerance), int(u.mj_model.opt.iterations)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="passive_walker")
    p.add_argument("--batches", type=int, nargs="+", default=[512])
    p.add_argument("--steps", type=int, default=64, help="control steps per timed run")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    rows, results = [], []
    for batch in args.batches:
        progs = {}
        for tol in (None, 0.0):
            for actions in ACTIONS:
                t = time.perf_counter()
                f, s0, model_tol, iterations = program(args.env, batch, args.steps, actions, tol)
                jax.block_until_ready(f(s0))
                progs[(tol, actions)] = (f, s0, [])
                print(f"  {actions}, tolerance {model_tol if tol is None else tol}: compiled and "
                      f"run once in {time.perf_counter() - t:.1f} s", flush=True)
        for _ in range(args.repeats):                 # interleaved: drift hits every program
            for f, s0, times in progs.values():
                t = time.perf_counter()
                jax.block_until_ready(f(s0))
                times.append(time.perf_counter() - t)
        for (tol, actions), (_, _, times) in progs.items():
            rate = batch * args.steps / statistics.median(times)
            tolerance = model_tol if tol is None else tol
            rows.append([args.env, batch, actions, f"{tolerance:g}", f"{iterations}", rate])
            results.append({"env": args.env, "batch": batch, "actions": actions,
                            "tolerance": tolerance, "iterations": iterations,
                            "env_steps_per_s": rate, "run_seconds": times})
    table(f"MJX-JAX physics, {args.steps} auto-reset control steps per run (median of {args.repeats})",
          ["env", "batch", "actions", "tolerance", "iterations", "env steps/s"], rows)
    write("solver_iterations", {"steps": args.steps, "repeats": args.repeats, "rows": results})


if __name__ == "__main__":
    main()

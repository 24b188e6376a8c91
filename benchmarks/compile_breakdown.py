"""Where a training run's compile time goes: tracing and lowering to StableHLO, against XLA's compile.

``walkerjax.train`` compiles two programs ahead of time (``jax.jit(fn).lower(*args).compile()``): the
init program and the training segment. For each, this times the two halves of that call, first
with an empty persistent compilation cache (cold) and then again in the same process after
``jax.clear_caches()`` with the cache the first pass filled (what a second ``walkerjax train``
of the same static configuration pays). The persistent cache skips XLA's compile only: tracing the
Python code (MJX's step, the rollout, the update) and lowering it run every time, so they are the
floor of a cached start. Prints a table and writes ``compile_breakdown.json`` under ``$OUT``
(default ``benchmarks/results``).

    python benchmarks/compile_breakdown.py --env passive_walker --num-envs 256 [--set bc_init=True]
"""

from __future__ import annotations

import argparse
import time

import jax
from common import add_recipe_args, recipe, table, write

from walkerjax.bench import fresh_disk_cache
from walkerjax.training import Program


def halves(fn, *args) -> tuple[float, float, object]:
    """(trace + lower seconds, XLA compile seconds, the compiled program) of ``jax.jit(fn)``."""
    t = time.perf_counter()
    lowered = jax.jit(fn).lower(*args)
    t_lower = time.perf_counter() - t
    t = time.perf_counter()
    compiled = lowered.compile()
    return t_lower, time.perf_counter() - t, compiled


def passes(config) -> list[dict]:
    """Both programs' halves, cold and then from the persistent cache that the cold pass filled."""
    rows = []
    with fresh_disk_cache():
        for cache in ("cold", "cached"):
            jax.clear_caches()
            program = Program(config)                     # a fresh trace, as a new process has
            hp = config.hparams()
            key = jax.random.PRNGKey(config.seed)
            lower_init, compile_init, init = halves(program.init, key, hp, None)
            state, _ = init(key, hp, None)
            lower_seg, compile_seg, _ = halves(program.run_segment, state, hp)
            rows += [{"cache": cache, "program": "init", "trace_lower_s": lower_init,
                      "xla_compile_s": compile_init},
                     {"cache": cache, "program": "segment", "trace_lower_s": lower_seg,
                      "xla_compile_s": compile_seg}]
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_recipe_args(p)
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--backend", default="jax")
    args = p.parse_args()
    config = recipe(args, num_envs=args.num_envs, backend=args.backend)
    rows = passes(config)
    table(f"{args.env}, {args.backend}, {args.num_envs} envs: compile time of the training programs [s]",
          ["cache", "program", "trace + lower", "XLA compile", "total"],
          [[r["cache"], r["program"], f"{r['trace_lower_s']:.1f}", f"{r['xla_compile_s']:.1f}",
            f"{r['trace_lower_s'] + r['xla_compile_s']:.1f}"] for r in rows])
    write("compile_breakdown", {"config": config.to_dict(), "rows": rows})


if __name__ == "__main__":
    main()

"""Training throughput vs physics-only throughput at the same batch, and compile time cold vs
from the persistent compilation cache.

    python benchmarks/train_throughput.py --num-envs 4096 --iterations 20
Prints a table and writes train_throughput.json. "env steps" are control steps (5 physics steps
each at the default 200 Hz); the physics-only figure drives the same env with the FSM expert.
"""

from __future__ import annotations

import argparse
import tempfile

import jax

from common import compile_and_time, table, write

import walkerjax as wj


def physics_only(num_envs: int, steps: int) -> float:
    env = wj.make_env("passive_walker")
    expert = jax.vmap(env.unwrapped.expert_action)

    def run(keys):
        s = jax.vmap(env.reset)(keys)
        s, _ = jax.lax.scan(lambda s, _: (jax.vmap(env.step)(s, expert(s)), None), s, None,
                            length=steps)
        return s.obs

    _, _, median_s, _ = compile_and_time(run, jax.random.split(jax.random.PRNGKey(0), num_envs),
                                         repeats=3)
    return num_envs * steps / median_s


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--num-envs", type=int, nargs="+", default=[4096])
    p.add_argument("--rollout-length", type=int, default=32)
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--arch", default="tiny")
    args = p.parse_args()
    cache = tempfile.mkdtemp(prefix="wj_cache_")
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    rows, results = [], []
    for n in args.num_envs:
        cfg = wj.TrainConfig(env="passive_walker", num_envs=n, rollout_length=args.rollout_length,
                             total_steps=n * args.rollout_length * args.iterations,
                             segments=max(2, args.iterations // 5), arch=args.arch, minibatches=8)
        cold = wj.train(cfg, progress=False)
        warm = wj.train(cfg, progress=False)          # same program: compile hits the disk cache
        phys = physics_only(n, args.rollout_length * 5)
        frac = 1.0 - warm.steps_per_second / phys
        rows.append([n, args.arch, warm.steps_per_second, phys, f"{frac:.0%}",
                     cold.compile_seconds, warm.compile_seconds])
        results.append({"num_envs": n, "arch": args.arch, "rollout_length": args.rollout_length,
                        "train_env_steps_per_s": warm.steps_per_second,
                        "train_env_steps_per_s_cold_run": cold.steps_per_second,
                        "physics_only_env_steps_per_s": phys,
                        "learning_time_fraction": frac,
                        "compile_s_cold": cold.compile_seconds,
                        "compile_s_cached": warm.compile_seconds})
    table("PPO training vs physics-only on the passive walker (env steps = control steps)",
          ["num_envs", "arch", "train steps/s", "physics-only steps/s", "learning share",
           "compile cold s", "compile cached s"], rows)
    write("train_throughput", {"results": results})


if __name__ == "__main__":
    main()

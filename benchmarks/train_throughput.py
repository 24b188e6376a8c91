"""Training throughput vs physics-only throughput at the same batch, and compile time cold vs
from the persistent compilation cache.

    python benchmarks/train_throughput.py --num-envs 4096 --iterations 20
    python benchmarks/train_throughput.py --config examples/bipedal_walker.yaml --seeds 3 \\
        --num-envs 1024 --set epochs=10 minibatches=16 --iterations 8 --no-cached-run
Prints a table and writes train_throughput.json. "env steps" are control steps; the
physics-only figure drives the same env, at the same total batch (envs x seeds), with its expert
controller and the recipe's backend. ``--seeds K`` above 1 trains K seeds vmapped in one program (``walkerjax.sweep``),
and its throughput counts the env steps of all K jobs. ``--config`` and ``--set`` set the recipe
(PPO on the passive walker with 8 minibatches by default).
"""

from __future__ import annotations

import argparse
import tempfile

import jax

from common import table, write

import walkerjax as wj
from walkerjax.bench import physics_rate, train_rate
from walkerjax.config_io import apply_overrides, load_config
from walkerjax.train import clear_compiled


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--config", help="YAML/JSON recipe (default: PPO on the passive walker)")
    p.add_argument("--set", dest="overrides", nargs="*", default=[], metavar="KEY=VALUE")
    p.add_argument("--num-envs", type=int, nargs="+", default=[4096])
    p.add_argument("--rollout-length", type=int, default=32)
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--arch", default=None, help="network preset (default: the recipe's, else tiny)")
    p.add_argument("--seeds", type=int, default=1, help="seeds trained vmapped in one program")
    p.add_argument("--no-cached-run", action="store_true",
                   help="skip the second run that measures compile time from the disk cache")
    args = p.parse_args()
    base = load_config(args.config) if args.config else wj.TrainConfig(
        env="passive_walker", minibatches=8, arch="tiny")
    base = apply_overrides(base, args.overrides)
    if args.arch:
        base = base.replace(arch=args.arch)
    cache = tempfile.mkdtemp(prefix="wj_cache_")
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    rows, results = [], []
    for n in args.num_envs:
        cfg = base.replace(num_envs=n, rollout_length=args.rollout_length, checkpoint=False,
                           total_steps=n * args.rollout_length * args.iterations,
                           segments=max(2, args.iterations // 5))
        first = train_rate(cfg, args.seeds)
        clear_compiled()                     # the second run compiles again, from the disk cache
        again = first if args.no_cached_run else train_rate(cfg, args.seeds)
        cold, compile_cold = first["env_steps_per_s"], first["compile_s"]
        warm = again["env_steps_per_s"]
        compile_cached = float("nan") if args.no_cached_run else again["compile_s"]
        phys = physics_rate(cfg.env, cfg.backend, n * args.seeds, args.rollout_length * 5,
                            **dict(cfg.env_overrides))["env_steps_per_s"]
        frac = 1.0 - warm / phys
        rows.append([cfg.env, cfg.backend, n, args.seeds, cfg.epochs, cfg.minibatches, warm, phys,
                     f"{frac:.0%}", compile_cold, compile_cached])
        results.append({"env": cfg.env, "backend": cfg.backend, "num_envs": n, "seeds": args.seeds,
                        "networks": [list(h) for h in cfg.networks],
                        "rollout_length": args.rollout_length, "epochs": cfg.epochs,
                        "minibatches": cfg.minibatches,
                        "train_env_steps_per_s": warm,
                        "train_env_steps_per_s_cold_run": cold,
                        "physics_only_env_steps_per_s": phys,
                        "learning_time_fraction": frac,
                        "compile_s_cold": compile_cold,
                        "compile_s_cached": compile_cached})
        print(results[-1], flush=True)
        write("train_throughput", {"results": results})     # partial results survive a cut
    table("PPO training vs physics-only (env steps = control steps; all seeds' jobs counted)",
          ["env", "backend", "num_envs", "seeds", "epochs", "minibatches", "train steps/s",
           "physics-only steps/s", "learning share", "compile cold s", "compile cached s"], rows)


if __name__ == "__main__":
    main()

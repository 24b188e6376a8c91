"""A cloned passive-walker policy under its observation normaliser: statistics frozen vs updated.

A BC-seeded policy reads its observations through the running normaliser it was cloned with (the
expert's statistics). If PPO keeps updating those statistics from its own rollouts, the inputs
move under the policy (``freeze_obs_stats=True`` keeps them). Two experiments, native MuJoCo
physics, tiny networks, 64 envs x 32 steps, each final policy evaluated deterministically on
``--episodes`` 10 s episodes:

``drift``   the policy held still (learning rate 1e-9, no imitation term) for 2,048 or 300 k
            steps, the statistics updated (the default) or frozen (``freeze_obs_stats=True``),
            evaluated from reset seed 123;
``finetune`` BC-seeded PPO for ``--steps`` per seed (seeds vmapped), frozen vs updated; ``--set``
            changes the recipe (default: that of docs/results/passive_walker_go1.md, learning rate
            1e-4, gamma 0.999, sigma 0.1);
            seed s evaluated from reset seed 10,000 + s.

    python examples/passive_walker_obs_stats.py drift
    python examples/passive_walker_obs_stats.py finetune --num-envs 256 --set learning_rate=1e-5 gamma=0.99 init_std=0.5
Prints one JSON line per run.
"""

from __future__ import annotations

import argparse
import json
import time

import walkerjax as wj
from walkerjax.config_io import apply_overrides

RECIPE = wj.TrainConfig(env="passive_walker", backend="mujoco", arch="tiny", num_envs=64,
                        rollout_length=32, bc_init=True, beta0=1.0, learning_rate=1e-4,
                        gamma=0.999, init_std=0.1, checkpoint=False)


def drift(args):
    for freeze in (False, True):
        for total in (2048, 300_000):
            cfg = RECIPE.replace(total_steps=total, segments=1, beta0=0.0, learning_rate=1e-9,
                                 freeze_obs_stats=freeze)
            t = time.time()
            run = wj.train(cfg, progress=False)
            summary, _ = run.program.evaluate([run.params], [123], args.episodes)[0]
            print(json.dumps({"experiment": "drift", "freeze_obs_stats": freeze, "steps": total,
                              "distance": round(summary["mean_distance"], 2),
                              "falls": summary["fall_rate"], "wall_s": round(time.time() - t)}),
                  flush=True)


def finetune(args):
    base = apply_overrides(RECIPE.replace(total_steps=args.steps, num_envs=args.num_envs,
                                          segments=4), args.overrides)
    for freeze in (True, False):
        t = time.time()
        res = wj.sweep(base.replace(freeze_obs_stats=freeze), {"seed": args.seeds},
                       keep_params=True, progress=False)
        evals = res.evaluate(episodes=args.episodes)     # reset seed 10,000 + seed
        print(json.dumps({"experiment": "finetune", "freeze_obs_stats": freeze,
                          "steps": args.steps, "num_envs": args.num_envs, "set": args.overrides,
                          "seeds": args.seeds,
                          "distance": [round(e["mean_distance"], 2) for e in evals],
                          "falls": [e["fall_rate"] for e in evals],
                          "wall_s": round(time.time() - t)}), flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("experiment", choices=("drift", "finetune"))
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--steps", type=int, default=1_000_000, help="finetune: env steps per seed")
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--set", dest="overrides", nargs="+", default=[], metavar="KEY=VALUE")
    args = p.parse_args()
    {"drift": drift, "finetune": finetune}[args.experiment](args)


if __name__ == "__main__":
    main()

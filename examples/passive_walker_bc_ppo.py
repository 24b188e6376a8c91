"""Passive walker evidence: behaviour cloning with four losses, then BC-seeded PPO vs scratch PPO.

1. BC on ~1e5 FSM expert steps with MSE, Huber, L1 and combined losses: training / held-out loss
   curves, held-out R^2 per action dimension, and each BC policy's own walking (deterministic,
   10 s episodes).
2. PPO from the BC weights with the decaying imitation term vs PPO from scratch, same budget and
   seeds (vmapped in one compiled call per variant, the BC-seeded call also over the imitation
   weight's decay length): distance per episode vs env steps, env steps to reach distance
   thresholds, and the final policies' walking compared with the FSM expert.

    python examples/passive_walker_bc_ppo.py --total-steps 4000000 --num-envs 256 --beta-decays 0.5 1.0 --skip-bc-losses
Writes bc_ppo.json and bc_ppo_curves.npz under $OUT (default examples/results/); plot them with
examples/plot_results.py.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

import walkerjax as wj
from walkerjax.evaluation import evaluate
from walkerjax.reporting import moving_mean, run_info
from walkerjax.training import Program


def walk(policy, episodes):
    s, _ = evaluate("passive_walker", policy, episodes=episodes, seed=123)
    return {k: s[k] for k in ("mean_distance", "std_distance", "mean_speed", "fall_rate")}


def steps_to(curve_steps, curve_dist, threshold, window=10):
    """First env-step count at which the moving mean of the distance curve reaches ``threshold``."""
    hit = np.nonzero(np.nan_to_num(moving_mean(curve_dist, window), nan=-np.inf) >= threshold)[0]
    return int(curve_steps[hit[0]]) if hit.size else None


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--total-steps", type=int, default=20_000_000)
    p.add_argument("--num-envs", type=int, default=2048)
    p.add_argument("--rollout-length", type=int, default=32)
    p.add_argument("--bc-steps", type=int, default=100_000)
    p.add_argument("--bc-epochs", type=int, default=30)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--minibatches", type=int, default=8)
    p.add_argument("--learning-rate", type=float, default=1e-4)
    p.add_argument("--gamma", type=float, default=0.999,
                   help="0.999 at 200 Hz is a 5 s horizon; 0.99 (0.5 s) does not see a fall coming")
    p.add_argument("--init-std", type=float, default=0.1)
    p.add_argument("--beta0", type=float, default=1.0)
    p.add_argument("--beta-decays", type=float, nargs="+", default=[0.5],
                   help="fractions of training over which beta decays linearly to 0")
    p.add_argument("--thresholds", type=float, nargs="+", default=[8.0, 12.0, 16.0],
                   help="distances [m] for env-steps-to-threshold (on a 10-iteration moving mean)")
    p.add_argument("--skip-bc-losses", action="store_true")
    args = p.parse_args()
    out = Path(os.environ.get("OUT", "examples/results"))
    out.mkdir(parents=True, exist_ok=True)
    report = {"args": vars(args), "run_info": run_info()}
    curves = {}
    expert, _ = evaluate("passive_walker", "expert", episodes=args.eval_episodes, seed=123)
    report["expert"] = {k: expert[k] for k in ("mean_distance", "std_distance", "mean_speed", "fall_rate")}
    print("expert", report["expert"], flush=True)

    base_bc = wj.TrainConfig(env="passive_walker", algo="bc", num_envs=min(args.num_envs, 1024),
                             bc_steps=args.bc_steps, bc_epochs=args.bc_epochs, total_steps=args.num_envs * args.rollout_length)
    if not args.skip_bc_losses:
        report["bc"] = {}
        for loss in ("mse", "huber", "l1", "combined"):
            t = time.perf_counter()
            r = wj.train(base_bc.replace(bc_loss=loss), progress=False)
            m = {k: np.asarray(v) for k, v in r.bc_metrics.items()}
            report["bc"][loss] = {"test_r2": m["bc_test_r2"].tolist(),
                                  "final_train_loss": float(m["bc_train_loss"][-1]),
                                  "final_test_loss": float(m["bc_test_loss"][-1]),
                                  "seconds": time.perf_counter() - t,
                                  "walk": walk(r.policy_fn(), args.eval_episodes)}
            curves[f"bc_{loss}_train_loss"] = m["bc_train_loss"]
            curves[f"bc_{loss}_test_loss"] = m["bc_test_loss"]
            print("bc", loss, report["bc"][loss], flush=True)

    base = wj.TrainConfig(env="passive_walker", algo="ppo", num_envs=args.num_envs,
                          rollout_length=args.rollout_length, total_steps=args.total_steps,
                          minibatches=args.minibatches, learning_rate=args.learning_rate,
                          gamma=args.gamma, init_std=args.init_std, ent_coef=1e-3,
                          bc_steps=args.bc_steps, bc_epochs=args.bc_epochs, segments=10)
    # Scratch and BC-seeded PPO differ only in bc_init and the imitation term; the BC-seeded
    # call vmaps seeds x beta_decay (one compiled program), the scratch call vmaps seeds.
    calls = {"scratch": (base, {"seed": args.seeds}),
             "bc_seeded": (base.replace(bc_init=True, beta0=args.beta0),
                           {"seed": args.seeds, "beta_decay": args.beta_decays})}
    report["ppo"] = {}
    for call, (cfg, grid) in calls.items():
        res = wj.sweep(cfg, grid, keep_params=True)
        program = Program(cfg)
        for row, m, params in zip(res.rows, res.metrics, res.params):
            seed = row["seed"]
            name = call if call == "scratch" else f"bc_seeded_decay{row['beta_decay']:g}"
            steps, dist = m["env_steps"], m["episode_distance"]
            curves[f"{name}_seed{seed}_env_steps"] = steps
            curves[f"{name}_seed{seed}_distance"] = dist
            curves[f"{name}_seed{seed}_return"] = m["episode_return"]
            run = {"seed": seed, "final_distance": float(dist[-1]),
                   "steps_to": {f"{t:g}m": steps_to(steps, dist, t) for t in args.thresholds},
                   "walk": walk(program.policy_fn(params), args.eval_episodes)}
            entry = report["ppo"].setdefault(name, {"runs": [], "compile_s": res.compile_seconds,
                                                    "wall_s": res.wall_seconds,
                                                    "steps_per_s": res.steps_per_second,
                                                    "jobs_in_call": len(res.rows)})
            entry["runs"].append(run)
            print(name, run, flush=True)
        (out / "bc_ppo.json").write_text(json.dumps(report, indent=2, default=float))  # after each call
        np.savez(out / "bc_ppo_curves.npz", **curves)
    (out / "bc_ppo.json").write_text(json.dumps(report, indent=2, default=float))
    np.savez(out / "bc_ppo_curves.npz", **curves)
    print(f"wrote {out / 'bc_ppo.json'} and bc_ppo_curves.npz", flush=True)


if __name__ == "__main__":
    main()

"""Go1 evidence: TRPO with the 1 Hz trot prior + residual policy vs TRPO from scratch, and PPO with
the prior (one config field apart), 3 seeds each, same budget. Seeds are vmapped in one compiled
call per variant (walkerjax.sweep).

Reports learning curves, mean forward speed and fall rate over 50 s deterministic episodes, and
saves the best prior-based policy's evaluation trajectory (qpos for a video, foot contacts for the
gait plot).

    python examples/go1_trpo_prior.py --total-steps 10000000 --num-envs 512
Writes go1.json and go1_curves.npz under $OUT (default examples/results/).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

import walkerjax as wj
from walkerjax.evaluation import evaluate
from walkerjax.reporting import run_info
from walkerjax.training import Program


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--total-steps", type=int, default=10_000_000)
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--rollout-length", type=int, default=50)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--eval-episodes", type=int, default=8)
    p.add_argument("--variants", nargs="+", default=["trpo_prior", "trpo_scratch", "ppo_prior"])
    p.add_argument("--phase-obs", action="store_true", help="append the gait phase (sin, cos) to the observation")
    p.add_argument("--max-kl", type=float, default=0.01)
    args = p.parse_args()
    out = Path(os.environ.get("OUT", "examples/results"))
    out.mkdir(parents=True, exist_ok=True)
    base = wj.TrainConfig(env="go1", algo="trpo", num_envs=args.num_envs,
                          rollout_length=args.rollout_length, total_steps=args.total_steps,
                          policy_hidden=(128, 128), value_hidden=(128, 128),
                          state_dependent_std=False, init_std=0.5, gamma=0.99, gae_lambda=0.97,
                          epochs=5, minibatches=8, learning_rate=3e-4, max_kl=args.max_kl, segments=5)
    env = {"phase_obs": args.phase_obs}
    variants = {
        "trpo_prior": base.replace(env_overrides={**env, "use_prior": True}),
        "trpo_scratch": base.replace(env_overrides={**env, "use_prior": False}),
        "ppo_prior": base.replace(algo="ppo", env_overrides={**env, "use_prior": True}, epochs=4,
                                  minibatches=8, ent_coef=1e-3,
                                  max_kl=wj.TrainConfig.max_kl),   # max_kl is TRPO's alone
    }
    report = {"args": vars(args), "run_info": run_info(), "variants": {}}
    curves, best = {}, None
    for name in args.variants:
        cfg = variants[name]
        res = wj.sweep(cfg, {"seed": args.seeds}, keep_params=True)
        program = Program(cfg)
        runs = []
        for row, m, params in zip(res.rows, res.metrics, res.params):
            seed = row["seed"]
            for k in ("env_steps", "episode_return", "episode_length", "kl", "accepted"):
                if k in m:
                    curves[f"{name}_seed{seed}_{k}"] = m[k]
            policy = program.policy_fn(params)
            summ, traj = evaluate("go1", policy, episodes=args.eval_episodes, seed=100 + seed,
                                  env_overrides=dict(cfg.env_overrides), record_qpos=True)
            ev = {k: summ[k] for k in ("mean_distance", "mean_speed", "fall_rate", "mean_length_s")}
            speeds = np.asarray(traj["forward_velocity"])
            alive = np.asarray(traj["alive"]).astype(bool)
            ev["episode_mean_speeds"] = [float(speeds[alive[:, e], e].mean()) for e in range(speeds.shape[1])]
            runs.append({"seed": seed, "final_return": row["final_return"], "eval": ev})
            print(name, runs[-1], flush=True)
            if name.endswith("prior") and (best is None or abs(ev["mean_speed"] - 0.4) < best[0]):
                best = (abs(ev["mean_speed"] - 0.4), name, seed, traj)
        report["variants"][name] = {"runs": runs, "compile_s": res.compile_seconds,
                                    "wall_s": res.wall_seconds, "steps_per_s": res.steps_per_second}
        (out / "go1.json").write_text(json.dumps(report, indent=2, default=float))   # after each variant
        np.savez(out / "go1_curves.npz", **curves)
    if best is not None:
        _, name, seed, traj = best
        report["best_prior_policy"] = {"variant": name, "seed": seed}
        np.savez(out / "go1_best_traj.npz", qpos0=traj["qpos0"][0], qpos=traj["qpos"][:, 0],
                 foot_contact=traj["foot_contact"][:, 0], alive=traj["alive"][:, 0],
                 forward_velocity=traj["forward_velocity"][:, 0])
    (out / "go1.json").write_text(json.dumps(report, indent=2, default=float))
    np.savez(out / "go1_curves.npz", **curves)
    print(f"wrote {out / 'go1.json'}", flush=True)


if __name__ == "__main__":
    main()

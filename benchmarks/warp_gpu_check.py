"""The Warp backend on a GPU, checked against what the CPU suite checks on Warp's CPU device:

* a ``sweep`` of ``--jobs`` seeds on ``backend="warp"`` (one batch of jobs x envs worlds) gives
  the last job the curves it has when trained alone (``tests/test_warp_backend.py`` at 2 x 8 envs
  on the CPU; here at ``--jobs`` x ``--num-envs``);
* the BipedalWalker under its heuristic tracks the JAX backend (joint positions after 40 steps).

    python benchmarks/warp_gpu_check.py --jobs 4 --num-envs 1024
Prints the differences and writes warp_gpu_check.json (under $OUT or benchmarks/results/).
It sets ``WALKERJAX_WARP_SWEEPS=1`` (walkerjax refuses Warp sweeps on CUDA otherwise: they
crashed there). ``--graph-mode NONE`` (or another ``warp.JaxCallableGraphMode`` name) runs
MuJoCo Warp without its default CUDA-graph capture, to tell whether the capture is what crashes;
run it with ``CUDA_LAUNCH_BLOCKING=1``, one setting per process (the crash ends the process).
"""

from __future__ import annotations

import argparse
import os

import jax
import numpy as np

from common import write

import walkerjax as wj
from walkerjax.bench import expert_qpos
from walkerjax.envs.base import WARP_GRAPH_MODE_VAR
from walkerjax.sweep import WARP_SWEEPS_VAR

CURVES = ("rollout_reward", "value_loss", "policy_loss")


def sweep_vs_alone(jobs: int, num_envs: int, rollout_length: int) -> dict:
    cfg = wj.TrainConfig(env="passive_walker", backend="warp", arch="tiny", num_envs=num_envs,
                         rollout_length=rollout_length, total_steps=3 * num_envs * rollout_length,
                         segments=1, epochs=4, minibatches=8, checkpoint=False)
    swept = wj.sweep(cfg, {"seed": list(range(jobs))}, progress=False)
    alone = wj.train(cfg.replace(seed=jobs - 1), progress=False)
    out = {"jobs": jobs, "num_envs": num_envs, "iterations": 3,
           "sweep_env_steps_per_s": swept.steps_per_second,
           "alone_env_steps_per_s": alone.steps_per_second,
           "sweep_compile_s": swept.compile_seconds, "alone_compile_s": alone.compile_seconds}
    for k in CURVES:
        a, b = np.asarray(swept.metrics[jobs - 1][k]), np.asarray(alone.metrics[k])
        out[f"{k}_max_abs_diff"] = float(np.max(np.abs(a - b)))
        out[f"{k}_alone"] = b.tolist()
    out["jobs_differ"] = not np.allclose(swept.metrics[0]["rollout_reward"],
                                         swept.metrics[jobs - 1]["rollout_reward"])
    return out


def bipedal_tracking(worlds: int, steps: int = 40) -> dict:
    q_jax, q_warp = (expert_qpos("bipedal_walker", b, worlds, steps) for b in ("jax", "warp"))
    diff = np.abs(q_warp - q_jax).max(axis=(1, 2))
    return {"worlds": worlds, "steps": steps, "max_abs_dqpos_after_10": float(diff[9]),
            "max_abs_dqpos_after_40": float(diff[-1])}


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--jobs", type=int, default=4)
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--rollout-length", type=int, default=32)
    p.add_argument("--graph-mode", default="", help="MuJoCo Warp graph mode, e.g. NONE (default: MJX's)")
    p.add_argument("--skip-tracking", action="store_true", help="only the sweep check")
    args = p.parse_args()
    os.environ[WARP_SWEEPS_VAR] = "1"
    os.environ[WARP_GRAPH_MODE_VAR] = args.graph_mode
    dev = jax.devices()[0]
    result = {"device": getattr(dev, "device_kind", dev.platform), "graph_mode": args.graph_mode}
    if not args.skip_tracking:
        result["bipedal_tracking"] = bipedal_tracking(256)
        print(result["bipedal_tracking"], flush=True)
        write("warp_gpu_check", result)
    result["sweep_vs_alone"] = sweep_vs_alone(args.jobs, args.num_envs, args.rollout_length)
    print({k: v for k, v in result["sweep_vs_alone"].items() if not k.endswith("_alone")})
    write("warp_gpu_check", result)


if __name__ == "__main__":
    main()

"""The scratch-curriculum policy (seed 2) on each terrain level's courses: how often an episode
would move its env up (covers half the way to the finish) or down (under a quarter); 50
deterministic episodes per level (reset seeds 20,000 + level), MJX-JAX.

    python examples/results/bw_hardcore_scratch_levels_gpu_h100/levels_eval.py
"""
import json
import numpy as np
from walkerjax import evaluation
from walkerjax.envs import bipedal_walker as bw
from walkerjax.train import load_run
program, params = load_run("examples/results/bw_hardcore_scratch_levels_gpu_h100/best_job")
fn = program.policy_fn(params)
out = {}
for level in range(6):
    prob = level / 9
    summary, traj = evaluation.evaluate_jobs("bipedal_walker_hardcore", [fn], [20000 + level], 50,
                                             {"obstacle_prob": prob})[0]
    done = np.asarray(traj["done"]); x = np.asarray(traj["x_position"])
    ends = [np.nonzero(done[:, e])[0][0] if done[:, e].any() else done.shape[0] - 1 for e in range(done.shape[1])]
    covered = np.array([(x[t, e] - bw.INIT_X) / (bw.FINISH_X - bw.INIT_X) for e, t in enumerate(ends)])
    out[level] = {"obstacle_prob": prob, "up": float((covered >= bw.LEVEL_UP).mean()),
                  "down": float((covered < bw.LEVEL_DOWN).mean()), "mean_return": summary["mean_return"],
                  "fall_rate": summary["fall_rate"], "finish_rate": summary["finish_rate"]}
    print(level, {k: round(v, 2) for k, v in out[level].items()}, flush=True)
json.dump(out, open("examples/results/bw_hardcore_scratch_levels_gpu_h100/levels_eval.json", "w"), indent=1)

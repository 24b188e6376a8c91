"""The 308.3 normal policy on hardcore courses with its lidar statistics changed (no training):
floor: lidar variances floored; blind: lidar inputs held at the normal-terrain mean."""
import dataclasses, json, sys
import numpy as np
from walkerjax.train import load_run
from walkerjax.training import Program
program, params = load_run(sys.argv[1])
cfg = dataclasses.replace(program.config, env="bipedal_walker_hardcore", episode_seconds=None)
LIDAR = slice(14, 24)
def with_var(fn):
    s = params["obs_stats"]
    var = np.asarray(s.var).copy(); var[LIDAR] = fn(var[LIDAR])
    return {**params, "obs_stats": s._replace(var=var.astype(np.asarray(s.var).dtype))}
variants = {"floor_0.02": with_var(lambda v: np.maximum(v, 0.02)), "blind": with_var(lambda v: v * 0 + 1e8)}
seeds = [10000, 10001, 10002]
names = [n for n in variants for _ in seeds]
out = Program(cfg).evaluate([variants[n] for n in names], seeds * len(variants), 100)
res = {}
for n, s, v in zip(names, seeds * len(variants), out):
    res.setdefault(n, []).append({"seed": s, **{k: v[0][k] for k in ("mean_return", "std_return", "fall_rate", "finish_rate", "mean_distance")}})
for n, rows in res.items():
    r = np.array([x["mean_return"] for x in rows])
    print(n, r.round(1), r.mean().round(1), r.std().round(1), [x["fall_rate"] for x in rows], [round(x["mean_distance"], 1) for x in rows], flush=True)
json.dump({"policy": sys.argv[1], "backend": program.backend, "episodes": 100, "variants": res}, open(sys.argv[2], "w"), indent=1)

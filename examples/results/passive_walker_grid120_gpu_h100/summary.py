"""The whole 120-job grid from its three sweeps (tiny, small, medium; deep; deepXL): one table of
all jobs (grid120.csv) and the summary plot (grid120.png: mean ± std of the held-out distance
over the other axes against each axis, walkerjax's sweep plot), and the best configuration.

    python examples/results/passive_walker_grid120_gpu_h100/summary.py
"""

import csv
from pathlib import Path

import numpy as np

from walkerjax.sweep import plot

HERE = Path(__file__).parent
NUMERIC = ("seed", "reward_scale", "learning_rate", "env_steps", "eval_distance", "eval_fall_rate")

rows = []
for part in ("tiny_small_medium", "deep", "deepXL"):
    with open(HERE / part / "sweep.csv") as f:
        rows += [{k: (float(v) if k in NUMERIC else v) for k, v in r.items()} for r in csv.DictReader(f)]
with open(HERE / "grid120.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=["arch", "reward_scale", "learning_rate", "seed", "env_steps",
                                      "eval_distance", "eval_fall_rate"], extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
grid = {k: sorted({r[k] for r in rows}, key=lambda v: (isinstance(v, str), v))
        for k in ("seed", "reward_scale", "learning_rate")}
grid["arch"] = list(dict.fromkeys(r["arch"] for r in rows))
plot(rows, grid, HERE / "grid120.png", metric="eval_distance")

print(f"{len(rows)} jobs; held-out distance {np.mean([r['eval_distance'] for r in rows]):.2f} ± "
      f"{np.std([r['eval_distance'] for r in rows]):.2f} m; falls in "
      f"{np.mean([r['eval_fall_rate'] for r in rows]):.0%} of the episodes")
configs = {}
for r in rows:
    configs.setdefault((r["arch"], r["reward_scale"], r["learning_rate"]), []).append(r["eval_distance"])
best = max(configs, key=lambda k: np.mean(configs[k]))
print(f"best configuration over seeds: arch={best[0]} reward_scale={best[1]:g} learning_rate={best[2]:g}: "
      f"{np.mean(configs[best]):.2f} ± {np.std(configs[best], ddof=1):.2f} m")
print("wrote", HERE / "grid120.csv", HERE / "grid120.png")

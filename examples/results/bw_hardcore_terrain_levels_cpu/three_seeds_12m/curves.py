"""Curves of this sweep from its own files: each job's training return and the mean terrain level
(sweep.log's progress lines, one per segment), and each job's held-out return during training
(sweep.json's best-on-eval evaluations: 10 Gymnasium hardcore courses every 4 segments).

    python examples/results/bw_hardcore_terrain_levels_cpu/three_seeds_12m/curves.py
"""

import json
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

HERE = Path(__file__).parent
LINE = re.compile(r"([\d,]+)/[\d,]+ steps .* level\s+([\d.]+)\s+by job:((?:\s+-?[\d.]+)+)")

rows = [LINE.search(l) for l in (HERE / "sweep.log").read_text().splitlines()]
rows = [(int(m[1].replace(",", "")) / 1e6, float(m[2]), [float(x) for x in m[3].split()])
        for m in rows if m]
steps = [r[0] for r in rows]
evals = json.loads((HERE / "sweep.json").read_text())["evals"]

fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
for j in range(len(rows[0][2])):
    ax[0].plot(steps, [r[2][j] for r in rows], label=f"seed {j}")
    ax[2].plot([e["env_steps"] / 1e6 for e in evals[j]], [e["mean_return"] for e in evals[j]],
               marker="o", label=f"seed {j}")
ax[1].plot(steps, [r[1] for r in rows], color="k")
ax[0].set(title="training return (curriculum courses)", xlabel="env steps per job [M]")
ax[1].set(title="mean terrain level (of 0..9)", xlabel="env steps per job [M]", ylim=(0, 9))
ax[2].axhline(-86.2, color="gray", ls="--", label="normal policy, unchanged")
ax[2].set(title="held-out return, Gymnasium's courses", xlabel="env steps per job [M]")
for a in (ax[0], ax[2]):
    a.legend(fontsize=8)
for a in ax:
    a.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(HERE / "curves.png", dpi=110)
print("wrote", HERE / "curves.png")

"""Each job's training return and the mean terrain level per segment, read from hc.log's
progress lines (hardcore from scratch with env.terrain_levels=10, one H100, 2026-12-25).

    python examples/results/bw_hardcore_scratch_levels_gpu_h100/curves.py
"""

import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

HERE = Path(__file__).parent
PROGRESS = re.compile(r"([\d,]+)/[\d,]+ steps [^\r\n]*_level\s+([\d.]+)\s+by job:((?:\s+-?[\d.]+)+)")

found = list(PROGRESS.finditer((HERE / "hc.log").read_text()))     # progress lines end in \r or \n
million = [int(m[1].replace(",", "")) / 1e6 for m in found]
returns = list(zip(*[[float(x) for x in m[3].split()] for m in found]))

fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.6))
for seed, curve in enumerate(returns):
    left.plot(million, curve, marker=".", label=f"seed {seed}")
right.plot(million, [float(m[2]) for m in found], color="k", marker=".")
left.set(title="training return (each env's curriculum courses)", xlabel="env steps per job [M]")
right.set(title="mean terrain level (of 0..9)", xlabel="env steps per job [M]", ylim=(0, 9))
left.legend(fontsize=8)
for axis in (left, right):
    axis.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(HERE / "curves.png", dpi=110)
print("wrote", HERE / "curves.png")

"""BipedalWalker normal terrain with each action held for 4 of Gymnasium's 20 ms steps, three
stages on one H200 (2026-12-25): training from scratch (seeds 0-2), then two fine-tuning rounds
of each seed's policy. Left: each job's training return against Gymnasium's 20 ms steps per
job, read from the stages' progress lines (stage 2's learning rate 3e-5 jobs dotted). Right:
the mean of 100 held-out deterministic episodes after each stage (sweep.csv).

    python examples/results/bw_normal_ar4_finetune_gpu_h200/curves.py
"""

import csv
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

HERE = Path(__file__).parent
REPEAT = 4
PROGRESS = re.compile(r"([\d,]+)/[\d,]+ steps [^\r\n]*by job:((?:\s+-?[\d.]+)+)")
# stage directory, the seed of each job, whether a job continues into the next stage
STAGES = (("stage1_scratch", (0, 1, 2), (1, 1, 1)),
          ("stage2_finetune", (0, 0, 1, 1, 2, 2), (1, 0, 1, 0, 1, 0)),
          ("stage3_finetune", (0, 1, 2), (1, 1, 1)))

fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.6), gridspec_kw={"width_ratios": (2, 1)})
start = 0.0
for stage, (name, seeds, kept) in enumerate(STAGES):
    found = list(PROGRESS.finditer((HERE / name / "sweep.log").read_text()))
    million = [start + int(m[1].replace(",", "")) * REPEAT / 1e6 for m in found]
    curves = list(zip(*[[float(x) for x in m[2].split()] for m in found]))
    rows = list(csv.DictReader(open(HERE / name / "sweep.csv")))
    for seed, keep, curve, row in zip(seeds, kept, curves, rows, strict=True):
        style = "-" if keep else ":"
        left.plot(million, curve, style, color=f"C{seed}", marker=".",
                  label=f"seed {seed}" if stage == 0 else None)
        if keep:
            right.plot(stage + 1, float(row["eval_return"]), "o", color=f"C{seed}")
    left.axvline(million[-1], color="grey", lw=0.5)
    start = million[-1]
left.set(title="training return per job (stage 2's lr 3e-5 dotted)",
         xlabel="Gymnasium 20 ms steps per job [M]")
right.axhline(300, color="k", lw=0.8, ls="--")
right.set(title="100 held-out episodes after each stage", xticks=(1, 2, 3),
          xticklabels=("scratch", "fine-tune 1", "fine-tune 2"), ylabel="mean return")
left.legend(fontsize=8)
left.grid(alpha=0.3)
right.grid(alpha=0.3)
out = HERE / "curves.png"
fig.savefig(out, dpi=110, bbox_inches="tight")
print("wrote", out)

"""Figures from the experiment scripts' JSON/npz outputs (run where matplotlib is installed).

    python examples/plot_results.py examples/results
Writes bc_losses.png, bc_ppo_curves.png, go1_curves.png, go1_gait.png (foot contacts and speed)
and go1_policy.gif (the first 6 s) when the corresponding inputs exist in the folder.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from walkerjax.reporting import moving_mean


def _mean_std(curves, prefix, key, seeds, window=1):
    """Mean and std over seeds of a per-iteration curve, each seed's first smoothed over ``window``."""
    ys = np.stack([moving_mean(curves[f"{prefix}_seed{s}_{key}"], window) for s in seeds])
    return np.nanmean(ys, 0), np.nanstd(ys, 0)


def bc_ppo(folder: Path) -> None:
    rep = json.loads((folder / "bc_ppo.json").read_text())
    curves = dict(np.load(folder / "bc_ppo_curves.npz"))
    if "bc" in rep:
        fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
        for loss in rep["bc"]:
            ax[0].plot(curves[f"bc_{loss}_train_loss"], label=loss)
            ax[1].plot(curves[f"bc_{loss}_test_loss"], label=loss)
        for a, t in zip(ax, ("training loss", "held-out loss")):
            a.set_xlabel("epoch"); a.set_ylabel(t); a.set_yscale("log"); a.legend(); a.grid(alpha=.3)
        fig.tight_layout(); fig.savefig(folder / "bc_losses.png", dpi=110); plt.close(fig)
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for name, v in rep["ppo"].items():
        seeds = [r["seed"] for r in v["runs"]]
        x = curves[f"{name}_seed{seeds[0]}_env_steps"]
        m, s = _mean_std(curves, name, "distance", seeds, window=20)
        label = name.replace("bc_seeded_decay", "BC-seeded PPO, beta decay ").replace("scratch", "scratch PPO")
        ax.plot(x, m, label=f"{label} ({len(seeds)} seeds)")
        ax.fill_between(x, m - s, m + s, alpha=0.25)
    ax.axhline(rep["expert"]["mean_distance"], color="k", ls="--", label="FSM expert")
    ax.set_xlabel("env steps")
    ax.set_ylabel("distance per episode [m]\n(20-iteration moving mean, ± std over seeds)")
    ax.grid(alpha=.3)
    ax.legend(); fig.tight_layout(); fig.savefig(folder / "bc_ppo_curves.png", dpi=110); plt.close(fig)


GO1_LABELS = {"trpo_prior": "TRPO + prior", "trpo_scratch": "TRPO from scratch",
              "ppo_prior": "PPO + prior"}


def go1(folder: Path) -> None:
    rep = json.loads((folder / "go1.json").read_text())
    curves = dict(np.load(folder / "go1_curves.npz"))
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for name, v in rep["variants"].items():
        seeds = [r["seed"] for r in v["runs"]]
        x = curves[f"{name}_seed{seeds[0]}_env_steps"]
        m, s = _mean_std(curves, name, "episode_return", seeds)
        ax.plot(x, m, label=f"{GO1_LABELS.get(name, name)} ({len(seeds)} seeds)")
        ax.fill_between(x, m - s, m + s, alpha=0.25)
    ax.set_xlabel("env steps"); ax.set_ylabel("episode return"); ax.grid(alpha=.3); ax.legend()
    fig.tight_layout(); fig.savefig(folder / "go1_curves.png", dpi=110); plt.close(fig)
    traj_path = folder / "go1_best_traj.npz"
    if traj_path.exists():
        t = dict(np.load(traj_path))
        n = int(t["alive"].sum())
        dt = 0.05
        contact = t["foot_contact"][:n].astype(bool)
        fig, ax = plt.subplots(2, 1, figsize=(8, 5), gridspec_kw={"height_ratios": [1, 1.2]})
        t_max = min(n, 80)  # first 4 s
        for i, leg in enumerate(["FR", "FL", "RR", "RL"]):
            on = np.nonzero(contact[:t_max, i])[0]
            ax[0].broken_barh([(k * dt, dt) for k in on], (i - 0.4, 0.8),
                              color="tab:red" if leg in ("FR", "RL") else "tab:blue")
        ax[0].set_yticks(range(4), ["FR", "FL", "RR", "RL"]); ax[0].set_xlabel("time [s]")
        ax[0].set_title("foot contact (diagonal pairs FR+RL red, FL+RR blue)")
        v = t["forward_velocity"][:n]
        ax[1].plot(np.arange(n) * dt, v, lw=0.8, label="forward velocity (per 50 ms step)")
        ax[1].plot(np.arange(n) * dt, moving_mean(v, 20), lw=2, label="trailing 1 s mean (one gait cycle)")
        ax[1].axhspan(0.35, 0.45, color="tab:green", alpha=0.2, label="target 0.4 +- 0.05 m/s")
        ax[1].set_xlabel("time [s]"); ax[1].set_ylabel("vx [m/s]"); ax[1].grid(alpha=.3)
        ax[1].legend(fontsize=8, loc="lower right")
        fig.tight_layout(); fig.savefig(folder / "go1_gait.png", dpi=110); plt.close(fig)
        from walkerjax import make_env
        from walkerjax.viz import render_video
        render_video(make_env("go1"), t["qpos"][:min(n, 120)], folder / "go1_policy.gif",
                     fps=20, width=360, height=240, dt=dt)   # the first 6 s


if __name__ == "__main__":
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "examples/results")
    if (folder / "bc_ppo.json").exists():
        bc_ppo(folder)
    if (folder / "go1.json").exists():
        go1(folder)
    print(f"figures written to {folder}")

"""Figures from the experiment scripts' JSON/npz outputs (run where matplotlib is installed).

    python examples/plot_results.py examples/results
Writes bc_losses.png, bc_ppo_curves.png, go1_curves.png, go1_gait.png and go1_policy.gif when the
corresponding inputs exist in the folder.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def _mean_std(curves, prefix, key, seeds):
    ys = np.stack([curves[f"{prefix}_seed{s}_{key}"] for s in seeds])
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
    seeds = rep["args"]["seeds"]
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for name in rep["ppo"]:
        x = curves[f"{name}_seed{seeds[0]}_env_steps"]
        m, s = _mean_std(curves, name, "distance", seeds)
        label = name.replace("bc_seeded_decay", "BC-seeded PPO, beta decay ").replace("scratch", "scratch PPO")
        ax.plot(x, m, label=f"{label} ({len(seeds)} seeds)")
        ax.fill_between(x, m - s, m + s, alpha=0.25)
    ax.axhline(rep["expert"]["mean_distance"], color="k", ls="--", label="FSM expert")
    ax.set_xlabel("env steps"); ax.set_ylabel("distance per episode [m]"); ax.grid(alpha=.3)
    ax.legend(); fig.tight_layout(); fig.savefig(folder / "bc_ppo_curves.png", dpi=110); plt.close(fig)


def go1(folder: Path) -> None:
    rep = json.loads((folder / "go1.json").read_text())
    curves = dict(np.load(folder / "go1_curves.npz"))
    seeds = rep["args"]["seeds"]
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for name in rep["variants"]:
        x = curves[f"{name}_seed{seeds[0]}_env_steps"]
        m, s = _mean_std(curves, name, "episode_return", seeds)
        ax.plot(x, m, label=name.replace("_", " + ").replace("+ scratch", "from scratch"))
        ax.fill_between(x, m - s, m + s, alpha=0.25)
    ax.set_xlabel("env steps"); ax.set_ylabel("episode return"); ax.grid(alpha=.3); ax.legend()
    fig.tight_layout(); fig.savefig(folder / "go1_curves.png", dpi=110); plt.close(fig)
    traj_path = folder / "go1_best_traj.npz"
    if traj_path.exists():
        t = dict(np.load(traj_path))
        n = int(t["alive"].sum())
        dt = 0.05
        contact = t["foot_contact"][:n].astype(bool)
        fig, ax = plt.subplots(figsize=(8, 2.6))
        t_max = min(n, 80)  # first 4 s
        for i, leg in enumerate(["FR", "FL", "RR", "RL"]):
            on = np.nonzero(contact[:t_max, i])[0]
            ax.broken_barh([(k * dt, dt) for k in on], (i - 0.4, 0.8),
                           color="tab:red" if leg in ("FR", "RL") else "tab:blue")
        ax.set_yticks(range(4), ["FR", "FL", "RR", "RL"]); ax.set_xlabel("time [s]")
        ax.set_title("foot contact (diagonal pairs FR+RL red, FL+RR blue)")
        fig.tight_layout(); fig.savefig(folder / "go1_gait.png", dpi=110); plt.close(fig)
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
        from walkerjax import make_env
        from walkerjax.viz import render_video
        qpos = np.concatenate([t["qpos0"][None], t["qpos"][:n]])
        render_video(make_env("go1"), qpos, folder / "go1_policy.gif", dt=dt)


if __name__ == "__main__":
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "examples/results")
    if (folder / "bc_ppo.json").exists():
        bc_ppo(folder)
    if (folder / "go1.json").exists():
        go1(folder)
    print(f"figures written to {folder}")

"""walkerjax's BipedalWalker side by side with Gymnasium's Box2D original.

    python benchmarks/bipedal_fidelity.py --episodes 100
Runs Gymnasium's heuristic controller (walkerjax's JAX port of it) for ``--episodes`` episodes of
both envs, reads Gymnasium's own numbers from ``gymnasium_bipedal_reference.json`` (made by
``gymnasium_bipedal_reference.py``), prints the table and writes ``bipedal_fidelity.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from common import out_dir, table, write

from walkerjax import evaluation

REFERENCE = Path(__file__).resolve().parent / "results" / "gymnasium_bipedal_reference.json"


def heuristic_stats(env_name: str, episodes: int, seed: int) -> dict:
    t = time.perf_counter()
    summary, traj = evaluation.evaluate(env_name, "expert", episodes=episodes, seed=seed,
                                        log=print)
    s = evaluation.episode_stats(traj, summary["dt"])
    ret = s["return"]
    return {"episodes": episodes, "return_mean": float(ret.mean()), "return_std": float(ret.std()),
            "return_median": float(np.median(ret)), "length_mean": float(s["length"].mean()),
            "finish_fraction": summary["finish_rate"], "fall_fraction": summary["fall_rate"],
            "returns": ret.tolist(), "wall_s": time.perf_counter() - t}


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    ref = json.loads(REFERENCE.read_text())["heuristic"]
    rows, results = [], {}
    for mode, env_name in (("normal", "bipedal_walker"), ("hardcore", "bipedal_walker_hardcore")):
        ours = heuristic_stats(env_name, args.episodes, args.seed)
        results[mode] = ours
        g = ref[mode]
        for who, d in (("Gymnasium (Box2D)", g), ("walkerjax (MJX)", ours)):
            rows.append([mode, who, d["episodes"] if "episodes" in d else len(d.get("returns", [])),
                         f"{d['return_mean']:.1f} ± {d['return_std']:.1f}",
                         f"{d['return_median']:.1f}", f"{d['length_mean']:.0f}",
                         f"{d['finish_fraction']:.2f}", f"{d['fall_fraction']:.2f}"])
    table("heuristic controller: walkerjax vs Gymnasium",
          ["mode", "engine", "episodes", "return", "median", "length", "finish", "fall"], rows)
    write("bipedal_fidelity", {"heuristic": results, "gymnasium_reference": str(REFERENCE.name)})
    print(f"results in {out_dir()}")


if __name__ == "__main__":
    main()

"""Where BipedalWalkerHardcore episodes end: which obstacles a policy crosses, falls at or stops before.

    python benchmarks/bipedal_obstacles.py RUN_DIR [RUN_DIR ...] [--episodes 100] [--seed 10000] \\
        [--set obstacle_scale=0.5 ...]

RUN_DIR is a ``walkerjax train`` run directory (or a job directory of ``examples/bipedal_transfer.py``)
of either BipedalWalker env; ``"expert"`` names Gymnasium's heuristic controller, and
``"box2d-expert"`` the same controller on Gymnasium's own Box2D BipedalWalkerHardcore-v3 (reset
seeds ``--seed``.., obstacles read from its terrain polygons; ``--set`` does not apply), the
reference for how often a walker crosses each obstacle kind there. Each policy
walks ``--episodes`` deterministic hardcore episodes (reset seed ``--seed``, the physics backend
it trained on; ``--set`` changes hardcore env options such as ``obstacle_scale`` or
``obstacle_prob``). Per obstacle kind (stump, stairs up, stairs down, pit): how many the policy
crossed, fell at (within 1 m before it or on it) and stopped before (the time limit ended the
episode in front of it); per episode how it ended (finish, fall at an obstacle, fall on open
grass, time limit).
Prints the table and writes ``bipedal_obstacles.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections import Counter

import numpy as np
from common import table, write

from walkerjax import evaluation
from walkerjax.config_io import parse_pairs
from walkerjax.envs import bipedal_terrain as bt
from walkerjax.train import load_run
from walkerjax.training import Program

KINDS = ("stump", "stairs up", "stairs down", "pit")
NEAR = 1.0      # m before an obstacle's first box within which a fall counts as "at" it


def obstacles(lo: np.ndarray, hi: np.ndarray, scale: float) -> list[tuple[str, float, float]]:
    """(kind, x start, x end) of one course's obstacles from its valid boxes, sorted by x: slabs are
    4 steps wide (stairs up or down by the last slab's top against the first's); a stump's height
    is ``scale`` times its width, a pit wall's 4 ``scale`` times (pit walls come in pairs, slabs
    in touching runs)."""
    s = bt.TERRAIN_STEP
    out, j = [], 0
    while j < len(lo):
        w, h = hi[j, 0] - lo[j, 0], hi[j, 1] - lo[j, 1]
        if abs(w - bt.STAIR_WIDTH * s) < 1e-3:
            k = j
            while k + 1 < len(lo) and abs(lo[k + 1, 0] - hi[k, 0]) < 1e-3:
                k += 1
            out.append(("stairs up" if hi[k, 1] > hi[j, 1] else "stairs down", lo[j, 0], hi[k, 0]))
            j = k + 1
        elif abs(h - 4 * scale * w) < 1e-3 * max(1.0, h):
            out.append(("pit", lo[j, 0], hi[j + 1, 0]))
            j += 2
        else:
            out.append(("stump", lo[j, 0], hi[j, 0]))
            j += 1
    return out


def count_end(course: list, x_end: float, fell: bool, finished: bool, per_kind: Counter,
              ends: Counter) -> None:
    """Adds one episode that ended at ``x_end`` on ``course`` (:func:`obstacles`) to the counts."""
    crossed = [o for o in course if o[2] < x_end]
    per_kind.update((kind, "crossed") for kind, *_ in crossed)
    ahead = course[len(crossed)] if len(crossed) < len(course) else None
    if fell:
        if ahead is not None and x_end > ahead[1] - NEAR:
            per_kind[(ahead[0], "fell at")] += 1
            ends["fall at an obstacle"] += 1
        else:
            ends["fall on open grass"] += 1
    elif finished:
        ends["finish"] += 1
    else:
        ends["time limit"] += 1
        if ahead is not None:
            per_kind[(ahead[0], "stopped before")] += 1


def episode_ends(traj: dict, scale: float) -> tuple[Counter, Counter]:
    """(per (kind, outcome) counts, per episode-end counts) of an evaluation trajectory."""
    per_kind, ends = Counter(), Counter()
    done, x, fell = traj["done"], traj["x_position"], traj["fell"]   # done includes time-outs
    terrain = traj["terrain"]
    for e in range(done.shape[1]):
        hit = np.nonzero(done[:, e])[0]
        end = hit[0] if len(hit) else done.shape[0] - 1
        n = int(terrain.box_count[e])
        course = obstacles(terrain.box_lo[e, :n], terrain.box_hi[e, :n], scale)
        count_end(course, float(x[end, e]), fell[end, e] > 0, traj["finished"][end, e] > 0,
                  per_kind, ends)
    return per_kind, ends


def box2d_heuristic(episodes: int, seed: int) -> tuple[dict, Counter, Counter]:
    """Gymnasium's heuristic controller on Gymnasium's own BipedalWalkerHardcore-v3 (Box2D, reset
    seeds ``seed``..), its courses' obstacles read from the terrain polygons: (return summary,
    per (kind, outcome) counts, per episode-end counts), as :func:`episode_ends` counts them."""
    import gymnasium as gym
    from gymnasium.envs.box2d import bipedal_walker as bw
    env = gym.make("BipedalWalkerHardcore-v3")
    finish_x = (bw.TERRAIN_LENGTH - bw.TERRAIN_GRASS) * bw.TERRAIN_STEP
    per_kind, ends, returns = Counter(), Counter(), []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        polygons = [np.array(b.fixtures[0].shape.vertices) for b in env.unwrapped.terrain
                    if isinstance(b.fixtures[0].shape, bw.polygonShape)]
        boxes = sorted(((v.min(0), v.max(0)) for v in polygons), key=lambda box: tuple(box[0]))
        course = obstacles(np.array([lo for lo, _ in boxes]).reshape(-1, 2),
                           np.array([hi for _, hi in boxes]).reshape(-1, 2), 1.0)
        act, ret = bw.BipedalWalkerHeuristics().step_heuristic, 0.0
        while True:
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            ret += float(reward)
            if terminated or truncated:
                break
        x_end = float(env.unwrapped.hull.position.x)
        count_end(course, x_end, terminated and reward == -100, x_end > finish_x, per_kind, ends)
        returns.append(ret)
    env.close()
    return {"mean_return": float(np.mean(returns)), "std_return": float(np.std(returns))}, per_kind, ends


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policies", nargs="+", metavar="RUN_DIR")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--set", dest="options", nargs="+", default=[], metavar="OPTION=VALUE",
                   help="hardcore env options for the evaluation (obstacle_scale, obstacle_prob)")
    args = p.parse_args()
    # Gymnasium's hardcore unless --set says otherwise (a curriculum run's own easier courses are
    # replaced too)
    options = {"obstacle_prob": 1.0, "obstacle_scale": 1.0, **parse_pairs(args.options)}
    scale = float(options.get("obstacle_scale", 1.0))
    results, rows = {}, []
    for name in args.policies:
        if name == "box2d-expert":
            summary, per_kind, ends = box2d_heuristic(args.episodes, args.seed)
        elif name == "expert":
            summary, traj = evaluation.evaluate("bipedal_walker_hardcore", "expert", args.episodes,
                                                args.seed, env_overrides=options)
            per_kind, ends = episode_ends(traj, scale)
        else:
            program, params = load_run(name)
            cfg = program.config
            cfg = dataclasses.replace(cfg, env="bipedal_walker_hardcore", episode_seconds=None,
                                      env_overrides={**cfg.env_overrides, **options})
            summary, traj = Program(cfg).evaluate([params], [args.seed], args.episodes)[0]
            per_kind, ends = episode_ends(traj, scale)
        kinds = {kind: {o: per_kind[(kind, o)] for o in ("crossed", "fell at", "stopped before")}
                 for kind in KINDS}
        results[name] = {"options": options, "episodes": args.episodes, "seed": args.seed,
                         "mean_return": summary["mean_return"], "std_return": summary["std_return"],
                         "obstacles": kinds, "ends": dict(ends)}
        for kind, c in kinds.items():
            met = sum(c.values())
            rate = f"{c['crossed'] / met:.0%}" if met else "-"
            rows.append([name, kind, c["crossed"], c["fell at"], c["stopped before"], rate])
        rows.append([name, "episodes end", ", ".join(f"{k} {v}" for k, v in sorted(ends.items())),
                     "", "", f"return {summary['mean_return']:.1f} ± {summary['std_return']:.1f}"])
    table(f"hardcore obstacles, {args.episodes} episodes per policy, {options}",
          ["policy", "obstacle", "crossed", "fell at", "stopped before", "crossed of met"], rows)
    write("bipedal_obstacles", results)


if __name__ == "__main__":
    main()

"""Gymnasium's side of the walkerjax-vs-Gymnasium BipedalWalker fidelity table (Box2D, CPU).

    python benchmarks/gymnasium_bipedal_reference.py [--episodes 100] [--terrain-seeds 500]

It measures the following for BipedalWalker-v3 (normal) and BipedalWalkerHardcore-v3:
- the return of Gymnasium's ``BipedalWalkerHeuristics``, one fresh controller per episode, seeds
  0..N-1. The first obs comes from ``reset(seed)`` and ``a_t = heuristic(obs_t)``. We record the
  episode length and the outcome: reaching the finish (hull x > (TERRAIN_LENGTH - TERRAIN_GRASS) *
  TERRAIN_STEP), a fall (reward -100: hull contact or x < 0), or the time limit;
- terrain statistics per reset seed: obstacle polygons by kind, and the range of terrain_y;
- the state right after ``reset(seed=0)`` (normal mode), then a 60-step zero-action trace;
- motor saturation: from ``reset(seed=0)``, a = +-1 and +-0.3 on one joint (the others 0) for 30
  steps, with the joint speed and angle recorded at every step;
- Box2D env steps/s of the unwrapped env in this single Python thread, under uniform random actions,
  counting the step calls only and then the step and reset calls together.
It prints the tables and writes gymnasium_bipedal_reference.json (under $OUT or benchmarks/results/).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from importlib.metadata import version

import gymnasium as gym
import numpy as np
from gymnasium.envs.box2d import bipedal_walker as bw

from common import table, write

MODES = {"normal": "BipedalWalker-v3", "hardcore": "BipedalWalkerHardcore-v3"}
FINISH_X = (bw.TERRAIN_LENGTH - bw.TERRAIN_GRASS) * bw.TERRAIN_STEP
JOINTS = ("hip0", "knee0", "hip1", "knee1")
MOTOR_SPEED = (bw.SPEED_HIP, bw.SPEED_KNEE, bw.SPEED_HIP, bw.SPEED_KNEE)


def episode(env: gym.Env, seed: int, act) -> dict:
    """One episode of ``act(obs) -> action`` from ``reset(seed)``: return, length, how it ended."""
    obs, _ = env.reset(seed=seed)
    ret, length = 0.0, 0
    while True:
        obs, reward, terminated, truncated, _ = env.step(act(obs))
        ret, length = ret + float(reward), length + 1
        if terminated or truncated:
            x = float(env.unwrapped.hull.position.x)
            return {"return": ret, "length": length, "final_x": x, "finished": x > FINISH_X,
                    "fell": terminated and reward == -100, "truncated": truncated}


def heuristic_returns(env_id: str, episodes: int) -> dict:
    return episode_returns(env_id, episodes, lambda: bw.BipedalWalkerHeuristics().step_heuristic,
                           "heuristic")


def episode_returns(env_id: str, episodes: int, make_act, name: str) -> dict:
    """Return statistics of ``episodes`` episodes (reset seeds 0..N-1), each acted by a fresh
    ``make_act()`` (an ``obs -> action`` function), with per-episode rows."""
    env = gym.make(env_id)
    rows = []
    for seed in range(episodes):
        rows.append(episode(env, seed, make_act()))
        if (seed + 1) % 10 == 0:
            r = [e["return"] for e in rows]
            print(f"  {env_id} {name}: {seed + 1}/{episodes} episodes, mean return {np.mean(r):.1f}", flush=True)
    env.close()
    ret, length = np.array([e["return"] for e in rows]), np.array([e["length"] for e in rows])
    return {
        "seeds": f"0..{episodes - 1}", "episodes": episodes,
        "return_mean": float(ret.mean()), "return_std": float(ret.std()), "return_median": float(np.median(ret)),
        "return_min": float(ret.min()), "return_max": float(ret.max()),
        "length_mean": float(length.mean()),
        "finish_fraction": float(np.mean([e["finished"] for e in rows])),
        "fall_fraction": float(np.mean([e["fell"] for e in rows])),
        "timeout_fraction": float(np.mean([e["truncated"] for e in rows])),
        "per_episode": rows,
    }


def obstacle_kinds(terrain: list) -> dict:
    """Obstacle polygons by kind from their size in TERRAIN_STEPs: stump c x c, pit wall 1 x 4, stair slab 4 x 1."""
    slabs, kinds = [], {"stumps": 0, "pit_walls": 0, "stair_slabs": 0}
    for body in terrain:
        shape = body.fixtures[0].shape
        if not isinstance(shape, bw.polygonShape):
            continue
        xs, ys = np.array(shape.vertices).T
        w, h = round((xs.max() - xs.min()) / bw.TERRAIN_STEP), round((ys.max() - ys.min()) / bw.TERRAIN_STEP)
        kind = {(1, 4): "pit_walls", (4, 1): "stair_slabs"}.get((w, h), "stumps" if w == h else None)
        assert kind is not None, f"unexpected obstacle polygon {w} x {h} steps"
        kinds[kind] += 1
        if kind == "stair_slabs":
            slabs.append((xs.min(), xs.max()))
    rights = [r for _, r in slabs]
    kinds["stair_flights"] = sum(not np.isclose(left, rights).any() for left, _ in slabs)
    kinds["pits"] = kinds["pit_walls"] // 2
    kinds["polygons"] = kinds["stumps"] + kinds["pit_walls"] + kinds["stair_slabs"]
    return kinds


def terrain_stats(hardcore: bool, seeds: int) -> dict:
    env = bw.BipedalWalker(hardcore=hardcore)
    per = []
    for seed in range(seeds):
        env.reset(seed=seed)
        ty = np.array(env.terrain_y)
        per.append(dict(obstacle_kinds(env.terrain), y_min=float(ty.min()), y_max=float(ty.max()),
                        edges=sum(isinstance(b.fixtures[0].shape, bw.edgeShape) for b in env.terrain)))
    env.close()
    out = {"seeds": f"0..{seeds - 1}", "edges_per_episode": sorted({p["edges"] for p in per})}
    for key in ("polygons", "stumps", "pits", "stair_flights", "stair_slabs"):
        v = np.array([p[key] for p in per])
        out[key] = {"mean": float(v.mean()), "min": int(v.min()), "max": int(v.max())}
    y_min, y_max = np.array([p["y_min"] for p in per]), np.array([p["y_max"] for p in per])
    out["terrain_y"] = {"min": float(y_min.min()), "max": float(y_max.max()),
                        "episode_min_mean": float(y_min.mean()), "episode_max_mean": float(y_max.mean()),
                        "episode_span_mean": float((y_max - y_min).mean())}
    return out


def snapshot(env: bw.BipedalWalker) -> dict:
    """The walker's Box2D state: bodies, joints and foot contact flags."""
    hull = env.hull
    return {
        "hull_position": list(hull.position), "hull_angle": hull.angle,
        "hull_linear_velocity": list(hull.linearVelocity), "hull_angular_velocity": hull.angularVelocity,
        "leg_positions": [list(leg.position) for leg in env.legs],   # upper0, lower0, upper1, lower1
        "leg_angles": [leg.angle for leg in env.legs],
        "joint_angles": [j.angle for j in env.joints],                # hip0, knee0, hip1, knee1
        "joint_speeds": [j.speed for j in env.joints],
        "contacts": [bool(env.legs[1].ground_contact), bool(env.legs[3].ground_contact)],
        "game_over": bool(env.game_over),
    }


def reset_and_slump(steps: int = 60) -> dict:
    """The state after reset(seed=0) (normal) and then ``steps`` zero-action steps."""
    env = bw.BipedalWalker()
    obs, _ = env.reset(seed=0)
    out = {"after_reset": dict(snapshot(env), obs=obs.tolist()), "zero_action_trace": []}
    for t in range(1, steps + 1):
        env.step(np.zeros(4))
        s = snapshot(env)
        out["zero_action_trace"].append({"step": t, "hull_angle": s["hull_angle"], "hull_position": s["hull_position"],
                                         "joint_angles": s["joint_angles"], "contacts": s["contacts"]})
    env.close()
    return out


def saturation(steps: int = 30, levels=(1.0, -1.0, 0.3, -0.3)) -> list[dict]:
    """Joint speed under a constant action on one joint from reset(seed=0), the others at 0."""
    env = bw.BipedalWalker()
    rows = []
    for j, name in enumerate(JOINTS):
        for a in levels:
            env.reset(seed=0)
            action = np.zeros(4)
            action[j] = a
            speed, angle = [], []
            for _ in range(steps):
                env.step(action)
                speed.append(env.joints[j].speed)
                angle.append(env.joints[j].angle)
            signed = np.sign(a) * np.array(speed)
            reached = np.flatnonzero(signed >= 0.95 * MOTOR_SPEED[j])
            rows.append({"joint": name, "action": a, "motor_speed": MOTOR_SPEED[j] * float(np.sign(a)),
                         "peak_speed": float(np.sign(a) * signed.max()),
                         "first_step_at_95pct": int(reached[0]) + 1 if reached.size else None,
                         "final_angle": angle[-1], "speed": speed, "angle": angle})
    env.close()
    return rows


def throughput(hardcore: bool, steps: int, repeats: int = 3) -> dict:
    """Env steps/s of the unwrapped env under uniform random actions, resetting on termination or time limit."""
    limit = 2000 if hardcore else 1600
    env = bw.BipedalWalker(hardcore=hardcore)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 4))
    runs = []
    for _ in range(repeats):
        env.reset(seed=0)
        t_step = t_reset = 0.0
        resets, episode_len = 0, 0
        for a in actions:
            t = time.perf_counter()
            _, _, terminated, _, _ = env.step(a)
            t_step += time.perf_counter() - t
            episode_len += 1
            if terminated or episode_len == limit:
                t = time.perf_counter()
                env.reset(seed=resets + 1)
                t_reset += time.perf_counter() - t
                resets, episode_len = resets + 1, 0
        runs.append({"step_only": steps / t_step, "with_resets": steps / (t_step + t_reset),
                     "resets": resets, "reset_ms": 1e3 * t_reset / max(resets, 1)})
    env.close()
    med = {k: statistics.median(r[k] for r in runs) for k in ("step_only", "with_resets", "reset_ms")}
    return dict(med, steps=steps, repeats=repeats, resets_per_run=runs[0]["resets"], runs=runs)


def hardware() -> dict:
    cpuinfo = open("/proc/cpuinfo").read().splitlines() if os.path.exists("/proc/cpuinfo") else []
    field = lambda k: next((ln.split(":", 1)[1].strip() for ln in cpuinfo if ln.startswith(k)), None)  # noqa: E731
    return {"platform": platform.platform(), "machine": platform.machine(), "cpu_model": field("model name"),
            "cpu_mhz": field("cpu MHz"), "cpu_count": os.cpu_count(), "loadavg_at_start": os.getloadavg(),
            "python": platform.python_version(),
            "versions": {p: version(p) for p in ("gymnasium", "box2d", "numpy", "mujoco", "jax")}}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--terrain-seeds", type=int, default=500)
    p.add_argument("--throughput-steps", type=int, default=20000)
    args = p.parse_args()
    hw = hardware()
    t0 = time.perf_counter()

    print("heuristic returns ...", flush=True)
    returns = {mode: heuristic_returns(env_id, args.episodes) for mode, env_id in MODES.items()}
    table("Gymnasium heuristic (a_t = heuristic(obs_t), fresh controller per episode)",
          ["mode", "episodes", "return mean", "std", "median", "mean length", "finish", "fall", "timeout"],
          [[m, r["episodes"], r["return_mean"], r["return_std"], r["return_median"], r["length_mean"],
            r["finish_fraction"], r["fall_fraction"], r["timeout_fraction"]] for m, r in returns.items()])

    print(f"\nterrain over {args.terrain_seeds} seeds ...", flush=True)
    terrain = {mode: terrain_stats(mode == "hardcore", args.terrain_seeds) for mode in MODES}
    table("Terrain per episode (mean / min / max)", ["mode", "polygons", "stumps", "pits", "stair flights",
                                                     "terrain_y min", "terrain_y max"],
          [[m, *(f"{t[k]['mean']:.2f} / {t[k]['min']} / {t[k]['max']}" for k in ("polygons", "stumps", "pits",
                                                                                    "stair_flights")),
            t["terrain_y"]["min"], t["terrain_y"]["max"]] for m, t in terrain.items()])

    print("\nreset state and zero-action trace ...", flush=True)
    reset = reset_and_slump()
    s = reset["after_reset"]
    print(f"after reset(seed=0): hull {np.round(s['hull_position'], 4).tolist()} angle {s['hull_angle']:.4f} "
          f"v {np.round(s['hull_linear_velocity'], 4).tolist()} joints {np.round(s['joint_angles'], 4).tolist()} "
          f"contacts {s['contacts']}")
    table("Zero-action trace (every 10th step)", ["step", "hull angle", *JOINTS],
          [[r["step"], f"{r['hull_angle']:.4f}", *(f"{q:.4f}" for q in r["joint_angles"])]
           for r in reset["zero_action_trace"] if r["step"] % 10 == 0])

    print("\nmotor saturation ...", flush=True)
    sat = saturation()
    table("Motor saturation from reset(seed=0), 30 steps", ["joint", "action", "motor speed", "peak speed",
                                                             "step at 95%", "final angle"],
          [[r["joint"], r["action"], r["motor_speed"], f"{r['peak_speed']:.3f}", r["first_step_at_95pct"] or "-",
            f"{r['final_angle']:.3f}"] for r in sat])

    print("\nBox2D throughput ...", flush=True)
    rate = {mode: throughput(mode == "hardcore", args.throughput_steps) for mode in MODES}
    table(f"Box2D env steps/s, one Python thread ({hw['cpu_model']}, {hw['cpu_count']} cpus)",
          ["mode", "step only", "with resets", "resets", "ms per reset"],
          [[m, r["step_only"], r["with_resets"], r["resets_per_run"], f"{r['reset_ms']:.2f}"] for m, r in rate.items()])

    write("gymnasium_bipedal_reference", {
        "convention": "obs_0 = reset(seed); a_t = BipedalWalkerHeuristics().step_heuristic(obs_t); std is ddof=0",
        "finish_x": FINISH_X, "heuristic": returns, "terrain": terrain, "reset_seed0": reset,
        "motor_saturation": sat, "throughput": rate,
        "hardware": dict(hw, loadavg_at_end=os.getloadavg()), "wall_s": time.perf_counter() - t0,
    })


if __name__ == "__main__":
    main()

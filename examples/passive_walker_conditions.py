"""The passive walker's FSM expert and trained policies on a grid of held-out conditions.

Each condition is a set of env options (a ramp steeper or shallower than the nominal 0.2 rad,
slippery ground, a lighter or heavier torso, pushes, a wider reset); every policy walks
``--episodes`` deterministic 10 s episodes of each (reset seed ``--seed``), and the script writes
``conditions.json`` (per policy, run and condition: mean +- std distance, fall rate; per policy
and condition the mean +- std over its runs, e.g. training seeds), prints the table and draws
``conditions.png`` (distance and falls per condition, error bars over the runs).

    # policies from `walkerjax train` run directories (their best_params when they have them);
    # several comma-separated runs per name (seeds) are summarised over the runs
    python examples/passive_walker_conditions.py --out runs/conditions \\
        --runs nominal=runs/nominal_s0,runs/nominal_s1 randomized=runs/randomized_s0,runs/randomized_s1

Train a policy under randomisation with the main job's recipe plus per-episode conditions
(MJX backend: the per-episode model needs it):

    walkerjax train passive_walker --config examples/quickstart.yaml --seed 0 --out runs/dr_quickstart_s0 \\
        --set backend=jax env.ramp_jitter=0.04 env.friction_jitter=0.5 env.torso_mass_jitter=0.3 \\
              env.push_speed=0.3 env.push_interval=2.0 env.reset_noise=0.04

and with the imitation term decaying to 0 at half of training (``dr_decay`` in
``docs/results/passive_walker_go1.md``, the most robust): the same plus ``total_steps=1000000 beta_decay=0.5 learning_rate=1e-4
eval_episodes=32``. The nominal policies are the main job (``--config examples/quickstart.yaml
--seed N``).

The conditions are evaluated on native MuJoCo (``backend="mujoco"``, fixed values build the model
itself), which compiles in seconds on a CPU.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from walkerjax import evaluation
from walkerjax.train import load_run

# name -> env options; the training randomisation above covers ramp 0.16-0.24, friction 0.5-1.5,
# torso mass 0.7-1.3, pushes up to 0.3 m/s and reset noise 0.04, so most of these lie outside it.
CONDITIONS = {
    "nominal": {},
    "ramp 0.15": {"ramp_angle": 0.15},
    "ramp 0.25": {"ramp_angle": 0.25},
    "friction 0.6": {"friction_scale": 0.6},
    "friction 0.3": {"friction_scale": 0.3},
    "torso mass x0.7": {"torso_mass_scale": 0.7},
    "torso mass x1.4": {"torso_mass_scale": 1.4},
    "pushes 0.5 m/s, 1/s": {"push_speed": 0.5, "push_interval": 1.0},
    "reset noise 0.06": {"reset_noise": 0.06},
}


def policies(runs: list[str]) -> dict:
    """``{"fsm": ["expert"]}`` plus ``name=RUN_DIR[,RUN_DIR...]``: name -> one policy per run
    (its best_params when the run kept them)."""
    out = {"fsm": ["expert"]}
    for spec in runs:
        name, _, dirs = spec.partition("=")
        if not dirs:
            raise SystemExit(f"--runs takes name=RUN_DIR[,RUN_DIR...], got {spec!r}")
        out[name] = []
        for run in dirs.split(","):
            which = "best_params" if (Path(run) / "best_params").exists() else "params"
            program, params = load_run(run, which)
            out[name].append(program.policy_fn(params))
    return out


def evaluate_grid(pols: dict, episodes: int, seed: int, log=print) -> tuple[dict, dict]:
    """(per name, condition and run: the evaluation; per name and condition: mean +- std over
    the runs of their mean distance and fall rate)."""
    runs, summary = {}, {}
    for cond, options in CONDITIONS.items():
        for name, policy_list in pols.items():
            per_run = []
            for policy in policy_list:
                s, _ = evaluation.evaluate("passive_walker", policy, episodes=episodes, seed=seed,
                                           env_overrides={**options, "backend": "mujoco"})
                per_run.append({k: float(s[k]) for k in ("mean_distance", "std_distance",
                                                         "fall_rate")})
            runs.setdefault(name, {})[cond] = per_run
            d = np.array([r["mean_distance"] for r in per_run])
            f = 100 * np.array([r["fall_rate"] for r in per_run])
            summary.setdefault(name, {})[cond] = {
                "distance": float(d.mean()), "distance_std": float(d.std()),
                "falls_percent": float(f.mean()), "falls_percent_std": float(f.std()),
                "runs": len(per_run)}
            log(f"{cond:22s} {name:10s} distance {d.mean():6.2f} +- {d.std():5.2f} m  falls "
                f"{f.mean():5.1f} +- {f.std():4.1f} %  ({len(per_run)} runs: "
                f"{', '.join(f'{x:.0f}' for x in f)} %)")
    return runs, summary


def plot(summary: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    conds = list(CONDITIONS)
    names = list(summary)
    x = np.arange(len(conds))
    w = 0.8 / len(names)
    fig, (ax_d, ax_f) = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    for k, name in enumerate(names):
        row = [summary[name][c] for c in conds]
        at = x + (k - (len(names) - 1) / 2) * w
        ax_d.bar(at, [r["distance"] for r in row], w, yerr=[r["distance_std"] for r in row],
                 label=name, capsize=2)
        ax_f.bar(at, [r["falls_percent"] for r in row], w,
                 yerr=[r["falls_percent_std"] for r in row], label=name, capsize=2)
    ax_d.set_ylabel("distance in 10 s [m]")
    ax_f.set_ylabel("falls [%]")
    ax_f.set_xticks(x, conds, rotation=25, ha="right")
    ax_d.legend()
    ax_d.set_title("passive walker: FSM expert and trained policies under held-out conditions "
                   "(error bars: std over runs)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", nargs="*", default=[], help="name=RUN_DIR policies besides the FSM")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=1, help="reset seed of the evaluation episodes")
    p.add_argument("--out", default="runs/conditions")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs, summary = evaluate_grid(policies(args.runs), args.episodes, args.seed)
    (out / "conditions.json").write_text(json.dumps(
        {"conditions": CONDITIONS, "episodes": args.episodes, "seed": args.seed,
         "runs": args.runs, "summary": summary, "per_run": runs}, indent=1))
    plot(summary, out / "conditions.png")
    print(f"wrote {out / 'conditions.json'} and {out / 'conditions.png'}")


if __name__ == "__main__":
    main()

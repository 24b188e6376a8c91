"""``sweep(config, grid)``: a hyperparameter grid as few compiled, vmapped calls as possible.

Grid axes over numeric hyperparameters (``walkerjax.config.NUMERIC_FIELDS``) and ``seed`` are
vmapped inside one compiled program; axes over static fields (architecture, num_envs, ...) give one
compiled program per distinct static configuration. The job axis can be sharded over several
devices (``devices``): jobs are padded to a multiple of the device count and the padding is
dropped from the results.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from walkerjax.config import NUMERIC_FIELDS, HParams, TrainConfig, from_dict
from walkerjax.reporting import ProgressPrinter, run_info
from walkerjax.training import Program

FINAL_KEYS = {"final_return": "episode_return", "final_distance": "episode_distance",
              "final_length": "episode_length"}


@dataclasses.dataclass
class SweepResult:
    """One row per job (grid values + final metrics), per-job metric curves and timing."""

    rows: list[dict]
    metrics: list[dict]             # per job: name -> per-iteration numpy array
    configs: list[TrainConfig]
    compile_seconds: float
    wall_seconds: float
    steps_per_second: float         # env steps per second over all jobs, compile excluded
    programs: int                   # distinct compiled training programs


def expand_grid(config: TrainConfig, grid: Mapping[str, Sequence[Any]]) -> list[tuple[dict, TrainConfig]]:
    """All grid points (in grid order) with their configs; raises on unknown fields or empty axes."""
    for k, v in grid.items():
        if isinstance(v, (str, bytes)) or not isinstance(v, Sequence) or len(v) == 0:
            raise ValueError(f"grid[{k!r}] must be a non-empty list of values, got {v!r}")
    keys = list(grid)
    jobs = []
    for values in itertools.product(*(grid[k] for k in keys)):
        point = dict(zip(keys, values))
        jobs.append((point, from_dict(point, config).validate()))
    return jobs


def _mesh(devices) -> Mesh:
    devices = list(jax.local_devices() if devices is None else devices)
    return Mesh(np.array(devices), ("jobs",))


def _stack_jobs(configs: list[TrainConfig], pad_to: int):
    padded = configs + [configs[-1]] * (pad_to - len(configs))
    keys = jnp.stack([jax.random.PRNGKey(c.seed) for c in padded])
    hps = HParams(*(jnp.asarray([getattr(c, f) for c in padded], jnp.float32) for f in NUMERIC_FIELDS))
    return keys, hps


def sweep(config: TrainConfig, grid: Mapping[str, Sequence[Any]], *, devices=None,
          chunk_size: int | None = None, progress: bool = True, out_dir: str | None = None) -> SweepResult:
    """Runs every grid point; see the module docstring. ``chunk_size`` caps jobs per compiled call
    (to fit device memory); ``devices`` defaults to all local devices."""
    t_start = time.perf_counter()
    jobs = expand_grid(config, grid)
    mesh = _mesh(devices)
    n_dev = mesh.devices.size
    sharding = NamedSharding(mesh, PartitionSpec("jobs"))
    groups: dict[tuple, list[int]] = {}
    for i, (_, cfg) in enumerate(jobs):
        groups.setdefault(cfg.static_key(), []).append(i)

    per_job_metrics: list[dict | None] = [None] * len(jobs)
    compile_s, run_s, run_steps = 0.0, 0.0, 0
    for g, idx in enumerate(groups.values()):
        program = Program(jobs[idx[0]][1])
        size = chunk_size or len(idx)
        for start in range(0, len(idx), size):
            chunk = idx[start:start + size]
            padded = -(-len(chunk) // n_dev) * n_dev
            keys, hps = _stack_jobs([jobs[i][1] for i in chunk], padded)
            if n_dev > 1:   # one device: plain placement (a 1-device mesh adds nothing)
                keys, hps = jax.device_put((keys, hps), sharding)
            t = time.perf_counter()
            init = jax.jit(jax.vmap(program.init)).lower(keys, hps).compile()
            state, _ = init(keys, hps)
            seg = jax.jit(jax.vmap(program.run_segment)).lower(state, hps).compile()
            compile_s += time.perf_counter() - t
            c0 = program.config
            printer = ProgressPrinter(c0.iterations * c0.batch_size, enabled=progress)
            history = []
            for s in range(c0.num_segments):
                t = time.perf_counter()
                state, m = seg(state, hps)
                m = jax.device_get(m)
                dt = time.perf_counter() - t
                run_s += dt
                steps = program.iterations_per_segment * c0.batch_size * len(chunk)
                run_steps += steps
                history.append(m)
                if progress:
                    print(f"group {g + 1}/{len(groups)} jobs {start + 1}-{start + len(chunk)} of "
                          f"{len(idx)}:", end=" ", flush=True)
                    printer.update({"env_steps": int(m["env_steps"][0, -1]),
                                    "episode_return": float(np.nanmean(m["episode_return"][:, -1])),
                                    "episode_distance": float(np.nanmean(m["episode_distance"][:, -1])),
                                    "steps_per_second": steps / dt})
            full = {k: np.concatenate([h[k] for h in history], axis=1) for k in history[0]}
            for j, job in enumerate(chunk):
                per_job_metrics[job] = {k: v[j] for k, v in full.items()}

    rows = []
    for (point, _), m in zip(jobs, per_job_metrics):
        row = dict(point)
        row.update({name: float(m[src][-1]) for name, src in FINAL_KEYS.items()})
        row["env_steps"] = int(m["env_steps"][-1])
        rows.append(row)
    result = SweepResult(rows, per_job_metrics, [c for _, c in jobs], compile_s,
                         time.perf_counter() - t_start, run_steps / run_s if run_s else float("nan"),
                         len(groups))
    if out_dir:
        save(result, Path(out_dir), grid)
    return result


def save(result: SweepResult, out: Path, grid: Mapping[str, Sequence[Any]]) -> None:
    """Writes ``sweep.csv``, ``sweep.json`` (rows, timing, versions) and ``sweep.png``."""
    out.mkdir(parents=True, exist_ok=True)
    keys = list(result.rows[0])
    with open(out / "sweep.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(result.rows)
    meta = {"rows": result.rows, "compile_seconds": result.compile_seconds,
            "wall_seconds": result.wall_seconds, "steps_per_second": result.steps_per_second,
            "programs": result.programs, "grid": {k: list(v) for k, v in grid.items()},
            "base_config": result.configs[0].to_dict(), "run_info": run_info()}
    (out / "sweep.json").write_text(json.dumps(meta, indent=2, default=str))
    plot(result.rows, grid, out / "sweep.png")


def plot(rows: list[dict], grid: Mapping[str, Sequence[Any]], path: Path, metric: str = "final_return"):
    """Mean +- std of ``metric`` over the other axes (seeds included) against each grid axis."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    axes = [k for k in grid if k != "seed" and len(grid[k]) > 1] or list(grid)
    fig, ax = plt.subplots(1, len(axes), figsize=(4.2 * len(axes), 3.4), squeeze=False)
    for a, name in zip(ax[0], axes):
        values = list(grid[name])
        stats = [np.array([r[metric] for r in rows if r[name] == v], float) for v in values]
        mean = [np.nanmean(s) for s in stats]
        std = [np.nanstd(s) for s in stats]
        x = np.arange(len(values))
        a.errorbar(x, mean, yerr=std, fmt="o-", capsize=4)
        a.set_xticks(x, [str(v) for v in values], rotation=30)
        a.set_xlabel(name)
        a.set_ylabel(f"{metric} (mean ± std)")
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

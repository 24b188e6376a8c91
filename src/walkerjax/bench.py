"""Throughput of physics and training, in one call (``walkerjax bench``).

For each env x backend x batch it measures, with compile time apart from the steady state:

* **physics**: env steps/s of ``batch`` envs, each driven by its expert with auto-reset (the
  speed limit of training at that batch);
* **train**: PPO env steps/s at the same batch (``rollout_length`` x ``iterations``), its compile
  cold (fresh persistent cache) and from the persistent cache, and the learner's share of the
  time (1 - train / physics);
* **sweep** (``jobs`` > 1): ``jobs`` seeds of ``batch / jobs`` envs in one vmapped program
  against one job of ``batch`` envs, whose ratio is what a sweep costs over one big job;
* **native**: C MuJoCo alone (``mujoco.rollout``, every CPU thread, zero controls) on the env's
  model, the CPU anchor, for envs whose model is fixed (the passive walker and go1).

A backend the machine cannot run (Warp without ``mujoco_warp``; on a CPU it runs on Warp's CPU
device, slowly; native MuJoCo for an env without it) is recorded with the reason instead of a number. :func:`write_report` writes
``bench.json``, ``bench.md`` (the table) and ``bench.png`` (env steps/s per row).
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Callable, Sequence

import jax
import numpy as np

from walkerjax.config import TrainConfig
from walkerjax.envs import make_env, resolve_backend, step_batch, supports_native
from walkerjax.reporting import run_info

NATIVE_ENVS = ("passive_walker", "go1")      # a fixed model: mujoco.rollout can step it as it is


def timed(fn, *args, repeats: int = 3) -> tuple[float, float]:
    """(compile seconds, median seconds of ``repeats`` runs after a warm-up) of ``jax.jit(fn)``."""
    t = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t
    jax.block_until_ready(compiled(*args))
    runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        runs.append(time.perf_counter() - t)
    return compile_s, statistics.median(runs)


def physics_rate(env_name: str, backend: str, batch: int, steps: int, repeats: int = 3,
                 **env_options) -> dict:
    """Env and physics steps/s (and compile s) of ``batch`` expert-driven envs with auto-reset."""
    backend = resolve_backend(env_name, backend, **env_options)
    if backend == "warp":
        env_options.setdefault("warp_worlds", batch)
    env = make_env(env_name, backend=backend, **env_options)
    expert = jax.vmap(env.unwrapped.expert_action)

    def run(keys):
        s = jax.vmap(env.reset)(keys)
        s, _ = jax.lax.scan(lambda s, _: (step_batch(env, s, expert(s)), None), s, None,
                            length=steps)
        return s.obs

    compile_s, run_s = timed(run, jax.random.split(jax.random.PRNGKey(0), batch), repeats=repeats)
    return {"env_steps_per_s": batch * steps / run_s,
            "physics_steps_per_s": batch * steps * env.unwrapped.n_substeps / run_s,
            "compile_s": compile_s}


def native_rate(env_name: str, batch: int, steps: int) -> dict:
    """C MuJoCo alone: ``mujoco.rollout`` of ``batch`` copies of the env's model from its default
    state with zero controls, on every CPU thread."""
    import mujoco
    from mujoco import rollout

    env = make_env(env_name)
    m, substeps = env.mj_model, env.unwrapped.n_substeps
    nthread = os.cpu_count() or 1
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros((batch, mujoco.mj_stateSize(m, spec)))
    mujoco.mj_getState(m, mujoco.MjData(m), state0[0], spec)
    state0[:] = state0[0]
    ctrl = np.zeros((batch, steps * substeps, m.nu))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    with rollout.Rollout(nthread=nthread) as r:
        r.rollout([m] * batch, datas, state0, ctrl)          # warm-up
        t = time.perf_counter()
        r.rollout([m] * batch, datas, state0, ctrl)
        dt = time.perf_counter() - t
    return {"env_steps_per_s": batch * steps / dt,
            "physics_steps_per_s": batch * steps * substeps / dt, "threads": nthread}


def train_rate(config: TrainConfig, jobs: int = 1) -> dict:
    """Steady-state env steps/s over all jobs and compile seconds of one run of ``config`` (``jobs``
    seeds vmapped in one sweep when above 1)."""
    from walkerjax.sweep import sweep
    from walkerjax.train import train
    r = (train(config, progress=False) if jobs == 1 else
         sweep(config, {"seed": list(range(jobs))}, progress=False))
    return {"env_steps_per_s": r.steps_per_second, "compile_s": r.compile_seconds}


# The training rows' recipe unless one is given: PPO, tiny networks, 4 epochs x 8 minibatches.
RECIPE = TrainConfig(arch="tiny", epochs=4, minibatches=8)


def _unavailable(env_name: str, backend: str) -> str | None:
    """Why ``backend`` cannot run ``env_name`` here, or None."""
    import importlib.util
    if backend == "warp" and importlib.util.find_spec("mujoco_warp") is None:
        return "mujoco_warp is not installed (pip install mujoco-warp warp-lang)"
    if backend == "mujoco" and not supports_native(env_name):
        return f"{env_name} has no native-MuJoCo physics"
    return None


def run(envs: Sequence[str] = ("passive_walker",), backends: Sequence[str] = ("auto",),
        batches: Sequence[int] = (256,), *, rollout_length: int = 32, iterations: int = 10,
        jobs: int = 4, physics_steps: int = 100, recipe: TrainConfig = RECIPE,
        cached_run: bool = True, native: bool = True, log: Callable[[str], None] | None = print,
        on_row: Callable[[dict], None] | None = None) -> dict:
    """The whole table as ``{"rows": [...], "settings": ..., "run_info": ...}``; ``on_row`` sees
    each row as it is measured (to save partial results). Training rows run ``recipe`` with the
    row's env, backend and batch, for ``iterations`` iterations in 2 segments (the first is the
    warm-up); with ``cached_run`` a second run times the compile from the persistent cache (the
    native backend's programs call back into Python, which that cache cannot store)."""
    from walkerjax.train import clear_compiled
    rows: list[dict] = []

    def add(row: dict) -> None:
        rows.append(row)
        if log:
            log(_line(row))
        if on_row:
            on_row(row)

    for env_name in envs:
        for backend in dict.fromkeys(resolve_backend(env_name, b) for b in backends):
            why = _unavailable(env_name, backend)
            for batch in batches:
                base = {"env": env_name, "backend": backend, "batch": batch}
                if why:
                    add({**base, "kind": "physics", "unavailable": why})
                    continue
                add({**base, "kind": "physics", **physics_rate(env_name, backend, batch,
                                                               physics_steps)})
                cfg = recipe.replace(env=env_name, backend=backend, num_envs=batch,
                                     rollout_length=rollout_length, segments=2, checkpoint=False,
                                     total_steps=batch * rollout_length * iterations)
                with _fresh_disk_cache():
                    clear_compiled()
                    cold = train_rate(cfg)
                    if cached_run:
                        clear_compiled()
                        cached = train_rate(cfg)
                steady = (cached if cached_run else cold)["env_steps_per_s"]
                add({**base, "kind": "train", "env_steps_per_s": steady,
                     "compile_s": cold["compile_s"],
                     **({"compile_cached_s": cached["compile_s"]} if cached_run else {}),
                     "learner_share": 1.0 - steady / rows[-1]["env_steps_per_s"]})
                if jobs > 1 and batch % jobs == 0:
                    swept = train_rate(cfg.replace(num_envs=batch // jobs), jobs)
                    add({**base, "kind": "sweep", "jobs": jobs, **swept,
                         "vs_one_job": swept["env_steps_per_s"] / steady})
        if native and env_name in NATIVE_ENVS:
            for batch in batches:
                add({"env": env_name, "backend": "native", "batch": batch, "kind": "native",
                     **native_rate(env_name, batch, physics_steps)})
    return {"rows": rows, "settings": {"rollout_length": rollout_length, "iterations": iterations,
                                       "jobs": jobs, "physics_steps": physics_steps,
                                       "cached_run": cached_run,
                                       "recipe": recipe.to_dict()}, "run_info": run_info()}


class _fresh_disk_cache:
    """An empty persistent compilation cache for the block (a cold compile, then a cached one)."""

    def __enter__(self):
        self._old = (jax.config.jax_compilation_cache_dir,
                     jax.config.jax_persistent_cache_min_compile_time_secs)
        jax.config.update("jax_compilation_cache_dir", tempfile.mkdtemp(prefix="walkerjax_bench_"))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
        return self

    def __exit__(self, *exc):
        jax.config.update("jax_compilation_cache_dir", self._old[0])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", self._old[1])
        return False


# --- report ----------------------------------------------------------------------------------
COLUMNS = ("env", "backend", "batch", "kind", "env steps/s", "physics steps/s", "compile s",
           "compile cached s", "learner share", "note")


def _cells(row: dict) -> list[str]:
    def num(key, fmt):
        return fmt.format(row[key]) if key in row else ""
    kind = row["kind"] + (f" ({row['jobs']} jobs)" if "jobs" in row else "")
    note = row.get("unavailable") or (f"{row['vs_one_job']:.2f}x one job of the same batch"
                                      if "vs_one_job" in row else
                                      (f"{row['threads']} threads" if "threads" in row else ""))
    return [row["env"], row["backend"], str(row["batch"]), kind,
            num("env_steps_per_s", "{:,.0f}"), num("physics_steps_per_s", "{:,.0f}"),
            num("compile_s", "{:.1f}"), num("compile_cached_s", "{:.1f}"),
            num("learner_share", "{:.0%}"), note]


def _line(row: dict) -> str:
    return "  ".join(f"{c}={v}" for c, v in zip(COLUMNS, _cells(row)) if v)


def markdown(result: dict) -> str:
    info = result["run_info"]
    head = (f"walkerjax bench, {info['time']}: {info['device']} ({info['backend']}; CPU "
            f"{info['cpu']}, {info['cpu_count']} cores), jax {info['jax']}, "
            f"mujoco {info['mujoco']}\n\n")
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(_cells(r)) + " |" for r in result["rows"]]
    return head + "\n".join(lines) + "\n"


def write_report(result: dict, out: str | Path) -> list[Path]:
    """``bench.json``, ``bench.md`` and ``bench.png`` (horizontal bars of env steps/s) in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "bench.json", out / "bench.md", out / "bench.png"]
    paths[0].write_text(json.dumps(result, indent=2, default=float))
    paths[1].write_text(markdown(result))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = [r for r in result["rows"] if "env_steps_per_s" in r]
    fig, ax = plt.subplots(figsize=(8, 0.35 * len(rows) + 1.2))
    labels = [" ".join(_cells(r)[:4]) for r in rows]
    ax.barh(range(len(rows)), [r["env_steps_per_s"] for r in rows], color="tab:blue")
    ax.set_yticks(range(len(rows)), labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("env steps/s (control steps)")
    ax.set_title(f"walkerjax bench: {result['run_info'].get('device', '')}", fontsize=9)
    fig.tight_layout()
    fig.savefig(paths[2], dpi=110)
    plt.close(fig)
    return paths

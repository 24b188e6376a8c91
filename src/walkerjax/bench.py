"""Throughput of physics and training, in one call (``walkerjax bench``).

For each env x backend x batch it measures, with compile time apart from the steady state:

* **physics**: env steps/s of ``batch`` envs, each driven by its expert with auto-reset (the
  speed limit of training at that batch);
* **train**: PPO env steps/s at the same batch (``rollout_length`` x ``iterations``), its compile
  cold (fresh persistent cache) and from the persistent cache, and the learner's share of the
  time (1 - train / physics);
* **sweep** (``jobs`` > 1): ``jobs`` seeds of ``batch / jobs`` envs in one vmapped program
  against one job of ``batch`` envs, whose ratio is what a sweep costs over one big job;
* **brax ppo** (when ``brax`` is installed): Brax's PPO on the same env, batch and recipe;
* **native**: C MuJoCo alone (``mujoco.rollout``, every CPU thread, zero controls) on the env's
  model, the CPU anchor, for envs whose model is fixed (not BipedalWalker's per-step motors).

A backend the machine cannot run (Warp without ``mujoco_warp``; on a CPU it runs on Warp's CPU
device, slowly; native MuJoCo for an env without it) is recorded with the reason instead of a
number. :func:`write_report` writes ``bench.json``, ``bench.md`` (the table) and ``bench.png``
(env steps/s per row).
"""

from __future__ import annotations

import importlib.util
import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Callable, Sequence

import jax
import numpy as np

from walkerjax.config import ConfigError, TrainConfig
from walkerjax.envs import make_env, resolve_backend, step_batch, supports_native
from walkerjax.reporting import run_info

def compile_and_time(fn, *args, repeats: int = 3):
    """(compiled, compile seconds, median seconds, all run seconds) of ``jax.jit(fn)`` on
    ``args``: an ahead-of-time compile, a warm-up run, then ``repeats`` timed runs."""
    t = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t
    jax.block_until_ready(compiled(*args))
    runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        runs.append(time.perf_counter() - t)
    return compiled, compile_s, statistics.median(runs), runs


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

    _, compile_s, run_s, _ = compile_and_time(run, jax.random.split(jax.random.PRNGKey(0), batch),
                                              repeats=repeats)
    return {"env_steps_per_s": batch * steps / run_s,
            "physics_steps_per_s": batch * steps * env.unwrapped.n_substeps / run_s,
            "compile_s": compile_s}


def expert_qpos(env_name: str, backend: str, worlds: int, steps: int, **env_options) -> np.ndarray:
    """Joint positions ``(steps, worlds, nq)`` of ``worlds`` envs driven by the env's expert from
    the resets of PRNG key 0, without auto-reset: the trajectory backends are compared on."""
    env = make_env(env_name, backend=backend, warp_worlds=worlds, auto_reset=False, **env_options)
    expert = jax.vmap(env.unwrapped.expert_action)

    @jax.jit
    def run(keys):
        def body(s, _):
            s = jax.vmap(env.step)(s, expert(s))
            return s, s.pipeline_state.qpos
        return jax.lax.scan(body, jax.vmap(env.reset)(keys), None, length=steps)[1]
    return np.asarray(run(jax.random.split(jax.random.PRNGKey(0), worlds)))


def native_rate(env_name: str, batch: int, steps: int) -> dict:
    """C MuJoCo alone: ``mujoco.rollout`` of ``batch`` copies of the env's model from its default
    state with zero controls, on every CPU thread; ``{"unavailable": why}`` for an env without
    native physics or one whose model changes per env and step (one model alone is no anchor)."""
    why = _unavailable(env_name, "mujoco")
    env = None if why else make_env(env_name)
    if env is not None and env.unwrapped.native_model_fields:
        why = (f"{env_name} changes {', '.join(env.unwrapped.native_model_fields)} per env and "
               "step: one model stepped alone is no anchor")
    if why:
        return {"unavailable": why}
    import mujoco
    from mujoco import rollout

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
    """Steady-state env steps/s over all jobs and compile seconds of one run of ``config``
    (``jobs`` seeds vmapped in one sweep when above 1)."""
    from walkerjax.sweep import sweep
    from walkerjax.train import train
    r = (train(config, progress=False) if jobs == 1 else
         sweep(config, {"seed": list(range(jobs))}, progress=False))
    return {"env_steps_per_s": r.steps_per_second, "compile_s": r.compile_seconds}


def brax_ppo_rate(config: TrainConfig, iterations: int) -> dict:
    """Brax's PPO (``brax.training.agents.ppo.train``) on the env of ``config`` with its backend,
    envs, rollout length, epochs, minibatches, networks, learning rate, entropy cost, discount and
    observation normalisation, for ``iterations`` of its batches in 2 epochs between evaluations:
    the steady-state env steps/s of the second epoch (Brax's ``training/sps``; the first holds the
    compile) and the wall seconds of the whole call."""
    import functools

    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo

    from walkerjax.envs import brax_env, brax_on_this_jax
    brax_on_this_jax()
    c = config
    policy_hidden, value_hidden = c.networks
    options = dict(c.env_overrides, backend=c.backend)
    rates: list[float] = []
    t = time.perf_counter()
    ppo.train(environment=brax_env(c.env, **options),
              num_timesteps=c.num_envs * c.rollout_length * iterations,
              episode_length=make_env(c.env, **options).episode_length, num_envs=c.num_envs,
              num_eval_envs=min(c.num_envs, 128), num_evals=3, unroll_length=c.rollout_length,
              batch_size=c.num_envs // c.minibatches, num_minibatches=c.minibatches,
              num_updates_per_batch=c.epochs, learning_rate=c.learning_rate,
              entropy_cost=c.ent_coef, discounting=c.gamma, gae_lambda=c.gae_lambda,
              clipping_epsilon=c.clip_eps, normalize_observations=c.normalize_obs, seed=c.seed,
              network_factory=functools.partial(ppo_networks.make_ppo_networks,
                                                policy_hidden_layer_sizes=tuple(policy_hidden),
                                                value_hidden_layer_sizes=tuple(value_hidden)),
              progress_fn=lambda step, m: rates.append(float(m.get("training/sps", np.nan))))
    return {"env_steps_per_s": rates[-1], "wall_s": time.perf_counter() - t}


# The training rows' recipe unless one is given: PPO, tiny networks, 4 epochs x 8 minibatches.
RECIPE = TrainConfig(arch="tiny", epochs=4, minibatches=8)


def _unavailable(env_name: str, backend: str) -> str | None:
    """Why ``backend`` cannot run ``env_name`` here, or None."""
    if backend == "warp" and importlib.util.find_spec("mujoco_warp") is None:
        return "mujoco_warp is not installed (pip install mujoco-warp warp-lang)"
    if backend == "mujoco" and not supports_native(env_name):
        return f"{env_name} has no native-MuJoCo physics"
    return None


def run(envs: Sequence[str] = ("passive_walker",), backends: Sequence[str] = ("auto",),
        batches: Sequence[int] = (256,), *, rollout_length: int = 32, iterations: int = 10,
        jobs: int = 4, physics_steps: int = 100, recipe: TrainConfig = RECIPE,
        cached_run: bool = True, native: bool = True, brax: bool | None = None,
        log: Callable[[str], None] | None = print,
        on_row: Callable[[dict], None] | None = None) -> dict:
    """The whole table as ``{"rows": [...], "settings": ..., "run_info": ...}``; ``on_row`` sees
    each row as it is measured (to save partial results). Training rows run ``recipe`` with the
    row's env, backend and batch, for ``iterations`` iterations in 2 segments (the first is the
    warm-up); with ``cached_run`` a second run times the compile from the persistent cache (the
    native backend's programs call back into Python, which that cache cannot store). With
    ``brax`` (default: when it is installed) a row for Brax's PPO on the same env and recipe
    (:func:`brax_ppo_rate`; not on Warp, whose worlds are sized for one batch)."""
    from walkerjax.train import clear_compiled
    if brax is None:
        brax = importlib.util.find_spec("brax") is not None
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
                with fresh_disk_cache():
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
                if brax and backend != "warp" and batch % recipe.minibatches == 0:
                    try:
                        row = brax_ppo_rate(cfg, iterations)
                    except Exception as e:  # noqa: BLE001 (a broken Brax install costs one row)
                        add({**base, "kind": "brax ppo",
                             "unavailable": f"{type(e).__name__}: {e}"[:300]})
                    else:
                        add({**base, "kind": "brax ppo", **row,
                             "walkerjax_speedup": steady / row["env_steps_per_s"]})
                if jobs > 1 and batch % jobs == 0:
                    try:
                        swept = train_rate(cfg.replace(num_envs=batch // jobs), jobs)
                    except ConfigError as e:     # e.g. several jobs on MuJoCo Warp on a GPU
                        add({**base, "kind": "sweep", "jobs": jobs, "unavailable": str(e)})
                        continue
                    add({**base, "kind": "sweep", "jobs": jobs, **swept,
                         "vs_one_job": swept["env_steps_per_s"] / steady})
        if native:
            for batch in batches:
                add({"env": env_name, "backend": "native", "batch": batch, "kind": "native",
                     **native_rate(env_name, batch, physics_steps)})
    return {"rows": rows, "settings": {"rollout_length": rollout_length, "iterations": iterations,
                                       "jobs": jobs, "physics_steps": physics_steps,
                                       "cached_run": cached_run, "brax": brax,
                                       "recipe": recipe.to_dict()}, "run_info": run_info()}


class fresh_disk_cache:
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
    if "unavailable" in row:
        note = row["unavailable"]
    elif "vs_one_job" in row:
        note = f"{row['vs_one_job']:.2f}x one job of the same batch"
    elif "walkerjax_speedup" in row:
        note = f"walkerjax trains {row['walkerjax_speedup']:.2f}x faster"
    else:
        note = f"{row['threads']} threads" if "threads" in row else ""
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
    """``bench.json``, ``bench.md`` and ``bench.png`` (bars of env steps/s) in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "bench.json", out / "bench.md", out / "bench.png"]
    paths[0].write_text(json.dumps(result, indent=2, default=float))
    paths[1].write_text(markdown(result))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = [r for r in result["rows"] if "env_steps_per_s" in r]
    rates = [r["env_steps_per_s"] for r in rows]
    kinds = list(dict.fromkeys(r["kind"] for r in rows))
    colors = {k: plt.cm.tab10(i) for i, k in enumerate(kinds)}
    fig, ax = plt.subplots(figsize=(8, 0.35 * len(rows) + 1.2))
    labels = [" ".join(_cells(r)[:4]) for r in rows]
    ax.barh(range(len(rows)), rates, color=[colors[r["kind"]] for r in rows])
    ax.set_yticks(range(len(rows)), labels, fontsize=8)
    ax.invert_yaxis()
    if rates and max(rates) > 50 * min(rates):     # bars then start at a tenth of the smallest
        ax.set_xscale("log")
        ax.set_xlim(left=min(rates) / 10)
    ax.set_xlabel("env steps/s (control steps)")
    ax.set_title(f"walkerjax bench: {result['run_info'].get('device', '')}", fontsize=9)
    fig.tight_layout()
    fig.savefig(paths[2], dpi=110)
    plt.close(fig)
    return paths

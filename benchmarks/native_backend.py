"""The native-MuJoCo backend (``backend="mujoco"``) against MJX-JAX and against MuJoCo alone.

    python benchmarks/native_backend.py                      # everything, defaults below
    python benchmarks/native_backend.py --parts physics --batches 64 256 --threads 1 2

Parts:
* ``physics``: expert-driven auto-reset envs in a compiled ``lax.scan`` (as
  ``env_throughput.py``), physics steps/s for ``backend="mujoco"`` and ``"jax"`` at the same batch,
  and ``mujoco.rollout`` alone on the same initial states and the same controls (recorded from the
  native run): all steps in one call (rollout's own speed), and one call per control step.
  For the native backend it also splits the time of a control step: inside the host callback
  (state in, C stepping, state out) and the rest (the JAX side: policy/expert, rewards, resets,
  the callback's dispatch and transfers).
* ``train``: PPO control steps/s at the README quickstart's settings (``examples/quickstart.yaml``:
  64 envs x 32 steps, 4 epochs x 8 minibatches, BC init) for both backends on the passive walker,
  and at the same batch shapes on go1 (no BC), with a shorter run (``--train-iterations``);
  steady-state rate = median over segments after the first, compile reported separately.

Timings are medians of ``--repeats`` timed calls after a warm-up. Prints tables and writes
native_backend.json (under $OUT or benchmarks/results/) with the CPU model and thread counts.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from common import compile_and_time, table, write

import walkerjax as wj
from walkerjax.envs import step_batch
from walkerjax.envs.native import available_cpus, cpu_name


def loop_program(env, steps: int, record_ctrl: bool = False):
    expert = jax.vmap(env.unwrapped.expert_action)

    def run(keys):
        s = jax.vmap(env.reset)(keys)

        def body(s, _):
            s = step_batch(env, s, expert(s))
            return s, (s.pipeline_state.ctrl if record_ctrl else None)

        s1, ctrl = jax.lax.scan(body, s, None, length=steps)
        return (s1.obs, s.pipeline_state, ctrl) if record_ctrl else s1.obs

    return run


def physics_rates(env_name: str, batch: int, steps: int, threads: int, repeats: int,
                  backends: list[str]) -> list[dict]:
    import mujoco
    from mujoco import rollout
    out = []
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    native_env = None
    for backend in backends:
        extra = {"mujoco_threads": threads} if backend == "mujoco" else {}
        env = wj.make_env(env_name, backend=backend, **extra)
        S = env.unwrapped.n_substeps
        host_time = [0.0, 0]
        if backend == "mujoco":
            native = env.unwrapped.native
            inner = native._host_step

            def timed(*a, _inner=inner):
                t = time.perf_counter()
                r = _inner(*a)
                host_time[0] += time.perf_counter() - t
                host_time[1] += 1
                return r

            native._host_step = timed
            native_env = env
        _, compile_s, median_s, _ = compile_and_time(loop_program(env, steps), keys, repeats=repeats)
        row = {"env": env_name, "engine": f"backend={backend}", "batch": batch,
               "threads": threads if backend == "mujoco" else None,
               "env_steps_per_s": batch * steps / median_s,
               "physics_steps_per_s": batch * steps * S / median_s, "compile_s": compile_s,
               "ms_per_control_step": 1e3 * median_s / steps}
        if backend == "mujoco":
            row["callbacks_per_control_step"] = host_time[1] / ((repeats + 1) * steps)
            row["ms_in_callback_per_control_step"] = 1e3 * host_time[0] / host_time[1]
            row["ms_outside_callback_per_control_step"] = (row["ms_per_control_step"]
                                                           - row["ms_in_callback_per_control_step"])
            native._host_step = inner
        out.append(row)
        print(row, flush=True)
    if native_env is None:
        return out
    # mujoco.rollout alone: the native run's initial states and controls
    env = native_env
    m, S = env.mj_model, env.unwrapped.n_substeps
    _, s0, ctrl = jax.jit(loop_program(env, steps, record_ctrl=True))(keys)
    ctrl = np.repeat(np.asarray(ctrl, np.float64).transpose(1, 0, 2), S, axis=1)   # (B, T*S, nu)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros((batch, mujoco.mj_stateSize(m, spec)))
    d = mujoco.MjData(m)
    for i in range(batch):
        d.qpos[:], d.qvel[:], d.time = np.asarray(s0.qpos[i]), np.asarray(s0.qvel[i]), 0.0
        mujoco.mj_getState(m, d, state0[i], spec)
    datas = [mujoco.MjData(m) for _ in range(threads)]
    models = [m] * batch
    with rollout.Rollout(nthread=threads) as r:
        def one_call():
            r.rollout(models, datas, state0, ctrl)

        def per_control_step():
            st, ws = state0, np.zeros((batch, m.nv))
            for k in range(steps):
                s, _ = r.rollout(models, datas, st, ctrl[:, k * S:(k + 1) * S], initial_warmstart=ws)
                st = s[:, -1]

        for name, fn in (("mujoco.rollout, one call", one_call),
                         ("mujoco.rollout, a call per control step", per_control_step)):
            fn()
            times = []
            for _ in range(repeats):
                t = time.perf_counter()
                fn()
                times.append(time.perf_counter() - t)
            med = statistics.median(times)
            row = {"env": env_name, "engine": name, "batch": batch, "threads": threads,
                   "env_steps_per_s": batch * steps / med,
                   "physics_steps_per_s": batch * steps * S / med, "compile_s": 0.0,
                   "ms_per_control_step": 1e3 * med / steps}
            out.append(row)
            print(row, flush=True)
    return out


def costs(batch: int, steps: int, threads: int, repeats: int) -> list[dict]:
    """The passive walker's physics step alone (no env logic), batched at ``batch``: with the FSM
    hook (substeps recorded, FSM scanned in JAX) and without, and the callback's round trip with
    the host doing no physics (returning saved outputs)."""
    env = wj.make_env("passive_walker", backend="mujoco", mujoco_threads=threads)
    raw = env.unwrapped
    native = raw.native
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    s0 = jax.jit(jax.vmap(env.reset))(keys)
    a = jax.vmap(raw.expert_action)(s0)
    ctrl = jax.vmap(raw.action_to_ctrl)(a)

    def loop(with_fsm):
        def run(data, modes):
            def body(c, _):
                d, m = c
                if with_fsm:
                    d, m = jax.vmap(lambda d, c, m: raw.physics_step(d, c, raw._track, m))(d, ctrl, m)
                else:
                    d, _ = jax.vmap(lambda d, c: raw.physics_step(d, c))(d, ctrl)
                return (d, m), None
            return jax.lax.scan(body, (data, modes), None, length=steps)[0]
        return run

    out = []
    inner = native._host_step
    for name, with_fsm, dummy in (("physics_step with the FSM hook", True, False),
                                  ("physics_step without a hook", False, False),
                                  ("callback round trip, host returns saved outputs", False, True)):
        if dummy:
            saved = {}

            def fake(record, *args):
                if record not in saved:
                    saved[record] = inner(record, *args)
                return saved[record]
            native._host_step = fake
        _, _, med, _ = compile_and_time(loop(with_fsm), s0.pipeline_state, s0.info["fsm"],
                                        repeats=repeats)
        native._host_step = inner
        row = {"what": name, "batch": batch, "threads": threads, "ms_per_control_step": 1e3 * med / steps}
        out.append(row)
        print(row, flush=True)
    return out


def train_rates(env_name: str, backend: str, threads: int, iterations: int) -> dict:
    import yaml
    from pathlib import Path
    q = yaml.safe_load((Path(__file__).resolve().parents[1] / "examples" / "quickstart.yaml").read_text())
    q.pop("env", None)
    if env_name != "passive_walker":
        for k in ("bc_init", "bc_steps", "bc_epochs", "beta0", "beta_decay"):
            q.pop(k, None)
    batch = q["num_envs"] * q["rollout_length"]
    segments = 8
    q.update(total_steps=batch * iterations, segments=segments)
    overrides = {"mujoco_threads": threads} if backend == "mujoco" else {}
    cfg = wj.TrainConfig(env=env_name, backend=backend, env_overrides=overrides, **q)
    seg_rates = []
    t = time.perf_counter()
    res = wj.train(cfg, progress=False, callback=lambda info: seg_rates.append(info["steps_per_second"]))
    wall = time.perf_counter() - t
    row = {"env": env_name, "backend": backend, "threads": threads if backend == "mujoco" else None,
           "num_envs": q["num_envs"], "rollout_length": q["rollout_length"],
           "iterations": iterations, "bc_init": bool(q.get("bc_init", False)),
           "train_control_steps_per_s": statistics.median(seg_rates[1:]),
           "segment_rates": seg_rates, "compile_s": res.compile_seconds, "wall_s": wall}
    print(row, flush=True)
    return row


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--parts", nargs="+", default=["physics", "costs", "train"],
                   choices=["physics", "costs", "train"])
    p.add_argument("--envs", nargs="+", default=["passive_walker", "go1"])
    p.add_argument("--batches", type=int, nargs="+", default=[64, 256])
    p.add_argument("--steps", type=int, default=200, help="control steps per timed call (go1: /5)")
    p.add_argument("--threads", type=int, nargs="+", default=[0], help="native threads (0: all CPUs)")
    p.add_argument("--backends", nargs="+", default=["mujoco", "jax"])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--train-iterations", type=int, default=64)
    args = p.parse_args()
    threads = [t or available_cpus() for t in args.threads]
    cpu = cpu_name()
    print(f"CPU: {cpu}; {available_cpus()} CPUs available to this process; jax {jax.__version__} "
          f"on {jax.default_backend()}", flush=True)
    physics, train, cost = [], [], []
    if "physics" in args.parts:
        for env_name in args.envs:
            steps = args.steps if env_name == "passive_walker" else max(10, args.steps // 5)
            for batch in args.batches:
                for i, th in enumerate(threads):
                    backends = args.backends if i == 0 else [b for b in args.backends if b == "mujoco"]
                    physics += physics_rates(env_name, batch, steps, th, args.repeats, backends)
        table(f"physics inside the compiled loop vs MuJoCo alone ({cpu}, {available_cpus()} CPUs; "
              f"median of {args.repeats})",
              ["env", "engine", "batch", "threads", "env steps/s", "physics steps/s", "ms/ctrl step",
               "ms in callback", "compile s"],
              [[r["env"], r["engine"], r["batch"], r["threads"] or "-", r["env_steps_per_s"],
                r["physics_steps_per_s"], r["ms_per_control_step"],
                r.get("ms_in_callback_per_control_step", "-"), r["compile_s"]] for r in physics])
        ratio_rows = []
        for r in physics:
            if r["engine"] == "backend=mujoco":
                ref = [x for x in physics if x["env"] == r["env"] and x["batch"] == r["batch"]
                       and x["threads"] == r["threads"] and x["engine"] == "mujoco.rollout, one call"]
                mjx = [x for x in physics if x["env"] == r["env"] and x["batch"] == r["batch"]
                       and x["engine"] == "backend=jax"]
                if ref:
                    r["vs_rollout"] = r["physics_steps_per_s"] / ref[0]["physics_steps_per_s"]
                if mjx:
                    r["vs_mjx_jax"] = r["physics_steps_per_s"] / mjx[0]["physics_steps_per_s"]
                ratio_rows.append([r["env"], r["batch"], r["threads"], r.get("vs_rollout", "-"),
                                   r.get("vs_mjx_jax", "-")])
        table("native backend in the loop: ratios", ["env", "batch", "threads", "x mujoco.rollout",
                                                     "x MJX-JAX"], ratio_rows)
    if "costs" in args.parts:
        for batch in args.batches:
            cost += costs(batch, args.steps, threads[0], args.repeats)
        table("passive walker physics step alone, and the callback's round trip (ms per control step)",
              ["what", "batch", "threads", "ms/ctrl step"],
              [[r["what"], r["batch"], r["threads"], r["ms_per_control_step"]] for r in cost])
    if "train" in args.parts:
        for env_name in args.envs:
            for backend in args.backends:
                for i, th in enumerate(threads if backend == "mujoco" else threads[:1]):
                    train.append(train_rates(env_name, backend, th, args.train_iterations))
        table(f"PPO training at the quickstart's batch (64 envs x 32 steps; {cpu})",
              ["env", "backend", "threads", "train control steps/s", "compile s"],
              [[r["env"], r["backend"], r["threads"] or "-", r["train_control_steps_per_s"],
                r["compile_s"]] for r in train])
    write("native_backend", {"cpu": cpu, "cpus_available": available_cpus(),
                             "load_average": os.getloadavg(),
                             "physics": physics, "costs": cost, "train": train, "args": vars(args)})


if __name__ == "__main__":
    main()

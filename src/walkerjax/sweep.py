"""``sweep(config, grid)``: a hyperparameter grid as few compiled, vmapped calls as possible.

Grid axes over numeric hyperparameters (``walkerjax.config.NUMERIC_FIELDS``) and ``seed`` are
vmapped inside one compiled program; axes over static fields (architecture, num_envs, ...) give one
compiled program per distinct static configuration. The compiled programs stay with the process
(:func:`walkerjax.train.compile_once`): a later sweep of the same static configuration, with other
seeds or numeric values, compiles nothing.

With several devices (``devices``, default: all local devices) the vmapped job axis is split over
a one-axis :class:`jax.sharding.Mesh` (axis ``"jobs"``) with :func:`jax.shard_map`: every device
vmaps its own slice of the jobs through the same training program, with no cross-device
communication (jobs are independent; the compiled program has no collectives). Jobs are padded
to a multiple of the device count (copies of the last job), and the padding is dropped before
rows and metrics are built. One device runs the plain ``jit(vmap(...))`` program, unsharded.
Several hosts: see :func:`sweep`.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any, Mapping, Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from walkerjax.best_on_eval import JobsOnEval, best_of
from walkerjax.config import NUMERIC_FIELDS, ConfigError, HParams, TrainConfig
from walkerjax.config_io import from_dict
from walkerjax.envs import resolve_backend
from walkerjax.envs.base import WARP_GRAPH_MODE_VAR, warp_graph_mode_name
from walkerjax.envs.wrappers import JOB_AXIS
from walkerjax.reporting import ProgressPrinter, run_info, write_json
from walkerjax.train import compile_once, load_warm_start
from walkerjax.training import Program

FINAL_KEYS = {"final_return": "episode_return", "final_distance": "episode_distance",
              "final_length": "episode_length"}
AXIS = "jobs"                       # the mesh axis the job axis is sharded over
EVAL_SEED_OFFSET = 10_000           # a job of seed s is evaluated from reset seed 10,000 + s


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
    params: list[dict] | None = None  # per job final params (``keep_params=True``)
    physics_backends: tuple[str, ...] = ()   # what the programs ran on ("auto" resolved)
    evals: list[list[dict]] | None = None    # per job, its evaluations during training (eval_every)
    best_params: list[dict] | None = None    # per job, the params of its best one (and keep_params)

    def evaluate(self, seeds: Sequence[int] | None = None, episodes: int = 100,
                 log=None, which: str = "final") -> list[dict]:
        """Deterministic evaluation of every job's final params (``keep_params=True``; ``which=
        "best"``: its best-on-eval params, from ``eval_every``), job ``j`` on ``episodes``
        episodes from reset seed ``seeds[j]`` (default: :data:`EVAL_SEED_OFFSET` plus the job's
        training seed, courses it neither trained on nor was picked on), on the physics it trained
        on: one compiled evaluation for all jobs of one static configuration
        (:meth:`walkerjax.training.Program.evaluate`). Returns
        :func:`walkerjax.evaluation.summarize` dicts, one per job."""
        if which not in ("final", "best"):
            raise ValueError(f"which must be 'final' or 'best', got {which!r}")
        params = self.params if which == "final" else self.best_params
        if params is None:
            raise ValueError("SweepResult.evaluate needs the jobs' params: run sweep(..., keep_params=True)"
                             + ("" if which == "final" else " with TrainConfig.eval_every > 0"))
        if seeds is None:
            seeds = [EVAL_SEED_OFFSET + cfg.seed for cfg in self.configs]
        if len(seeds) != len(self.configs):
            raise ValueError(f"one reset seed per job: {len(self.configs)} jobs, {len(seeds)} seeds")
        groups: dict[tuple, list[int]] = {}
        for j, cfg in enumerate(self.configs):
            groups.setdefault(cfg.program_key(), []).append(j)
        summaries: list = [None] * len(self.configs)
        for members in groups.values():
            program = Program(self.configs[members[0]])
            done = program.evaluate([params[j] for j in members], [seeds[j] for j in members],
                                    episodes, log=log)
            for j, (summary, _) in zip(members, done):
                summaries[j] = summary
        return summaries


def expand_grid(config: TrainConfig, grid: Mapping[Any, Sequence[Any]]) -> list[tuple[dict, TrainConfig]]:
    """All grid points (in grid order) with their configs; raises on unknown fields or empty axes.

    A key that is a tuple of field names is one zipped axis: its values are tuples, one value
    per field, e.g. ``{("init_from", "seed"): [("runs/a", 0), ("runs/b", 1)]}`` gives two jobs,
    not four (each warm start with its own seed)."""
    for k, v in grid.items():
        if isinstance(v, (str, bytes)) or not isinstance(v, Sequence) or len(v) == 0:
            raise ValueError(f"grid[{k!r}] must be a non-empty list of values, got {v!r}")
        if isinstance(k, tuple) and any(isinstance(p, (str, bytes)) or not isinstance(p, Sequence)
                                        or len(p) != len(k) for p in v):
            raise ValueError(f"grid[{k!r}] zips {len(k)} fields: each value must be a tuple of "
                             f"{len(k)}, got {v!r}")
    keys = list(grid)
    jobs = []
    for values in itertools.product(*(grid[k] for k in keys)):
        point = {}
        for k, v in zip(keys, values):
            point.update(zip(k, v) if isinstance(k, tuple) else [(k, v)])
        jobs.append((point, from_dict(point, config).validate()))
    return jobs


def grid_axes(grid: Mapping[Any, Sequence[Any]]) -> dict[str, list]:
    """The grid's values field by field (a zipped axis gives each of its fields the list of its
    own values, in order, repeats kept)."""
    out = {}
    for k, v in grid.items():
        for i, name in enumerate(k if isinstance(k, tuple) else (k,)):
            out[name] = [p[i] for p in v] if isinstance(k, tuple) else list(v)
    return out


def slice_jobs(n_jobs: int, job_slice: tuple[int, int] | None) -> range:
    """Indices of the jobs that slice ``(i, n)`` runs: the i-th of n contiguous, near-equal blocks."""
    if job_slice is None:
        return range(n_jobs)
    i, n = job_slice
    if not (isinstance(i, int) and isinstance(n, int) and n >= 1 and 0 <= i < n):
        raise ValueError(f"job_slice must be (i, n) with 0 <= i < n, got {job_slice!r}")
    return range(i * n_jobs // n, (i + 1) * n_jobs // n)


def _mesh(devices) -> Mesh:
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices must name at least one device")
    if len(set(devices)) != len(devices):
        raise ValueError(f"devices has duplicates: {devices}")
    return Mesh(np.array(devices), (AXIS,))


def _stack_jobs(configs: list[TrainConfig], pad_to: int):
    """Host (numpy) PRNG keys and HParams for ``configs``, padded with copies of the last one."""
    padded = configs + [configs[-1]] * (pad_to - len(configs))
    keys = np.stack([np.asarray(jax.random.PRNGKey(c.seed)) for c in padded])
    hps = HParams(*(np.asarray([getattr(c, f) for c in padded], np.float32) for f in NUMERIC_FIELDS))
    return keys, hps


def _place(tree, mesh: Mesh):
    """Host arrays -> device arrays: one device, plain placement; several, split along the job axis."""
    return _put(tree, mesh, PartitionSpec(AXIS))


def _put(tree, mesh: Mesh, spec: PartitionSpec):
    """:func:`_place` laid out by ``spec`` (``PartitionSpec()``: a full copy on every device)."""
    if mesh.devices.size == 1:      # exactly the unsharded path: no mesh, no sharding annotations
        device = mesh.devices.flat[0]
        default = jax.config.jax_default_device or jax.local_devices()[0]
        return jax.device_put(tree) if device == default else jax.device_put(tree, device)
    sharding = NamedSharding(mesh, spec)
    if mesh.is_multi_process:        # each process builds only its addressable shards
        return jax.tree.map(lambda x: jax.make_array_from_callback(x.shape, sharding, lambda i: x[i]),
                            tree)
    return jax.device_put(tree, sharding)


def _to_host(tree):
    """Device arrays -> numpy, gathered from every device (and, on several hosts, every process)."""
    leaves = jax.tree.leaves(tree)
    if all(getattr(x, "is_fully_addressable", True) for x in leaves):
        return jax.device_get(tree)
    from jax.experimental import multihost_utils
    return multihost_utils.process_allgather(tree, tiled=True)   # global arrays need tiled


def shared_leaves(state) -> list[bool]:
    """Per leaf of a sweep's stacked train state (``jax.tree.leaves`` order): whether it is physics
    data that all worlds share (MuJoCo Warp's contact and constraint buffers and index arrays,
    which ``mjx.Data.where`` also keeps whole). A sweep keeps one copy of those for all its jobs,
    so the physics sees one batch of jobs x envs worlds, as MuJoCo Warp's single vmap level
    needs. On the JAX and native backends no leaf is shared."""
    flags = jax.tree.map(lambda _: False, state)
    data = state.env_state.pipeline_state
    if getattr(data, "where", None) is not None:
        no = jax.tree.map(lambda _: np.zeros((), bool), data)
        per_world = no.where(np.bool_(True), jax.tree.map(lambda _: np.ones((), bool), data))
        flags = flags._replace(env_state=flags.env_state.replace(
            pipeline_state=jax.tree.map(lambda b: not bool(b), per_world)))
    return jax.tree.leaves(flags)


def _split(state, shared: list[bool]) -> tuple[list, list]:
    """(per-job leaves, shared leaves) of a train state."""
    leaves = jax.tree.leaves(state)
    return ([x for x, s in zip(leaves, shared) if not s], [x for x, s in zip(leaves, shared) if s])


def _merge(treedef, shared: list[bool], per_job: list, common: list):
    per_job, common = iter(per_job), iter(common)
    return jax.tree.unflatten(treedef, [next(common) if s else next(per_job) for s in shared])


def _init_program(program: Program, mesh: Mesh):
    """``init`` over a job axis: jit, on several devices ``shard_map`` over the mesh (keys,
    hyperparameters and the jobs' warm-start params split along ``AXIS``)."""
    # The jobs' networks are drawn one after another (lax.map): a vmapped orthogonal init is a
    # batched QR, which deadlocks jaxlib 0.10's CPU LAPACK thread pool. The rest of init (behaviour
    # cloning, the env resets) is vmapped over the jobs, except on Warp, whose FFI takes one vmap
    # level (the envs'): there the jobs are initialised one after another.
    def init(keys, hps, starts):
        if program.backend == "warp":
            return jax.lax.map(lambda a: program.init(*a), (keys, hps, starts))
        starts = jax.lax.map(program.fresh_params, keys) if starts is None else starts
        return jax.vmap(program.init, axis_name=JOB_AXIS)(keys, hps, starts)

    if mesh.devices.size > 1:
        spec = PartitionSpec(AXIS)
        init = jax.shard_map(init, mesh=mesh, in_specs=(spec, spec, spec), out_specs=spec,
                             check_vma=False)
    return jax.jit(init)


def _warm_starts(program: Program, configs: list[TrainConfig], pad_to: int,
                 loaded: dict) -> dict | None:
    """Each job's warm-start params (its ``init_from`` run, read once per run into ``loaded``)
    stacked along the job axis and padded like :func:`_stack_jobs`; None without warm starts."""
    if program.config.init_from is None:
        return None
    padded = configs + [configs[-1]] * (pad_to - len(configs))
    for c in padded:
        if c.init_from not in loaded:
            loaded[c.init_from] = load_warm_start(program, c.init_from)
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]),
                        *[loaded[c.init_from] for c in padded])


def _segment_program(program: Program, mesh: Mesh, treedef, shared: list[bool]):
    """``run_segment`` vmapped over the job axis, on (per-job leaves, shared leaves, hps): the
    shared leaves (:func:`shared_leaves`) are one copy for all jobs. On several devices
    ``shard_map`` over the mesh, each device vmapping its block of jobs (shared leaves
    replicated)."""
    def run_segment(per_job, common, hps):
        state, metrics = program.run_segment(_merge(treedef, shared, per_job, common), hps)
        return (*_split(state, shared), metrics)

    seg = jax.vmap(run_segment, in_axes=(0, None, 0), out_axes=(0, None, 0), axis_name=JOB_AXIS)
    if mesh.devices.size > 1:
        spec = PartitionSpec(AXIS)
        # check_vma=False: the per-device program is the unchanged single-device training program
        # and has no collectives, so there is nothing for the varying-axes type check to verify
        # (and MJX / Warp custom calls need not carry its rules).
        seg = jax.shard_map(seg, mesh=mesh, in_specs=(spec, PartitionSpec(), spec),
                            out_specs=(spec, PartitionSpec(), spec), check_vma=False)
    return jax.jit(seg)


def sweep(config: TrainConfig, grid: Mapping[Any, Sequence[Any]], *, devices=None,
          chunk_size: int | None = None, progress: bool = True, out_dir: str | None = None,
          job_slice: tuple[int, int] | None = None, keep_params: bool = False,
          time_limit_s: float | None = None) -> SweepResult:
    """Runs every grid point (see the module docstring) and returns one row per job, in grid order.

    ``chunk_size`` caps the jobs per compiled call (to fit device memory); each chunk is padded
    to a multiple of the device count, so a ``chunk_size`` that is a multiple of it wastes no
    work. ``job_slice=(i, n)`` runs only the i-th of n contiguous blocks of the grid's jobs
    (see :func:`slice_jobs`); the result then holds only those jobs' rows. ``keep_params`` keeps
    each job's final policy, value and normalisers (``SweepResult.params``, in row order) for
    evaluation with ``Program(result.configs[j]).act``. With ``init_from`` each job starts from the
    params of its own source run (:func:`walkerjax.train.load_warm_start`); jobs that differ
    only in ``init_from`` (a grid axis over it) share one compiled, vmapped program. ``time_limit_s``
    (seconds from the call, compile included) stops a sweep before a segment that would end past
    it, judged by the duration of the segment just run (a chunk runs at least one): the jobs of that
    chunk keep what they learned so far (their rows report the env steps they did; schedules stay
    where they were) and chunks not yet begun are left out of the result. With ``algo="bc"``
    each job is only the behaviour cloning (run in the compiled init, whose time then counts as
    compile time); its metrics are the BC curves and its row holds ``final_bc_test_loss`` and
    ``bc_test_r2`` (mean over action dimensions) instead of returns. With ``eval_every`` (best-on-eval,
    :class:`walkerjax.best_on_eval.JobsOnEval`) the jobs of a chunk are evaluated side by side
    before training, every ``eval_every`` segments and after the last one run; the result holds
    each job's evaluations (``evals``) and, with ``keep_params``, its best params
    (``best_params``), and each row its best evaluation (``best_eval_*``). On a GPU a chunk of
    several jobs per device does not run on MuJoCo Warp (:func:`_physics_for_jobs`).

    Several devices on one host: ``devices=None`` (the default) uses all of
    ``jax.local_devices()``; pass ``jax.local_devices()[:k]`` for fewer. A list of one device
    runs exactly the unsharded single-device program on that device.

    Several hosts, one sweep: call ``jax.distributed.initialize()`` on every host, then run the
    same ``sweep(config, grid, devices=jax.devices())`` on each. The mesh then spans all hosts'
    devices; each process builds and computes only its addressable shards of the job axis, the
    metrics are gathered to every process with
    ``jax.experimental.multihost_utils.process_allgather`` after each segment, and every
    process returns the full result (only process 0 prints progress and writes ``out_dir``).
    Several hosts, independent sweeps (no coordination): run ``job_slice=(i, n)`` on host i
    of n, each with its own ``out_dir``, and concatenate the rows.
    """
    t_start = time.perf_counter()
    all_jobs = expand_grid(config, grid)
    jobs = [all_jobs[i] for i in slice_jobs(len(all_jobs), job_slice)]
    if not jobs:
        raise ValueError(f"job_slice={job_slice} of {len(all_jobs)} jobs selects no jobs")
    tracked = sorted({c.logger for _, c in jobs} - {"none"})
    if tracked:
        raise ConfigError(f"TrainConfig.logger={tracked[0]!r} is invalid for a sweep: loggers are "
                          "for train() runs (a sweep writes sweep.csv and sweep.json); set "
                          "logger='none'")
    if time_limit_s is not None and not time_limit_s >= 0:
        raise ValueError(f"time_limit_s must be a number of seconds >= 0 or None, got {time_limit_s!r}")
    if chunk_size is not None and chunk_size < 0:
        raise ValueError(f"chunk_size must be a positive integer or None, got {chunk_size!r}")
    mesh = _mesh(devices)
    n_dev = mesh.devices.size
    lead = not mesh.is_multi_process or jax.process_index() == 0
    progress = progress and lead
    groups: dict[tuple, list[int]] = {}
    for i, (_, cfg) in enumerate(jobs):
        groups.setdefault(cfg.program_key(), []).append(i)

    per_job_metrics: list[dict | None] = [None] * len(jobs)
    per_job_params: list[dict | None] = [None] * len(jobs)
    per_job_evals: list[tuple[JobsOnEval, int] | None] = [None] * len(jobs)  # (evaluator, index)
    compile_s, run_s, run_steps = 0.0, 0.0, 0
    backends: set[str] = set()

    def out_of_time(ahead: float = 0.0) -> bool:
        return time_limit_s is not None and time.perf_counter() - t_start + ahead > time_limit_s

    for g, idx in enumerate(groups.values()):
        size = chunk_size or len(idx)
        per_device = -(-min(size, len(idx)) // n_dev)     # jobs per device in a chunk
        first = _physics_for_jobs(jobs[idx[0]][1], per_device)
        if first.backend != jobs[idx[0]][1].backend:     # what they run on, also when evaluated
            for i in idx:
                jobs[i] = (jobs[i][0], jobs[i][1].replace(backend=first.backend))
        # MuJoCo Warp's shared buffers hold every world of a device's jobs
        worlds = per_device * first.num_envs
        program = Program(first, warp_worlds=worlds)
        where = (tuple(d.id for d in mesh.devices.flat), worlds)   # what else the programs depend on
        backends.add(program.backend)
        init_fn = _init_program(program, mesh)
        loaded: dict[str, dict] = {}     # init_from -> its params
        compiled: dict[int, list] = {}   # padded chunk size -> [init, segment, shared, treedef]
        for start in range(0, len(idx), size):
            if out_of_time() and any(m is not None for m in per_job_metrics):
                break       # (the first chunk always runs, at least one segment)
            chunk = idx[start:start + size]
            padded = -(-len(chunk) // n_dev) * n_dev
            configs = [jobs[i][1] for i in chunk]
            keys, hps, warm = _place((*_stack_jobs(configs, padded),
                                      _warm_starts(program, configs, padded, loaded)), mesh)
            t = time.perf_counter()
            bc_only = program.config.algo == "bc"
            if padded not in compiled:
                init, _ = compile_once(program, init_fn, keys, hps, warm, name="sweep init",
                                       extra=where)
                state, bc = init(keys, hps, warm)
                compiled[padded] = [init, None, shared_leaves(state), jax.tree.structure(state)]
            else:
                state, bc = compiled[padded][0](keys, hps, warm)
            _, seg, shared, treedef = compiled[padded]
            per_job, common = _split(state, shared)
            common = [x[0] for x in common]            # the first job's copy serves all jobs
            if seg is None and not bc_only:
                seg, _ = compile_once(program, _segment_program(program, mesh, treedef, shared),
                                      per_job, common, hps, name="sweep segment", extra=where)
                compiled[padded][1] = seg
            compile_s += time.perf_counter() - t
            c0 = program.config
            if bc_only:      # behaviour cloning happens inside init: its metrics are the job's
                bc = {k: v[:len(chunk)] for k, v in _to_host(bc).items()}
                _store(chunk, bc, _to_host(program.params(state)) if keep_params else None,
                       per_job_metrics, per_job_params)
                continue
            printer = ProgressPrinter(c0.iterations * c0.batch_size, enabled=progress)
            history = []
            evals = JobsOnEval(program, len(chunk)) if c0.eval_every else None

            def evaluate(segment: int, env_steps) -> None:    # best-on-eval, every eval_every
                state = _merge(treedef, shared, per_job, common)
                params = _to_host(program.params(state))
                evals(segment, env_steps, [jax.tree.map(lambda x, j=j: x[j], params)
                                           for j in range(len(chunk))])
                if progress:
                    print(f"[walkerjax] sweep: eval after segment {segment}: returns "
                          + " ".join(f"{e[-1]['mean_return']:.1f}" for e in evals.evals),
                          file=sys.stderr, flush=True)

            if evals:
                evaluate(0, [0] * len(chunk))
            for s in range(c0.num_segments):
                t = time.perf_counter()
                per_job, common, m = seg(per_job, common, hps)
                m = {k: v[:len(chunk)] for k, v in _to_host(m).items()}   # padding dropped here
                m = program.with_env_steps(m)
                dt = time.perf_counter() - t
                run_s += dt
                steps = program.iterations_per_segment * c0.batch_size * len(chunk)
                run_steps += steps
                history.append(m)
                if progress:
                    print(f"group {g + 1}/{len(groups)} jobs {start + 1}-{start + len(chunk)} of "
                          f"{len(idx)}:", end=" ", file=sys.stderr, flush=True)
                    printer.update({"env_steps": int(m["env_steps"][0, -1]),
                                    "steps_per_second": steps / dt,
                                    **_progress(m, program.env.unwrapped.info_metrics)})
                ahead = dt + (evals.seconds if evals else 0.0)
                stop = out_of_time(ahead=ahead) and s + 1 < c0.num_segments
                if evals and (stop or (s + 1) % c0.eval_every == 0 or s + 1 == c0.num_segments):
                    evaluate(s + 1, m["env_steps"][:, -1])
                if stop:
                    print(f"[walkerjax] sweep: another segment of {dt:.0f} s would pass the time "
                          f"limit of {time_limit_s:.0f} s; stopping after segment {s + 1} of "
                          f"{c0.num_segments}", file=sys.stderr, flush=True)
                    break
            full = {k: np.concatenate([h[k] for h in history], axis=1) for k in history[0]}
            state = _merge(treedef, shared, per_job, common)   # params are all per-job leaves
            _store(chunk, full, _to_host(program.params(state)) if keep_params else None,
                   per_job_metrics, per_job_params)
            for j, job in enumerate(chunk):
                per_job_evals[job] = (evals, j) if evals else None
            if out_dir and lead and any(m is None for m in per_job_metrics):
                # the jobs finished so far, so a failure later in the sweep keeps them
                save(_result(jobs, per_job_metrics, per_job_params, per_job_evals, keep_params,
                             compile_s, t_start, run_steps, run_s, len(groups), backends),
                     Path(out_dir), grid)

    result = _result(jobs, per_job_metrics, per_job_params, per_job_evals, keep_params,
                     compile_s, t_start, run_steps, run_s, len(groups), backends)
    if out_dir and lead:
        save(result, Path(out_dir), grid)
    return result


WARP_SWEEPS_VAR = "WALKERJAX_WARP_SWEEPS"


def _warp_jobs_run_here() -> bool:
    """Whether several jobs can share MuJoCo Warp's worlds on this machine: on Warp's CPU device
    (tests/test_warp_backend.py); on CUDA only without Warp's CUDA-graph capture
    (``$WALKERJAX_WARP_GRAPH_MODE=NONE``): with MJX's default capture (``WARP``) the sweep's init
    ended in CUDA_ERROR_ILLEGAL_ADDRESS (4 jobs x 1,024 envs, one H100, 2026-12-23) or hung
    (2 x 8, one H200, 2026-12-24), while ``NONE`` ran a 2 x 8 sweep whose curves follow the job
    alone (same H200; ``benchmarks/warp_gpu_check.py --graph-mode NONE``).
    ``$WALKERJAX_WARP_SWEEPS=1`` allows them with any mode, to check a fix."""
    if jax.default_backend() != "gpu" or os.environ.get(WARP_SWEEPS_VAR) == "1":
        return True
    return warp_graph_mode_name() == "NONE"


def _physics_for_jobs(config: TrainConfig, jobs: int) -> TrainConfig:
    """``config`` with the backend its ``jobs`` jobs per device run on: ``"auto"`` that would pick
    MuJoCo Warp for several jobs where they cannot share its worlds picks MJX-JAX instead; an
    explicit ``backend="warp"`` there is a :class:`ConfigError` that says what to do."""
    if jobs < 2 or _warp_jobs_run_here():
        return config
    backend = resolve_backend(config.env, config.backend, **config.env_overrides)
    if backend != "warp":
        return config
    if config.backend == "auto":
        return config.replace(backend="jax")
    raise ConfigError(f"backend='warp' is invalid for a sweep of {jobs} jobs per device on a GPU "
                      "with MuJoCo Warp's CUDA-graph capture: several jobs sharing its worlds "
                      "crash or hang on CUDA (in the sweep's init). Set "
                      "backend='jax' (or 'auto', which picks it here), set "
                      f"{WARP_GRAPH_MODE_VAR}=NONE to run Warp without the capture, "
                      "or train the jobs one by one with train()")


def _store(chunk, metrics, params, per_job_metrics, per_job_params) -> None:
    """Files a finished chunk's per-job metrics (and params, when kept) under the jobs' indices."""
    for j, job in enumerate(chunk):
        per_job_metrics[job] = {k: v[j] for k, v in metrics.items()}
        if params is not None:
            per_job_params[job] = jax.tree.map(lambda x, j=j: x[j], params)


def _result(jobs, per_job_metrics, per_job_params, per_job_evals, keep_params, compile_s,
            t_start, run_steps, run_s, programs, backends) -> SweepResult:
    """The SweepResult of the jobs with metrics (all of them once the sweep is done)."""
    done = [i for i, m in enumerate(per_job_metrics) if m is not None]
    evaluated = [per_job_evals[i] for i in done]
    with_evals = bool(done) and all(e is not None for e in evaluated)
    rows = []
    for i, ev in zip(done, evaluated):
        m = per_job_metrics[i]
        row = dict(jobs[i][0])
        if "env_steps" in m:
            row.update({name: float(m[src][-1]) for name, src in FINAL_KEYS.items()})
            row["env_steps"] = int(m["env_steps"][-1])
        else:       # algo="bc" (cloning happens in init): the held-out fit of the cloned policy
            row.update({"final_bc_test_loss": float(m["bc_test_loss"][-1]),
                        "bc_test_r2": float(np.mean(m["bc_test_r2"]))})
        if ev is not None:
            best = best_of(ev[0].evals[ev[1]])
            row.update({"best_eval_return": best["mean_return"],
                        "best_eval_segment": best["segment"],
                        "best_eval_env_steps": best["env_steps"]})
        rows.append(row)
    return SweepResult(rows, [per_job_metrics[i] for i in done], [jobs[i][1] for i in done],
                       compile_s, time.perf_counter() - t_start,
                       run_steps / run_s if run_s else float("nan"), programs,
                       [per_job_params[i] for i in done] if keep_params else None,
                       tuple(sorted(backends)),
                       [ev.evals[j] for ev, j in evaluated] if with_evals else None,
                       [ev.best_params[j] for ev, j in evaluated]
                       if with_evals and keep_params else None)


def _progress(m: dict, info_metrics: tuple[str, ...] = (), max_jobs: int = 16) -> dict:
    """A segment's progress-line figures: the jobs' mean return and distance (and the env's
    ``info_metrics``) at its last iteration and, for a chunk of at most ``max_jobs`` jobs, each
    job's mean return over it.
    NaN (no finished episode yet) stays NaN, without numpy's empty-slice warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        info = {"episode_return": float(np.nanmean(m["episode_return"][:, -1])),
                "episode_distance": float(np.nanmean(m["episode_distance"][:, -1]))}
        info["info_metrics"] = {k: float(np.mean(m[k][:, -1])) for k in info_metrics}
        if m["episode_return"].shape[0] <= max_jobs:
            info["job_returns"] = np.nanmean(m["episode_return"], axis=1).tolist()
    return info


def save(result: SweepResult, out: Path, grid: Mapping[Any, Sequence[Any]]) -> None:
    """Writes ``sweep.csv``, ``sweep.json`` (rows, timing, versions) and ``sweep.png``."""
    out.mkdir(parents=True, exist_ok=True)
    keys = list(result.rows[0])
    with open(out / "sweep.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(result.rows)
    meta = {"rows": result.rows, "compile_seconds": result.compile_seconds,
            "wall_seconds": result.wall_seconds, "steps_per_second": result.steps_per_second,
            "programs": result.programs,
            "grid": {"+".join(k) if isinstance(k, tuple) else k: [list(p) if isinstance(k, tuple)
                                                                  else p for p in v]
                     for k, v in grid.items()},
            **({"evals": result.evals} if result.evals is not None else {}),
            "base_config": result.configs[0].to_dict(),
            "run_info": dict(run_info(), physics_backend=", ".join(result.physics_backends))}
    write_json(out / "sweep.json", meta, default=str)
    plot(result.rows, grid, out / "sweep.png",
         metric="final_return" if "final_return" in keys else "bc_test_r2")


def plot(rows: list[dict], grid: Mapping[Any, Sequence[Any]], path: Path, metric: str = "final_return"):
    """Mean +- std of ``metric`` over the other axes (seeds included) against each grid axis."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fields = {k: list(dict.fromkeys(v)) for k, v in grid_axes(grid).items()}
    axes = [k for k in fields if k != "seed" and len(fields[k]) > 1] or list(fields)
    fig, ax = plt.subplots(1, len(axes), figsize=(4.2 * len(axes), 3.4), squeeze=False)
    for a, name in zip(ax[0], axes):
        values = fields[name]
        stats = [np.array([r[metric] for r in rows if r[name] == v], float) for v in values]
        with warnings.catch_warnings():          # a value whose jobs all have NaN: no point
            warnings.simplefilter("ignore", RuntimeWarning)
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

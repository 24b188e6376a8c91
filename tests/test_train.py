"""End-to-end training: determinism, sweep == single runs, static-axis grouping, metric sanity,
behaviour cloning, TRPO, checkpoints and resume, reward normalisation, the clip-epsilon schedule,
warm starts (``init_from``) and 64-bit step counts.

Every test here uses one tiny static configuration (``TINY``) or a one-field variant of it,
through module-scoped fixtures, on native MuJoCo physics (``backend="mujoco"``): what is tested is
the learner, which is the same program on every backend, and its CPU compile takes a third of the
MJX one's (5 vs 11 min for this file, cold). MJX training is covered by the sled env's tests
(``test_custom_env_docs.py``, ``test_sweep_sharding.py``) and ``test_nonfinite.py``. The
persistent compilation cache (``tests/conftest.py``) shares the compiled programs between the
fixtures and with ``tests/test_cli_train.py``, which sets the same fields on the command line.
Compiled programs: PPO init + segment (shared by every PPO ``train`` call; the BC-seeded init is
the same program as ``algo="bc"``), the 2-job vmapped sweep program of ``TINY`` (shared with the
CLI sweep) and of its ``policy_hidden=(8,)`` variant, BC init, TRPO init + segment,
reward-normalised PPO (``NORM``) init + segment, its warm-started transfer (``warm_config``)
init + segment + rollout and 2-job sweep, and the PPO update alone (twice: the clip-epsilon
schedule and the does-it-learn check). The sweep fixture counts XLA compilations with a
``jax.monitoring`` listener.
"""

from __future__ import annotations

import collections
import contextlib
import csv
import importlib
import json
import math
import shutil
import types
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from walkerjax import checkpoint as ckpt
from walkerjax import normalization, rollout
from walkerjax.algos import base, ppo
from walkerjax.algos.ppo import PPOBatch
from walkerjax.config import ConfigError, TrainConfig
from walkerjax.config_io import from_dict
from walkerjax.envs.wrappers import step_batch
from walkerjax.sweep import sweep
from walkerjax.train import WarmStartError, load_run, load_warm_start, train
from walkerjax.training import PARAM_KEYS, Program, TrainState

train_module = importlib.import_module("walkerjax.train")   # walkerjax.train is the function

# Keep in sync with tests/test_cli_train.py (same static config -> same compiled programs).
TINY = dict(env="passive_walker", backend="mujoco", algo="ppo", total_steps=1024, num_envs=8,
            rollout_length=8, epochs=2, minibatches=2, segments=2, policy_hidden=(16, 16),
            value_hidden=(16, 16), episode_seconds=1.0, env_overrides={"ctrl_hz": 50}, lr_schedule="cosine",
            beta0=0.5, beta_decay=0.5,
            bc_steps=2048, bc_epochs=3, bc_batch_size=64, bc_learning_rate=1e-2)
BASE = TrainConfig(**TINY)
ITERS = 16                     # 1024 steps / (8 envs x 8 steps), in 2 segments of 8
EPISODE_STEPS = 50             # 1 s at 50 Hz control (long enough for BC data to hold steps)
METRIC_KEYS = ("env_steps", "episode_return", "episode_length", "episode_distance",
               "policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction",
               "imitation_loss", "imitation_weight", "ent_coef", "clip_eps", "learning_rate",
               "rollout_reward", "episodes_completed")
RUN_FILES = ("config.json", "run_info.json", "metrics.csv", "learning_curve.png", "result.json")


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def assert_trees_equal(a, b):
    la, lb = _leaves(a), _leaves(b)
    assert len(la) == len(lb) and la
    for x, y in zip(la, lb):
        np.testing.assert_array_equal(x, y)


def trees_equal(a, b) -> bool:
    return all(np.array_equal(x, y, equal_nan=True) for x, y in zip(_leaves(a), _leaves(b)))


def assert_metrics_equal(a: dict, b: dict):
    assert set(a) == set(b) and a
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


# --- fixtures: one call per distinct run -------------------------------------------------------
@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("run")


@pytest.fixture(scope="module")
def base_run(run_dir):
    """The reference run: seed 0, checkpointed into ``run_dir``."""
    return train(BASE.replace(out_dir=str(run_dir)), progress=False)


@pytest.fixture(scope="module")
def base_again():
    """The same config and seed again, without an out_dir (so no checkpoint files)."""
    return train(BASE, progress=False)


@pytest.fixture(scope="module")
def other_run():
    return train(BASE.replace(seed=1, learning_rate=1e-3), progress=False)


SWEEP_GRID = {"policy_hidden": [(16, 16), (8,)], "seed": [0, 1], "learning_rate": [1e-3, 3e-4]}


@contextlib.contextmanager
def counting_compiles():
    """A Counter of the XLA compilations (by program name) run inside the block; it counts every
    compile, persistent-cache hits included."""
    compiles = collections.Counter()

    def on_duration(event, seconds, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles[kwargs.get("fun_name")] += 1

    jax.monitoring.register_event_duration_secs_listener(on_duration)
    try:
        yield compiles
    finally:
        jax.monitoring.unregister_event_duration_listener(on_duration)


@pytest.fixture(scope="module")
def sweep_saves(tmp_path_factory):
    """The sweep of SWEEP_GRID with an out_dir, the jobs each of its saves wrote, and the XLA
    compilations it ran (a Counter of program names)."""
    sweep_module = importlib.import_module("walkerjax.sweep")   # walkerjax.sweep is the function
    saves, real_save = [], sweep_module.save

    def recording_save(result, out, grid):
        saves.append([dict(r) for r in result.rows])
        real_save(result, out, grid)

    with counting_compiles() as compiles, pytest.MonkeyPatch.context() as mp:
        mp.setattr(sweep_module, "save", recording_save)
        mp.setattr(train_module, "_PROGRAMS", {})   # none from earlier tests of this process
        # chunk_size=2: each compiled call vmaps 2 jobs, the same program as the CLI's 2-seed
        # sweep.
        result = sweep(BASE, SWEEP_GRID, chunk_size=2, progress=False,
                       out_dir=str(tmp_path_factory.mktemp("sweep")))
    return result, saves, compiles


@pytest.fixture(scope="module")
def sweep_result(sweep_saves):
    return sweep_saves[0]


def _job(res, **point) -> int:
    hits = [i for i, row in enumerate(res.rows) if all(row[k] == v for k, v in point.items())]
    assert len(hits) == 1, (point, res.rows)
    return hits[0]


@pytest.fixture(scope="module")
def bc_run():
    return train(BASE.replace(algo="bc"), progress=False)


@pytest.fixture(scope="module")
def bc_init_run():
    return train(BASE.replace(bc_init=True, freeze_obs_stats=True), progress=False)


@pytest.fixture(scope="module")
def trpo_run():
    return train(BASE.replace(algo="trpo", lr_schedule="linear", max_kl=0.01, beta0=0.0), progress=False)


# --- (a) determinism ---------------------------------------------------------------------------
def test_same_seed_is_bit_identical(base_run, base_again, other_run):
    assert_metrics_equal(base_run.metrics, base_again.metrics)
    assert_trees_equal(base_run.params, base_again.params)
    # ... and the comparison can tell runs apart: another seed/learning rate differs.
    assert not trees_equal(base_run.params["policy"], other_run.params["policy"])
    assert not np.array_equal(base_run.metrics["policy_loss"], other_run.metrics["policy_loss"])



def test_train_again_with_the_same_static_settings_compiles_nothing(monkeypatch):
    """train() keeps its compiled programs: another seed and learning rate compile nothing at all
    and give exactly what a freshly compiled program gives."""
    monkeypatch.setattr(train_module, "_PROGRAMS", {})
    with counting_compiles() as first:
        train(BASE.replace(seed=2), progress=False)
    other = BASE.replace(seed=3, learning_rate=1e-3)
    with counting_compiles() as again:
        reused = train(other, progress=False)
    assert first["jit(init)"] == first["jit(run_segment)"] == 1, first
    assert not again, again
    assert reused.compile_seconds == 0
    monkeypatch.setattr(train_module, "_PROGRAMS", {})
    fresh = train(other, progress=False)
    assert fresh.compile_seconds > 0
    assert_metrics_equal(reused.metrics, fresh.metrics)
    assert_trees_equal(reused.params, fresh.params)

# --- (b) sweep == train ------------------------------------------------------------------------
@pytest.mark.parametrize("seed, lr, which", [(0, 3e-4, "base_run"), (1, 1e-3, "other_run")])
def test_sweep_rows_match_single_runs(sweep_result, seed, lr, which, request):
    single = request.getfixturevalue(which)
    assert (single.config.seed, single.config.learning_rate) == (seed, lr)
    j = _job(sweep_result, policy_hidden=(16, 16), seed=seed, learning_rate=lr)
    m, row = sweep_result.metrics[j], sweep_result.rows[j]
    assert sweep_result.configs[j].static_key() == single.config.static_key()
    for k in ("episode_return", "episode_length", "rollout_reward", "learning_rate",
              "imitation_weight"):
        assert m[k].shape == (ITERS,), k
        np.testing.assert_allclose(m[k], single.metrics[k], rtol=1e-4, atol=1e-6, err_msg=k)
    # batched and single matmuls round differently, and the updates carry it on: on one 2-core
    # machine the losses of iterations 4-16 differed by up to 9e-4 relative (value loss) and
    # 4e-6 absolute (policy loss, a mean of +-advantages near 0, on losses of 1e-3..1e-2)
    for k in ("policy_loss", "value_loss", "approx_kl"):
        scale = np.abs(single.metrics[k]).max()
        np.testing.assert_allclose(m[k], single.metrics[k], rtol=3e-3, atol=3e-3 * scale,
                                   err_msg=k)
    np.testing.assert_array_equal(m["env_steps"], single.metrics["env_steps"])
    assert row["env_steps"] == single.metrics["env_steps"][-1] == BASE.iterations * BASE.batch_size
    assert math.isclose(row["final_return"], single.final_return, rel_tol=1e-4, abs_tol=1e-6)
    assert row["final_return"] == float(m["episode_return"][-1])
    assert row["final_distance"] == float(m["episode_distance"][-1])


def test_sweep_jobs_use_their_own_hyperparameters(sweep_result):
    """The vmapped axis really carries each job's values (not the first job's)."""
    a = sweep_result.metrics[_job(sweep_result, policy_hidden=(16, 16), seed=0, learning_rate=1e-3)]
    b = sweep_result.metrics[_job(sweep_result, policy_hidden=(16, 16), seed=0, learning_rate=3e-4)]
    c = sweep_result.metrics[_job(sweep_result, policy_hidden=(16, 16), seed=1, learning_rate=3e-4)]
    assert a["learning_rate"][0] == np.float32(1e-3) and b["learning_rate"][0] == np.float32(3e-4)
    assert not np.allclose(a["policy_loss"], b["policy_loss"])      # learning rate differs
    assert not np.allclose(b["rollout_reward"], c["rollout_reward"])  # seed differs


# --- (c) static axes ---------------------------------------------------------------------------
def test_static_axis_gives_one_program_per_static_config(sweep_saves):
    sweep_result, _, compiles = sweep_saves
    assert len(sweep_result.rows) == len(sweep_result.configs) == len(sweep_result.metrics) == 8
    # XLA compiled one init and one segment program per static config (2), though 4 chunks of 2
    # jobs ran: each group's second chunk reused its programs
    assert compiles["jit(init)"] == compiles["jit(run_segment)"] == 2, compiles
    assert sweep_result.programs == 2 and sweep_result.physics_backends == ("mujoco",)
    assert len({c.static_key() for c in sweep_result.configs}) == 2
    for row, cfg in zip(sweep_result.rows, sweep_result.configs):
        assert cfg.policy_hidden == row["policy_hidden"]
        assert (cfg.seed, cfg.learning_rate) == (row["seed"], row["learning_rate"])
        assert row["env_steps"] == 1024
    # the small-network group ran its own program: same seed and learning rate, other results
    big = sweep_result.metrics[_job(sweep_result, policy_hidden=(16, 16), seed=0, learning_rate=1e-3)]
    small = sweep_result.metrics[_job(sweep_result, policy_hidden=(8,), seed=0, learning_rate=1e-3)]
    assert not np.allclose(big["policy_loss"], small["policy_loss"])


def test_sweep_again_with_the_same_static_settings_compiles_nothing(monkeypatch):
    """A second sweep of the same static configuration (other seeds and learning rates) reuses
    the first one's compiled programs, with the results of a fresh compile, bit for bit."""
    monkeypatch.setattr(train_module, "_PROGRAMS", {})
    small = BASE.replace(policy_hidden=(8,))
    sweep(small, {"seed": [0, 1]}, progress=False)
    grid = {"seed": [4, 5], "learning_rate": [1e-3]}
    with counting_compiles() as again:
        reused = sweep(small, grid, progress=False)
    assert not again, again
    monkeypatch.setattr(train_module, "_PROGRAMS", {})
    with counting_compiles() as fresh_compiles:
        fresh = sweep(small, grid, progress=False)
    assert fresh_compiles["jit(init)"] == fresh_compiles["jit(run_segment)"] == 1, fresh_compiles
    assert reused.rows == fresh.rows
    for a, b in zip(reused.metrics, fresh.metrics, strict=True):
        assert_metrics_equal(a, b)


def test_sweep_saves_each_chunks_jobs_as_they_finish(sweep_saves):
    """A failure late in a sweep keeps what was computed: after each 2-job chunk the rows so far
    are on disk; the last save is the full result."""
    result, saves, _ = sweep_saves
    assert [len(rows) for rows in saves] == [2, 4, 6, 8]
    for rows in saves[:-1]:
        assert rows == [r for r in result.rows if r in rows]      # finished jobs, final values
    assert saves[-1] == result.rows


def test_sweep_time_limit_stops_after_the_current_segment(sweep_result):
    """A budget already spent: the first chunk runs one of its 2 segments and keeps its params
    and metrics so far (they equal the full run's first half), the other chunks are left out."""
    res = sweep(BASE, SWEEP_GRID, chunk_size=2, progress=False, keep_params=True, time_limit_s=0)
    assert len(res.rows) == 2 and all(r["env_steps"] == 512 for r in res.rows)
    for row, m in zip(res.rows, res.metrics):
        full = sweep_result.metrics[_job(sweep_result, **{k: row[k] for k in SWEEP_GRID})]
        assert m["episode_return"].shape == (ITERS // 2,)
        np.testing.assert_allclose(m["policy_loss"], full["policy_loss"][:ITERS // 2], rtol=1e-5)
    assert res.params is not None and len(res.params) == 2
    with pytest.raises(ValueError, match="time_limit_s must be"):
        sweep(BASE, SWEEP_GRID, time_limit_s=-1.0)


@pytest.mark.parametrize("limit,segments", [(15.0, 1), (25.0, 2)])
def test_sweep_time_limit_does_not_start_a_segment_that_would_end_past_it(monkeypatch, limit,
                                                                          segments):
    """On a clock where each segment takes 10 s and nothing else takes time, a 15 s budget stops
    after the first of the 2 segments (a second would end at 20 s, though only 10 s are spent
    when it would start); 25 s runs both."""
    sweep_module = importlib.import_module("walkerjax.sweep")   # the package exports sweep()
    clock = [0.0]
    monkeypatch.setattr(sweep_module, "time", types.SimpleNamespace(perf_counter=lambda: clock[0]))
    real_compile_once = sweep_module.compile_once

    def compile_once(program, fn, *args, name, **kw):
        compiled, info = real_compile_once(program, fn, *args, name=name, **kw)
        if name != "sweep segment":
            return compiled, info

        def timed_segment(*a):
            clock[0] += 10.0
            return compiled(*a)
        return timed_segment, info

    monkeypatch.setattr(sweep_module, "compile_once", compile_once)
    res = sweep(BASE, {"seed": [0]}, progress=False, time_limit_s=limit)
    assert res.rows[0]["env_steps"] == 512 * segments


def test_sweep_of_several_jobs_keeps_off_warp_where_its_jobs_cannot_share_the_worlds(monkeypatch):
    """On a GPU (simulated here) several jobs on MuJoCo Warp crashed: "auto" then picks MJX-JAX
    for them, an explicit backend="warp" is refused before anything compiles; one job, or Warp's
    CPU device (this machine), is left as asked."""
    sweep_module = importlib.import_module("walkerjax.sweep")
    auto, warp = BASE.replace(backend="auto"), BASE.replace(backend="warp")
    assert sweep_module._physics_for_jobs(warp, 2) is warp          # CPU: the Warp CPU device
    monkeypatch.setattr(sweep_module, "_warp_jobs_run_here", lambda: False)
    monkeypatch.setattr(sweep_module, "resolve_backend",
                        lambda env, backend, **kw: "warp" if backend == "auto" else backend)
    assert sweep_module._physics_for_jobs(auto, 2).backend == "jax"
    assert sweep_module._physics_for_jobs(auto, 1) is auto
    assert sweep_module._physics_for_jobs(BASE, 2) is BASE          # backend="mujoco" stays
    with pytest.raises(ConfigError, match="backend='warp' is invalid for a sweep of 2 jobs"):
        sweep(warp, {"seed": [0, 1]}, progress=False)


def test_warp_sweeps_run_on_a_gpu_only_without_the_cuda_graph_capture(monkeypatch):
    """On CUDA (simulated) several jobs share MuJoCo Warp's worlds only with the graph mode that
    ran there (NONE) or with the diagnostic override; MJX's default capture is refused."""
    sweep_module = importlib.import_module("walkerjax.sweep")
    for var in (sweep_module.WARP_GRAPH_MODE_VAR, sweep_module.WARP_SWEEPS_VAR):
        monkeypatch.delenv(var, raising=False)
    assert sweep_module._warp_jobs_run_here()                       # this CPU: Warp's CPU device
    monkeypatch.setattr(sweep_module.jax, "default_backend", lambda: "gpu")
    assert not sweep_module._warp_jobs_run_here()
    for mode, runs in (("WARP", False), ("none", True), (" NONE ", True), ("JAX", False)):
        monkeypatch.setenv(sweep_module.WARP_GRAPH_MODE_VAR, mode)
        assert sweep_module._warp_jobs_run_here() is runs, mode
    monkeypatch.setenv(sweep_module.WARP_GRAPH_MODE_VAR, "WARP")
    monkeypatch.setenv(sweep_module.WARP_SWEEPS_VAR, "1")
    assert sweep_module._warp_jobs_run_here()
    monkeypatch.delenv(sweep_module.WARP_SWEEPS_VAR)
    with pytest.raises(ConfigError, match="WALKERJAX_WARP_GRAPH_MODE=NONE"):
        sweep_module._physics_for_jobs(BASE.replace(backend="warp"), 2)


def test_sweep_best_on_eval_keeps_each_jobs_best_params():
    """eval_every=1 in a sweep: every job is evaluated before training and after each segment on
    the courses of reset seed 1000, as train() evaluates the same job alone, and the params kept
    as its best score that evaluation again."""
    from walkerjax.best_on_eval import EVAL_SEED
    cfg = BASE.replace(eval_every=1, eval_episodes=3)
    res = sweep(cfg, {"seed": [0, 1]}, progress=False, keep_params=True)
    for row, evals in zip(res.rows, res.evals):
        assert [e["segment"] for e in evals] == [0, 1, 2]
        assert [e["env_steps"] for e in evals] == [0, 512, 1024]
        best = max(evals, key=lambda e: e["mean_return"])
        assert (row["best_eval_return"], row["best_eval_segment"]) == (best["mean_return"],
                                                                     best["segment"])
    assert res.evals[0] != res.evals[1]
    seeds = [EVAL_SEED] * 2
    final = res.evaluate(seeds=seeds, episodes=3)
    again = res.evaluate(seeds=seeds, episodes=3, which="best")
    for j in range(2):
        assert final[j]["mean_return"] == pytest.approx(res.evals[j][-1]["mean_return"], abs=1e-9)
        assert again[j]["mean_return"] == pytest.approx(res.rows[j]["best_eval_return"], abs=1e-9)
    # the same job alone (one policy in the evaluation instead of two: float rounding only)
    alone = train(cfg.replace(seed=1), progress=False)
    np.testing.assert_allclose([e["mean_return"] for e in alone.evals],
                               [e["mean_return"] for e in res.evals[1]], rtol=1e-4, atol=1e-4)
    with pytest.raises(ValueError, match="eval_every"):
        sweep(BASE, {"seed": [0]}, progress=False, keep_params=True).evaluate(which="best")


# --- (d) metric sanity -------------------------------------------------------------------------
def test_metrics_follow_the_schedules(base_run):
    m, c = base_run.metrics, base_run.config
    assert c.iterations == ITERS and c.num_segments == 2
    for k in METRIC_KEYS:
        assert k in m and m[k].shape == (ITERS,), k
    i = np.arange(ITERS)
    np.testing.assert_array_equal(m["env_steps"], (i + 1) * c.batch_size)
    progress = i / ITERS
    # beta(t) = beta0 * max(0, 1 - t / decay): 0.5 at the start, 0 from half-way on
    np.testing.assert_allclose(m["imitation_weight"], 0.5 * np.maximum(0.0, 1.0 - progress / 0.5),
                               rtol=1e-6, atol=1e-7)
    assert m["imitation_weight"][0] == 0.5 and np.all(m["imitation_weight"][ITERS // 2:] == 0)
    # cosine learning rate from 3e-4 to 0
    np.testing.assert_allclose(m["learning_rate"], 3e-4 * 0.5 * (1 + np.cos(np.pi * progress)),
                               rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(m["ent_coef"], 1e-3, rtol=1e-6)        # constant schedule
    np.testing.assert_array_equal(m["clip_eps"], np.float32(0.2))       # constant schedule
    assert m["env_steps"].dtype == np.int64 and "iteration" not in m
    # PPO's approximate KL ((r - 1) - log r >= 0) stays small on these tiny updates
    assert np.all(np.isfinite(m["approx_kl"]))
    assert np.all(m["approx_kl"] >= -1e-6) and np.all(m["approx_kl"] < 0.02)
    for k in ("policy_loss", "value_loss", "entropy", "imitation_loss", "rollout_reward"):
        assert np.all(np.isfinite(m[k])), k
    # episodes of at most 50 steps complete within the first 7 iterations of 8 steps: the return
    # is NaN until the first completion, then finite, and the lengths are at most the limit
    done = m["episodes_completed"] > 0
    assert done.any()
    first = int(np.argmax(done))
    assert first <= EPISODE_STEPS // BASE.rollout_length
    assert np.all(np.isnan(m["episode_return"][:first]))
    assert np.all(np.isfinite(m["episode_return"][first:]))
    assert np.all(m["episode_length"][first:] <= EPISODE_STEPS)
    assert np.all(m["episode_length"][first:] > 0)
    assert base_run.final_return == float(m["episode_return"][-1])
    assert base_run.wall_seconds > base_run.compile_seconds >= 0   # 0: reused (see above)


# --- (e) behaviour cloning ---------------------------------------------------------------------
def test_bc_only_run(bc_run):
    assert bc_run.metrics == {}
    bc = bc_run.bc_metrics
    train_loss, test_loss = np.asarray(bc["bc_train_loss"]), np.asarray(bc["bc_test_loss"])
    assert train_loss.shape == test_loss.shape == (BASE.bc_epochs,)
    assert np.all(np.diff(train_loss) < 0), train_loss
    assert test_loss[-1] < test_loss[0], test_loss
    r2 = np.asarray(bc["bc_test_r2"])
    assert r2.shape == (3,) and np.all(np.isfinite(r2)) and np.all(r2 <= 1.0)
    assert np.all(r2 > 0), r2          # better than predicting each dimension's mean


def test_bc_init_ppo_starts_from_the_bc_policy(bc_init_run, bc_run, base_run):
    # the same seed gives the same behaviour cloning as algo="bc"
    assert set(bc_init_run.bc_metrics) == {"bc_train_loss", "bc_test_loss", "bc_test_r2"}
    for k in bc_run.bc_metrics:
        np.testing.assert_array_equal(bc_init_run.bc_metrics[k], bc_run.bc_metrics[k])
    assert base_run.bc_metrics == {}
    # imitation_loss = |deterministic action - FSM label|^2 on the rollout states: in the first
    # iteration it measures the initial policy, far closer to the expert after BC than from scratch
    first_bc = bc_init_run.metrics["imitation_loss"][0]
    first_scratch = base_run.metrics["imitation_loss"][0]
    assert first_bc < 0.1 * first_scratch, (first_bc, first_scratch)
    assert bc_init_run.metrics["env_steps"][-1] == 1024
    # freeze_obs_stats: the cloned policy keeps the expert data's statistics it was cloned with,
    # while a run without it updates them from every rollout
    assert_trees_equal(bc_init_run.params["obs_stats"], bc_run.params["obs_stats"])
    assert float(base_run.params["obs_stats"].count) >= 1024


def test_bc_sweep_clones_each_job_without_training(bc_run):
    """algo="bc" in a sweep: each job is the behaviour cloning of its own seed and learning rate
    (the same as ``train`` to float rounding: the sweep clones its jobs vmapped, ``train`` one
    alone), no PPO runs, and the rows carry the held-out fit."""
    res = sweep(BASE.replace(algo="bc"), {"seed": [0, 1], "bc_learning_rate": [1e-2, 1e-3]},
                progress=False, keep_params=True)
    single = _job(res, seed=0, bc_learning_rate=1e-2)
    assert set(res.metrics[single]) == {"bc_train_loss", "bc_test_loss", "bc_test_r2"}
    for k, v in bc_run.bc_metrics.items():
        np.testing.assert_allclose(res.metrics[single][k], v, rtol=1e-4, atol=1e-6, err_msg=k)
    for a, b in zip(_leaves(res.params[single]["policy"]), _leaves(bc_run.params["policy"]),
                    strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)      # measured: 2.4e-7
    row = res.rows[single]
    assert "env_steps" not in row and "final_return" not in row
    assert row["final_bc_test_loss"] == pytest.approx(float(bc_run.bc_metrics["bc_test_loss"][-1]),
                                                      rel=1e-4)
    assert row["bc_test_r2"] == pytest.approx(float(np.mean(bc_run.bc_metrics["bc_test_r2"])),
                                              rel=1e-4)
    losses = {(r["seed"], r["bc_learning_rate"]): r["final_bc_test_loss"] for r in res.rows}
    assert len(set(losses.values())) == 4, losses            # every job cloned on its own terms


# --- (f) TRPO ----------------------------------------------------------------------------------
def test_trpo_respects_the_trust_region(trpo_run):
    m, c = trpo_run.metrics, trpo_run.config
    for k in ("kl", "accepted", "backtracks", "improvement", "cg_residual", "value_loss",
              "env_steps", "episode_return", "learning_rate"):
        assert k in m and m[k].shape == (ITERS,), k
    acc = m["accepted"]
    assert set(np.unique(acc)) <= {0.0, 1.0}
    assert acc.sum() >= 1
    ok = acc == 1
    assert np.all(m["kl"][ok] <= c.max_kl * 1.01 + 1e-7), m["kl"]
    assert np.all(m["kl"][ok] >= 0)
    assert np.all(m["improvement"][ok] > 0)
    assert np.all((m["backtracks"] >= 0) & (m["backtracks"] <= c.max_backtracks))
    assert np.all(m["backtracks"] == np.round(m["backtracks"]))
    assert np.all(np.isfinite(m["cg_residual"])) and np.all(np.isfinite(m["value_loss"]))
    # linear learning-rate schedule (of the value function here) from 3e-4 to 0
    np.testing.assert_allclose(m["learning_rate"], 3e-4 * (1 - np.arange(ITERS) / ITERS),
                               rtol=1e-5, atol=1e-9)
    np.testing.assert_array_equal(m["env_steps"], (np.arange(ITERS) + 1) * c.batch_size)


# --- (g) run directory, checkpoints, resume ----------------------------------------------------
def test_run_dir_contents(base_run, run_dir):
    for name in RUN_FILES:
        assert (run_dir / name).is_file() and (run_dir / name).stat().st_size > 0, name
    assert (run_dir / "params").is_dir()
    assert ckpt.latest(run_dir).name == "segment_00002"
    cfg = from_dict(json.loads((run_dir / "config.json").read_text()))
    assert cfg == base_run.config
    with open(run_dir / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == ITERS and [int(r["iteration"]) for r in rows] == list(range(1, ITERS + 1))
    for k in ("env_steps", "episode_return", "policy_loss", "learning_rate"):
        np.testing.assert_array_equal(np.array([float(r[k]) for r in rows], np.float32),
                                      base_run.metrics[k], err_msg=k)
    summary = json.loads((run_dir / "result.json").read_text())
    assert summary["env_steps"] == 1024
    assert summary["final_return"] == base_run.final_return
    assert "jax" in json.loads((run_dir / "run_info.json").read_text())


def test_load_run_restores_the_final_params(base_run, run_dir):
    program, params = load_run(run_dir)
    assert program.config.static_key() == base_run.config.static_key()
    assert set(params) == set(PARAM_KEYS)
    assert_trees_equal(params, base_run.params)


def test_load_run_rejects_a_dir_without_a_run(tmp_path):
    with pytest.raises(FileNotFoundError, match="no finished run"):
        load_run(tmp_path)


class _Interrupt(Exception):
    pass


def test_resume_after_interruption_matches_the_uninterrupted_run(base_run, tmp_path):
    cfg = BASE.replace(out_dir=str(tmp_path))

    def crash_in_segment_2(info):      # dies after segment 2 ran, before its checkpoint
        if info["segment"] == 2:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        train(cfg, progress=False, callback=crash_in_segment_2)
    assert ckpt.latest(tmp_path).name == "segment_00001"
    assert not (tmp_path / "params").exists()

    seen = []
    resumed = train(cfg, progress=False, callback=seen.append, resume=True)
    assert [s["segment"] for s in seen] == [2]         # only the missing segment ran
    assert_trees_equal(resumed.params, base_run.params)
    assert_metrics_equal(resumed.metrics, base_run.metrics)   # incl. the pre-crash segment
    for name in RUN_FILES:
        assert (tmp_path / name).is_file(), name


def test_resume_of_a_finished_run_recomputes_nothing(base_run, run_dir, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    seen = []
    again = train(BASE.replace(out_dir=str(copy)), progress=False, callback=seen.append,
                  resume=True)
    assert seen == []
    assert_trees_equal(again.params, base_run.params)
    assert_metrics_equal(again.metrics, base_run.metrics)
    assert json.loads((copy / "result.json").read_text())["env_steps"] == 1024


def test_load_run_of_a_run_saved_without_reward_stats(base_run, run_dir, tmp_path):
    """Run directories written before the reward normaliser existed load with fresh statistics."""
    old = ("policy", "value", "obs_stats")
    (tmp_path / "config.json").write_text((run_dir / "config.json").read_text())
    ckpt.save_params(tmp_path, {k: base_run.params[k] for k in old})
    _, params = load_run(tmp_path)
    assert set(params) == set(PARAM_KEYS)
    assert_trees_equal({k: params[k] for k in old}, {k: base_run.params[k] for k in old})
    assert_trees_equal(params["reward_stats"], normalization.init(1))


# --- (h) reward normalisation, clip schedule, warm start, step counters --------------------------
NORM = BASE.replace(normalize_reward=True)


@pytest.fixture(scope="module")
def source_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("source")


@pytest.fixture(scope="module")
def norm_run(source_dir):
    """Reward-normalised PPO, written to ``source_dir``: the warm starts' source."""
    return train(NORM.replace(out_dir=str(source_dir)), progress=False)


def warm_config(source: Path) -> TrainConfig:
    """``NORM`` warm-started from ``source`` with its own learning rate, clip schedule and slope."""
    return NORM.replace(init_from=str(source), learning_rate=1e-3, clip_eps=0.3,
                        clip_schedule="linear", clip_eps_final=0.1,
                        env_overrides={"ctrl_hz": 50, "ramp_angle": 0.15})


@pytest.fixture(scope="module")
def warm_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("warm")


@pytest.fixture(scope="module")
def warm_run(norm_run, source_dir, warm_dir):
    return train(warm_config(source_dir).replace(out_dir=str(warm_dir)), progress=False)


def test_reward_normalisation_keeps_raw_episode_metrics(norm_run, base_run):
    m, stats = norm_run.metrics, norm_run.params["reward_stats"]
    assert float(stats.count) == ITERS * BASE.batch_size and stats.var.shape == (1,)
    assert m["return_std"].shape == (ITERS,) and np.all(m["return_std"] > 0)
    np.testing.assert_allclose(m["return_std"][-1], np.sqrt(stats.var[0]), rtol=1e-6)
    assert "return_std" not in base_run.metrics
    # the first rollout precedes any update: the same as without normalisation, in raw reward
    np.testing.assert_allclose(m["rollout_reward"][0], base_run.metrics["rollout_reward"][0],
                               rtol=1e-6)
    # episode returns stay raw: the walker's reward (forward progress per step) sums to the
    # distance walked, while dividing by the return std would scale it by far from 1
    ok = np.isfinite(m["episode_return"])
    assert ok.sum() >= ITERS // 2
    np.testing.assert_allclose(m["episode_return"][ok], m["episode_distance"][ok], rtol=1e-3,
                               atol=1e-4)
    assert np.all(np.abs(np.log(m["return_std"])) > np.log(2))
    # the learner saw other rewards: other value targets
    assert not np.allclose(m["value_loss"], base_run.metrics["value_loss"], rtol=1e-2)


@pytest.mark.parametrize("kind", ["linear", "cosine"])
def test_ppo_receives_the_scheduled_clip_eps_and_std_scale(kind, monkeypatch):
    seen_by_loss = ppo.ppo_loss

    def spy(*args, clip_eps, std_scale, **kwargs):   # reports what the PPO loss was given
        loss, metrics = seen_by_loss(*args, clip_eps=clip_eps, std_scale=std_scale, **kwargs)
        return loss, dict(metrics, loss_clip_eps=clip_eps, loss_std_scale=std_scale)

    monkeypatch.setattr(ppo, "ppo_loss", spy)
    program = Program(BASE.replace(clip_schedule=kind, clip_eps=0.3, clip_eps_final=0.1,
                                   std_schedule=kind, std_scale=1.0, std_scale_final=0.2))
    hp = program.config.hparams()
    policy, value = (eqx.filter(m, eqx.is_array)
                     for m in program._make_networks(jax.random.PRNGKey(0)))
    opt_state = base.adam(hp.max_grad_norm, hp.learning_rate).init((policy, value))
    ts = TrainState(policy, value, opt_state, *[None] * (len(TrainState._fields) - 3))
    n, k = BASE.batch_size, jax.random.split(jax.random.PRNGKey(1), 4)
    batch = PPOBatch(jax.random.normal(k[0], (n, 11)), jax.random.normal(k[1], (n, 3)),
                     jax.random.normal(k[2], (n,)) - 3, jax.random.normal(k[3], (n,)),
                     jnp.zeros(n), jnp.zeros((n, 3)))
    update = jax.jit(lambda p: ppo.update(program, ts, batch, hp, hp.learning_rate, p, k[0])[1])
    for p, clip, widen in ((0.0, 0.3, 1.0), (0.5, 0.2, 0.6), (1.0, 0.1, 0.2)):   # start, middle, end
        if kind == "cosine":
            clip = 0.1 + (0.3 - 0.1) * 0.5 * (1 + math.cos(math.pi * p))
            widen = 0.2 + (1.0 - 0.2) * 0.5 * (1 + math.cos(math.pi * p))
        m = update(jnp.float32(p))
        for name, closed_form in (("clip_eps", clip), ("std_scale", widen)):
            np.testing.assert_allclose(m["loss_" + name], closed_form, rtol=1e-6, err_msg=str(p))
            np.testing.assert_allclose(m[name], closed_form, rtol=1e-6, err_msg=str(p))


def test_rollout_samples_with_the_policys_std_times_std_scale():
    """The rollout's actions scatter around the policy mean by std x std_scale, and their log
    probabilities are those of that widened distribution (what the PPO ratio divides by)."""
    program = Program(BASE)
    state, _ = jax.jit(program.init)(jax.random.PRNGKey(0), program.config.hparams())
    policy = program.policy(state.policy)
    for scale in (0.3, 1.0):
        _, traj = jax.jit(lambda s: rollout.rollout(program, s, scale))(state)
        dist = jax.vmap(jax.vmap(policy.dist))(traj.obs)
        z = (traj.raw_action - dist.loc) / jnp.exp(dist.log_std)
        assert abs(float(jnp.std(z)) / scale - 1.0) < 0.15, (scale, float(jnp.std(z)))
        np.testing.assert_allclose(traj.log_prob, dist.widened(scale).log_prob(traj.raw_action),
                                   rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("mode", ["clock", "expert"])
def test_stagger_episodes_ends_each_envs_first_episode_at_its_own_random_step(mode, monkeypatch):
    """``stagger_episodes``: each env starts at its own step o of the limit, uniform in
    [0, limit), so under the expert (which does not fall in 1 s) env i's first episode is
    truncated after exactly limit - o_i control steps and nowhere else. ``"clock"`` only sets the
    counters (every env at the reset pose); ``"expert"`` has walked each env o_i steps under the
    expert, so the walker is the further down the ramp the larger o_i. ``"off"``: all at 0."""
    hp = BASE.hparams()
    plain = Program(BASE.replace(num_envs=64))
    fresh, _ = jax.jit(plain.init)(jax.random.PRNGKey(0), hp)
    assert not np.asarray(fresh.env_state.info["steps"]).any()
    program = Program(BASE.replace(num_envs=64, stagger_episodes=mode))
    state, _ = jax.jit(program.init)(jax.random.PRNGKey(0), hp)
    offsets = np.asarray(state.env_state.info["steps"])
    assert offsets.min() >= 0 and offsets.max() < EPISODE_STEPS and len(set(offsets)) >= 20
    x, x0 = (np.asarray(s.env_state.pipeline_state.qpos[:, 0]) for s in (state, fresh))
    if mode == "clock":
        np.testing.assert_array_equal(x, x0)
    else:
        assert np.corrcoef(offsets, x - x0)[0, 1] > 0.9
        assert (x - x0)[offsets >= 10].min() > 0.01
    env = program.env
    step = jax.jit(lambda s: step_batch(env, s, jax.vmap(env.unwrapped.expert_action)(s)))
    s, truncated_at = state.env_state, np.full(64, -1)
    for n in range(1, EPISODE_STEPS + 1):
        s = step(s)
        trunc = np.asarray(s.info["truncation"]) > 0
        assert not (trunc & (truncated_at >= 0)).any(), n       # one truncation per env
        truncated_at[trunc] = n
        assert not np.asarray(s.done)[~trunc & (truncated_at < 0)].any(), f"a fall at step {n}"
    np.testing.assert_array_equal(truncated_at, EPISODE_STEPS - offsets)
    monkeypatch.setattr("walkerjax.evaluation.episode_length", lambda env: None)
    with pytest.raises(ValueError, match=f"stagger_episodes='{mode}' needs an env with an episode"):
        Program(BASE.replace(stagger_episodes=mode))


def test_value_warmup_trains_the_value_net_alone_until_its_fraction_of_training():
    """With ``value_warmup=0.3`` the PPO update before 30 % of training leaves the policy bit for
    bit as it was (the cloned or transferred policy waits) while the value net learns; from 30 %
    on, the update is the plain one."""
    program = Program(BASE)
    policy, value = (eqx.filter(m, eqx.is_array)
                     for m in program._make_networks(jax.random.PRNGKey(0)))
    n, k = BASE.batch_size, jax.random.split(jax.random.PRNGKey(1), 5)
    batch = PPOBatch(jax.random.normal(k[0], (n, 11)), jax.random.normal(k[1], (n, 3)),
                     jax.random.normal(k[2], (n,)) - 3, jax.random.normal(k[3], (n,)),
                     jax.random.normal(k[4], (n,)), jnp.zeros((n, 3)))

    def update(warmup, progress):
        hp = BASE.replace(value_warmup=warmup).hparams()
        opt_state = base.adam(hp.max_grad_norm, hp.learning_rate).init((policy, value))
        ts = TrainState(policy, value, opt_state, *[None] * (len(TrainState._fields) - 3))
        new, m = jax.jit(lambda p: ppo.update(program, ts, batch, hp, hp.learning_rate, p,
                                              jax.random.PRNGKey(2)))(jnp.float32(progress))
        return new, m

    waiting, m = update(0.3, 0.1)
    plain, _ = update(0.0, 0.1)
    assert float(m["policy_learns"]) == 0.0
    assert_trees_equal(waiting.policy, policy)
    assert not trees_equal(plain.policy, policy)
    assert not trees_equal(waiting.value, value)      # the critic learns meanwhile
    learning, m = update(0.3, 0.3)
    assert float(m["policy_learns"]) == 1.0
    assert_trees_equal(learning.policy, update(0.0, 0.3)[0].policy)


def test_ppo_update_moves_the_policy_towards_positive_advantages():
    """Does the update learn: the compiled PPO update (loss, gradient, Adam: 2 epochs x 2
    minibatches) on a fixed batch at one observation, half the actions with advantage +1 and
    half with -1, moves the action mean and log std the way the surrogate's closed-form gradient
    says, so the +1 actions get likelier and the -1 actions less likely. A flipped sign anywhere
    (surrogate, advantages, optimiser step) moves every one of them the other way."""
    program = Program(BASE)
    hp = BASE.replace(beta0=0.0, ent_coef=0.0, ent_coef_final=0.0).hparams()   # surrogate only
    policy, value = (eqx.filter(m, eqx.is_array)
                     for m in program._make_networks(jax.random.PRNGKey(0)))
    opt_state = base.adam(hp.max_grad_norm, hp.learning_rate).init((policy, value))
    ts = TrainState(policy, value, opt_state, *[None] * (len(TrainState._fields) - 3))
    n, half = BASE.batch_size, BASE.batch_size // 2
    obs = jnp.tile(jax.random.normal(jax.random.PRNGKey(1), (11,)), (n, 1))
    # each action dimension: where the +1 and the -1 actions lie, in std units from the mean
    # (chosen so that every sample pushes the mean and the std of a dimension the same way, so
    # each shuffled minibatch agrees with the whole batch)
    z_pos, z_neg = np.array([2.0, -0.5, 0.5]), np.array([-0.5, 2.0, -2.0])
    adv = np.r_[np.ones(half), -np.ones(half)]
    z = np.where(adv[:, None] > 0, z_pos, z_neg)

    def loc_log_std(pol):
        d = program.policy(pol).dist(obs[0])
        return np.asarray(d.loc, np.float64), np.asarray(d.log_std, np.float64)

    loc, log_std = loc_log_std(policy)
    raw = loc + np.exp(log_std) * z
    old_lp = jax.vmap(program.policy(policy).dist)(obs).log_prob(jnp.asarray(raw, jnp.float32))
    batch = PPOBatch(obs, jnp.asarray(raw, jnp.float32), old_lp, jnp.asarray(adv, jnp.float32),
                     jnp.zeros(n), jnp.zeros((n, 3)))
    new_ts, m = jax.jit(lambda t: ppo.update(program, t, batch, hp, hp.learning_rate, 0.0,
                                             jax.random.PRNGKey(2)))(ts)
    new_loc, new_log_std = loc_log_std(new_ts.policy)
    # d/d(loc, log_std) of mean(A * ratio) at ratio 1 (A standardised: still +-1 here)
    grad_loc = np.mean(adv[:, None] * z, 0) / np.exp(log_std)
    grad_log_std = np.mean(adv[:, None] * (z ** 2 - 1), 0)
    np.testing.assert_array_equal(np.sign(grad_loc), [1, -1, 1])
    np.testing.assert_array_equal(np.sign(grad_log_std), [1, -1, -1])
    np.testing.assert_array_equal(np.sign(new_loc - loc), np.sign(grad_loc))
    np.testing.assert_array_equal(np.sign(new_log_std - log_std), np.sign(grad_log_std))
    # small steps (about 0.012 here: 4 Adam steps of 3e-4), inside the clip range
    assert np.all(np.abs(new_loc - loc) < 0.1) and np.all(np.abs(new_log_std - log_std) < 0.1)

    def gauss_lp(lc, ls):       # the tanh Jacobian term does not depend on the policy: left out
        return np.sum(-0.5 * ((raw - lc) / np.exp(ls)) ** 2 - ls, -1)

    change = gauss_lp(new_loc, new_log_std) - gauss_lp(loc, log_std)
    assert np.all(change[adv > 0] > 0) and np.all(change[adv < 0] < 0), change
    assert np.all(np.isfinite(np.asarray(m["policy_loss"])))


def test_warm_start_restores_the_source_params_exactly(norm_run, source_dir):
    program = Program(warm_config(source_dir))
    saved = norm_run.params
    start = load_warm_start(program)
    assert set(start) == set(PARAM_KEYS)
    assert_trees_equal(start, saved)
    state, _ = jax.jit(program.init)(jax.random.PRNGKey(0), program.config.hparams(), start)
    assert_trees_equal(program.params(state), saved)                 # bit for bit
    assert all(np.all(x == 0) for x in _leaves(state.opt_state))     # a fresh optimiser
    assert np.all(np.asarray(state.returns) == 0) and int(state.iteration) == 0
    fresh_policy, fresh_value = (eqx.filter(m, eqx.is_array)
                                 for m in program._make_networks(jax.random.PRNGKey(0)))
    assert not trees_equal(saved["policy"], fresh_policy)
    assert float(saved["obs_stats"].count) == float(saved["reward_stats"].count) > 0

    # the first rollout acts with them: normalised with the saved obs stats, valued by the saved
    # value net, sampled from the saved policy (and not from fresh ones)
    _, traj = jax.jit(lambda s: rollout.rollout(program, s))(state)
    net = jax.vmap(jax.vmap(program.value(saved["value"])))
    dist = jax.vmap(jax.vmap(program.policy(saved["policy"]).dist))(traj.obs)
    np.testing.assert_allclose(traj.obs, normalization.normalize(saved["obs_stats"], traj.raw_obs),
                               rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(traj.value, net(traj.obs), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(traj.log_prob, dist.log_prob(traj.raw_action), rtol=1e-5, atol=1e-5)
    fresh = normalization.normalize(normalization.init(program.env.observation_size), traj.raw_obs)
    assert not np.allclose(traj.obs, fresh, atol=1e-3)
    assert not np.allclose(traj.value, jax.vmap(jax.vmap(program.value(fresh_value)))(traj.obs),
                           atol=1e-3)


def test_obs_stats_count_caps_the_warm_start_count(norm_run, source_dir):
    """``obs_stats_count=N``: the warm start's observation statistics start with N samples (mean
    and variance unchanged), so the first iteration merges its rollout as with N old samples:
    Chan's merge re-derived in numpy. Without a starting statistic the field is refused."""
    n0 = float(BASE.batch_size)
    cfg = warm_config(source_dir).replace(obs_stats_count=n0)
    program, hp = Program(cfg), cfg.hparams()
    saved = load_warm_start(program)["obs_stats"]
    assert float(saved.count) > 4 * n0
    state, _ = jax.jit(program.init)(jax.random.PRNGKey(0), hp, load_warm_start(program))
    assert float(state.obs_stats.count) == n0
    assert_trees_equal((state.obs_stats.mean, state.obs_stats.var), (saved.mean, saved.var))
    _, traj = jax.jit(lambda s: rollout.rollout(program, s))(state)    # the iteration's rollout
    after, _ = jax.jit(program.iteration)(state, hp)
    b = np.asarray(traj.raw_obs, np.float64).reshape(-1, saved.mean.shape[0])
    m0, v0, nb = np.asarray(saved.mean, np.float64), np.asarray(saved.var, np.float64), len(b)
    mean = (n0 * m0 + b.sum(0)) / (n0 + nb)
    var = (n0 * (v0 + (m0 - mean) ** 2) + ((b - mean) ** 2).sum(0)) / (n0 + nb)
    np.testing.assert_allclose(after.obs_stats.mean, mean, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(after.obs_stats.var, var, rtol=1e-4, atol=1e-7)
    assert float(after.obs_stats.count) == n0 + nb
    with pytest.raises(ConfigError, match="obs_stats_count.*bc_init=True or init_from"):
        NORM.replace(obs_stats_count=n0).validate()


@pytest.mark.parametrize("changes, text", [
    (dict(policy_hidden=(8,)), "policy/value hidden sizes ((16, 16), (16, 16)) there vs "
                               "((8,), (16, 16)) here"),
    (dict(arch="small", policy_hidden=None, value_hidden=None), "policy/value hidden sizes"),
    (dict(squash=False), "squash True there vs False here"),
    (dict(state_dependent_std=False), "state_dependent_std True there vs False here"),
    (dict(normalize_obs=False), "normalize_obs True there vs False here"),
    (dict(env="go1", env_overrides={}), "observation size 11 there vs 34 here; "
                                        "action size 3 there vs 12 here"),
])
def test_warm_start_refuses_other_networks_or_sizes(norm_run, source_dir, changes, text):
    with pytest.raises(WarmStartError) as err:
        train(NORM.replace(init_from=str(source_dir), **changes), progress=False)
    msg = str(err.value)
    assert text in msg, msg
    assert msg.startswith(f"TrainConfig.init_from={str(source_dir)!r} cannot warm-start"), msg
    assert "\n" not in msg


def test_warm_start_from_a_dir_without_a_run(tmp_path):
    with pytest.raises(WarmStartError) as err:
        train(NORM.replace(init_from=str(tmp_path)), progress=False)
    assert str(err.value).startswith(f"TrainConfig.init_from={str(tmp_path)!r} is invalid")
    assert "no finished run" in str(err.value) and "\n" not in str(err.value)


def test_warm_started_transfer_run(warm_run, norm_run, source_dir, warm_dir, tmp_path):
    m, c = warm_run.metrics, warm_run.config
    assert c.init_from == str(source_dir) and c.env_overrides["ramp_angle"] == 0.15
    progress = np.arange(ITERS) / ITERS
    np.testing.assert_allclose(m["clip_eps"], 0.3 + (0.1 - 0.3) * progress, rtol=1e-6)
    np.testing.assert_allclose(m["learning_rate"], 1e-3 * 0.5 * (1 + np.cos(np.pi * progress)),
                               rtol=1e-5, atol=1e-9)
    for k in ("policy_loss", "value_loss", "approx_kl", "rollout_reward", "return_std"):
        assert np.all(np.isfinite(m[k])), k
    assert np.isfinite(warm_run.final_return)
    np.testing.assert_array_equal(m["env_steps"], (np.arange(ITERS) + 1) * c.batch_size)
    # both normalisers carried on from the source's statistics
    for k in ("obs_stats", "reward_stats"):
        assert float(warm_run.params[k].count) == float(norm_run.params[k].count) + 1024 == 2048, k
    # the run directory reloads without reading the source again
    cfg = json.loads((warm_dir / "config.json").read_text())
    assert cfg["init_from"] == str(source_dir)
    copy = tmp_path / "copy"
    shutil.copytree(warm_dir, copy)
    (copy / "config.json").write_text(json.dumps(dict(cfg, init_from=str(tmp_path / "gone"))))
    _, params = load_run(copy)
    assert_trees_equal(params, warm_run.params)


def test_sweep_warm_starts_every_job_from_the_same_params(warm_run, source_dir):
    res = sweep(warm_config(source_dir), {"learning_rate": [1e-3, 3e-4]}, progress=False)
    a, b = res.metrics
    single = warm_run.metrics
    # the first rollout precedes any update: same seed and same start give the same rollout
    np.testing.assert_allclose(a["rollout_reward"][0], b["rollout_reward"][0], rtol=1e-6)
    for k in ("rollout_reward", "policy_loss", "value_loss", "clip_eps", "return_std"):
        np.testing.assert_allclose(a[k], single[k], rtol=1e-4, atol=1e-6, err_msg=k)
    assert not np.allclose(a["policy_loss"], b["policy_loss"])     # their own learning rates
    np.testing.assert_array_equal(a["env_steps"], single["env_steps"])


def test_sweep_over_init_from_starts_each_job_from_its_own_run_in_one_program(
        warm_run, source_dir, warm_dir):
    """A grid axis over ``init_from``: one compiled program (the source run is an argument of
    init, stacked over the jobs), each job from its own source. The job from ``source_dir`` is
    ``warm_run`` again; swapping the two sources swaps the jobs' results exactly and compiles
    nothing more."""
    config = warm_config(source_dir)
    order = [str(source_dir), str(warm_dir)]
    res = sweep(config, {"init_from": order}, progress=False)
    assert res.programs == 1
    a, b = res.metrics
    for k in ("rollout_reward", "policy_loss", "value_loss", "return_std"):
        np.testing.assert_allclose(a[k], warm_run.metrics[k], rtol=1e-4, atol=1e-6, err_msg=k)
    # the second job's first rollout acts with warm_run's (trained) params, not the source's
    assert not np.allclose(a["rollout_reward"][0], b["rollout_reward"][0], rtol=1e-3)
    with counting_compiles() as again:
        swapped = sweep(config.replace(init_from=order[1]), {"init_from": order[::-1]},
                        progress=False)
    assert not again, again
    assert [r["init_from"] for r in swapped.rows] == order[::-1]
    assert_metrics_equal(swapped.metrics[0], b)
    assert_metrics_equal(swapped.metrics[1], a)


def test_env_steps_stay_exact_past_2_31(base_run):
    """The program counts iterations (int32); env steps are int64 on the host: a state 1e11 env
    steps in (an int32 step count wraps at 2^31 = 2.1e9) reports them exactly."""
    program = base_run.program
    hp = program.config.hparams()
    state, _ = jax.jit(program.init)(jax.random.PRNGKey(0), hp)
    per_seg = program.iterations_per_segment
    big = 100_000_000_000 // BASE.batch_size - per_seg
    state = state._replace(iteration=jnp.asarray(big, jnp.int32))
    _, m = jax.jit(program.run_segment)(state, hp)
    m = program.with_env_steps(jax.device_get(m))
    assert m["env_steps"].dtype == np.int64
    np.testing.assert_array_equal(m["env_steps"],
                                  (big + 1 + np.arange(per_seg, dtype=np.int64)) * BASE.batch_size)
    assert m["env_steps"][-1] == 100_000_000_000 and m["env_steps"][0] > 2**31

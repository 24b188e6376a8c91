"""The sweep's job axis sharded over several devices gives the single-device results.

The multi-device part runs in a subprocess with ``XLA_FLAGS=--xla_force_host_platform_device_count=4``
(this pytest process has already initialised JAX with one CPU device). It prints a progress line
per segment and compilation; a hang is a stretch without any (``tests/watched.py``), which fails
the test with the child's Python stacks, however long the whole run takes on a loaded machine.

The env is the one-joint sled of ``examples/custom_env.py`` (registered in the child with
``runpy.run_path`` before the sweeps): it traces and compiles in a fraction of the passive walker's
time, and what is tested, the sweep's job axis placed on and gathered from the devices, is the
same for every env. Its 0.5 s episodes (10 control steps) end several times in each job's 32
steps, so the final return, distance and length compared below are real episodes' figures.

The networks are 16 wide on purpose: with jaxlib 0.10.2, emulated CPU devices running batched
LAPACK calls (orthogonal init's QR) big enough to be split over XLA:CPU's thread pool can
deadlock that pool on a machine with few cores (see docs/multi_gpu.md, "CPU caveat").
"""

from __future__ import annotations

import json
import os
import sys
import textwrap
from pathlib import Path

import pytest
from watched import run_watched

from walkerjax.sweep import slice_jobs

REPO = Path(__file__).resolve().parents[1]
N_DEVICES = 4
# Float rounding of order 1e-6 (docs/multi_gpu.md): a job's place in its device batch moves it.
RTOL, ATOL = 1e-5, 5e-6

SCRIPT = textwrap.dedent(r'''
    import faulthandler, json, os, signal, sys, time
    faulthandler.register(signal.SIGUSR1)        # the watcher's request for stacks on a stall
    import jax
    jax.config.update("jax_compilation_cache_dir", os.environ["WJ_CACHE"])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    import runpy
    import numpy as np
    runpy.run_path(os.environ["WJ_EXAMPLE"])         # registers the sled env
    from walkerjax import TrainConfig
    import importlib
    sw = importlib.import_module("walkerjax.sweep")   # the module (walkerjax.sweep is the function)

    assert jax.local_device_count() == int(os.environ["WJ_NDEV"]), jax.local_devices()
    placed = []                       # devices each chunk's inputs were spread over
    _place = sw._place
    def recording_place(tree, mesh):
        out = _place(tree, mesh)
        placed.append(len(jax.tree.leaves(out)[0].sharding.device_set))
        return out
    sw._place = recording_place

    cfg = TrainConfig(env="sled", total_steps=256, num_envs=8, rollout_length=8,
                      segments=2, policy_hidden=(16, 16), value_hidden=(16, 16),
                      episode_seconds=0.5, epochs=2, minibatches=2)
    # 8 jobs, two per device unchunked; chunks of 5 and 3 are each padded to 8 jobs, so both
    # sharded runs share one compiled program (8 jobs on 4 devices), the single run has its own
    grid = {"seed": [0, 1, 2, 3], "learning_rate": [1e-3, 3e-4]}
    out, times = {}, {}
    for name, kw in (("single", dict(devices=jax.devices()[:1])),
                     ("sharded", dict()),                          # devices=None: all 4
                     ("sharded_chunked", dict(chunk_size=5))):     # chunks of 5 -> 8 and 3 -> 8
        t = time.perf_counter()
        print(f"sweep {name}", flush=True)
        r = sw.sweep(cfg, grid, progress=True, **kw)
        times[name] = time.perf_counter() - t
        out[name] = {"rows": r.rows,
                     "metrics": [{k: np.asarray(v, float).tolist() for k, v in m.items()}
                                 for m in r.metrics]}
    print("RESULT " + json.dumps({"runs": out, "times": times, "placed": placed}), flush=True)
''')


@pytest.fixture(scope="module")
def sharded_runs():
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") +
                        f" --xla_force_host_platform_device_count={N_DEVICES}").strip()
    env["JAX_PLATFORMS"] = "cpu"
    env["PYTHONPATH"] = os.pathsep.join([str(REPO / "src")] + [p for p in [env.get("PYTHONPATH")] if p])
    env.update(WJ_CACHE=str(REPO / ".jax_cache"), WJ_NDEV=str(N_DEVICES),
               WJ_EXAMPLE=str(REPO / "examples" / "custom_env.py"))
    (REPO / ".jax_cache").mkdir(exist_ok=True)
    proc = run_watched([sys.executable, "-X", "faulthandler", "-c", SCRIPT], env=env, cwd=REPO)
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert not proc.stalled and proc.returncode == 0 and line, proc.report()
    return json.loads(line[-1][len("RESULT "):])


def _max_diff(a, b) -> float:
    import numpy as np
    a, b = np.asarray(a, float), np.asarray(b, float)
    both = ~(np.isnan(a) & np.isnan(b))
    return float(np.max(np.abs(a - b)[both], initial=0.0))


@pytest.mark.slow
@pytest.mark.parametrize("run", ["sharded", "sharded_chunked"])
def test_sharded_sweep_matches_single_device(sharded_runs, run):
    import numpy as np
    ref, got = sharded_runs["runs"]["single"], sharded_runs["runs"][run]
    # one row per grid point, in grid order: the padding jobs never show
    assert len(got["rows"]) == len(ref["rows"]) == len(got["metrics"]) == 8
    worst = 0.0
    for r_ref, r_got in zip(ref["rows"], got["rows"]):
        assert list(r_got) == list(r_ref)
        assert (r_got["seed"], r_got["learning_rate"]) == (r_ref["seed"], r_ref["learning_rate"])
        assert r_got["env_steps"] == r_ref["env_steps"] == 256
        assert np.isfinite(r_ref["final_return"])            # episodes completed: a real comparison
        for k in ("final_return", "final_distance", "final_length"):
            np.testing.assert_allclose(r_got[k], r_ref[k], rtol=RTOL, atol=ATOL, err_msg=k)
            worst = max(worst, _max_diff(r_got[k], r_ref[k]))
    for j, (m_ref, m_got) in enumerate(zip(ref["metrics"], got["metrics"])):
        assert sorted(m_got) == sorted(m_ref)
        for k in m_ref:
            np.testing.assert_allclose(m_got[k], m_ref[k], rtol=RTOL, atol=ATOL,
                                       err_msg=f"job {j} metric {k}")
            worst = max(worst, _max_diff(m_got[k], m_ref[k]))
    print(f"{run}: max |sharded - single| over rows and metric curves = {worst:.3g} "
          f"(times {sharded_runs['times']})")


@pytest.mark.slow
def test_sharded_sweep_used_all_devices(sharded_runs):
    # single: 1 chunk on 1 device; sharded (devices=None): 1 chunk on 4; chunked: 2 chunks on 4
    assert sharded_runs["placed"] == [1, N_DEVICES, N_DEVICES, N_DEVICES]


def test_slice_jobs_partitions_the_grid():
    for n_jobs in (1, 5, 6, 120):
        for n in (1, 2, 3, 4, 7):
            parts = [list(slice_jobs(n_jobs, (i, n))) for i in range(n)]
            assert sum(parts, []) == list(range(n_jobs))
            assert max(map(len, parts)) - min(map(len, parts)) <= 1
    assert list(slice_jobs(4, None)) == [0, 1, 2, 3]
    for bad in ((2, 2), (-1, 2), (0, 0)):
        with pytest.raises(ValueError, match="job_slice"):
            slice_jobs(4, bad)

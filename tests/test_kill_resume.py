"""Crash safety: a training run SIGKILLed 4 times in its training loop and resumed each time ends
exactly where the same run without interruptions ends: the same per-iteration metrics and the same
final parameters. Every other kill comes at a random point (0-0.25 s after the restarted process
completed its first save); the others come as soon as a checkpoint save is seen in progress, so
that interrupted saves are tested on every run, not only when the random points fall in one.

The run is tiny (32 segments of one 16-step iteration, a checkpoint after each) so that it spends
most of its time saving; each resume starts a fresh ``walkerjax train --resume`` process, whose
start-up (imports, tracing, compiled programs from the persistent cache) is most of this test's
minutes. The env is the one-joint sled of ``examples/custom_env.py`` (registered in the child
before the command line runs): it traces in a fraction of the passive walker's time, and what is
tested, the training loop and its checkpoints, is the same for every env.
"""

from __future__ import annotations

import csv
import os
import random
import runpy
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
from watched import STALL_S, run_watched

from walkerjax import checkpoint as ckpt
from walkerjax.train import load_run

KILLS = 4
SETTINGS = ["num_envs=4", "rollout_length=4", "total_steps=512", "segments=32", "epochs=1",
            "minibatches=1", "policy_hidden=[8]", "value_hidden=[8]", "episode_seconds=0.5",
            "keep_checkpoints=2", "seed=3"]
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "custom_env.py"


def _command(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "walkerjax", "train", "sled", "--import", str(EXAMPLE),
            "--set", *SETTINGS, "--out", str(out), "--eval-episodes", "0", "--video", "none",
            *extra]


def _env() -> dict:
    # The tests' persistent compilation cache (tests/conftest.py): resumes compile nothing.
    cache = Path(__file__).resolve().parents[1] / ".jax_cache"
    return dict(os.environ, JAX_COMPILATION_CACHE_DIR=str(cache),
                JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0")


def _saves(run: Path) -> set[str]:
    d = run / "checkpoints"
    return {p.name for p in d.iterdir() if p.is_dir()} if d.is_dir() else set()


def _saving(run: Path) -> bool:
    """Whether a save is in progress (or was cut off): a checkpoint directory not yet complete."""
    return any(not ckpt.complete(run / "checkpoints" / n) for n in _saves(run))


def _metrics(run: Path) -> list[dict]:
    with open(run / "metrics.csv") as f:
        return list(csv.DictReader(f))


def _wait_while(proc, started: float, condition, what: str, poll: float) -> None:
    """Polls until ``condition()`` is false or ``proc`` has exited; kills it and fails after
    STALL_S seconds from ``started``."""
    while condition() and proc.poll() is None:
        if time.monotonic() - started > STALL_S:
            proc.kill()
            raise AssertionError(f"no {what} {STALL_S:.0f} s after a restart: hung")
        time.sleep(poll)


def test_four_kills_and_resumes_end_as_the_uninterrupted_run(tmp_path, monkeypatch):
    from walkerjax import envs
    monkeypatch.setattr(envs, "_REGISTRY", dict(envs._REGISTRY))
    runpy.run_path(str(EXAMPLE))             # the sled here too, for load_run below
    ref = tmp_path / "uninterrupted"
    done = run_watched(_command(ref), env=_env())
    assert done.returncode == 0 and not done.stalled, done.report()

    run, rng = tmp_path / "killed", random.Random(0)
    kills = during_save = 0
    while kills < KILLS:
        resume = ["--resume"] if ckpt.latest(run) else (["--force"] if run.exists() else [])
        before, latest = _saves(run), ckpt.latest(run)
        proc = subprocess.Popen(_command(run, *resume), env=_env(), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        started = time.monotonic()
        # start-up is well under a minute
        _wait_while(proc, started, lambda: _saves(run) == before, "a checkpoint", 0.005)
        if kills % 2:                                           # as soon as a save is seen
            _wait_while(proc, started, lambda: not _saving(run), "a save in progress", 0.001)
        else:   # at a random point after this process's first complete save (progress on a
            # slow machine too, where a save can outlast the random delay)
            _wait_while(proc, started, lambda: ckpt.latest(run) == latest,
                        "a complete checkpoint", 0.005)
            time.sleep(rng.uniform(0.0, 0.25))
        if proc.poll() is not None:
            break                                               # it finished first
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        kills += 1
        during_save += _saving(run)
    assert kills == KILLS, f"the run finished after {kills} kills; give it more segments"

    last = run_watched(_command(run, "--resume"), env=_env())
    assert last.returncode == 0 and not last.stalled, last.report()
    print(f"{during_save} of {KILLS} kills interrupted a save")
    assert during_save >= 1, f"only {during_save} of {KILLS} kills interrupted a save"

    assert _metrics(run) == _metrics(ref)                       # every iteration, bit for bit
    (_, got), (_, want) = load_run(run), load_run(ref)
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert len([n for n in _saves(run) if ckpt.complete(run / "checkpoints" / n)]) == 2   # keep=2

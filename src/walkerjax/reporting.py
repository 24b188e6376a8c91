"""Run bookkeeping: versions and device info, progress lines, metrics CSV."""

from __future__ import annotations

import csv
import json
import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

import jax
import numpy as np


def write_json(path: Path, obj, **dumps) -> None:
    """Writes ``obj`` as JSON atomically: a temporary file renamed over ``path``, so a kill
    mid-write leaves the old file or the new one, never half of one (``dumps``: json.dumps options,
    indent 2 by default)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(obj, **{"indent": 2, **dumps}) + "\n")
    tmp.replace(path)


def package_version(dist: str) -> str | None:
    """The installed version of distribution ``dist`` (package metadata), or None."""
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


_PKG = Path(__file__).resolve().parent      # src/walkerjax of a checkout, or site-packages/...


def _git(*args: str) -> str | None:
    """The stdout of ``git args`` run in walkerjax's package folder, or None when git is missing
    or fails."""
    try:
        out = subprocess.run(["git", "-C", str(_PKG), *args], capture_output=True, text=True,
                             timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


def git_commit() -> str | None:
    """The commit of the git checkout walkerjax is imported from (``src/walkerjax`` of a clone,
    e.g. an editable install), or None: an installed wheel, no git, or git failing."""
    lines = (_git("rev-parse", "--show-toplevel", "HEAD") or "").split()
    if len(lines) != 2:
        return None
    top, commit = lines
    # not the commit of some other repository that a venv with walkerjax lies in
    return commit if (Path(top) / "src" / "walkerjax").resolve() == _PKG else None


def git_modified(commit: str | None = None) -> bool | None:
    """Whether tracked files of walkerjax's checkout differ from its commit (a result then comes
    from code that commit does not hold), or None outside a checkout. ``commit``: what
    :func:`git_commit` gave, when the caller has it already (else it is asked again)."""
    if (commit or git_commit()) is None:
        return None
    status = _git("status", "--porcelain", "--untracked-files=no")
    return None if status is None else bool(status.strip())


# Distributions whose versions run_info records when they are installed.
_VERSIONS = {"mujoco_mjx": "mujoco-mjx", "orbax_checkpoint": "orbax-checkpoint",
             "warp_lang": "warp-lang", "mujoco_warp": "mujoco-warp"}


def run_info() -> dict:
    """Versions (walkerjax's from its package metadata, its git commit when run from a checkout
    and whether tracked files differ from it, and those of the dependencies that are installed),
    accelerator and matmul precision, the CPU and the thread counts of the native MuJoCo backend's
    pools built in this process (``mujoco_threads``, empty when none), recorded with every
    result."""
    import equinox
    import mujoco
    import optax

    from walkerjax.envs.native import available_cpus, cpu_name, threads_in_use
    dev = jax.devices()[0]
    versions = {k: v for k, dist in _VERSIONS.items() if (v := package_version(dist))}
    commit = git_commit()
    return {
        "walkerjax": package_version("walkerjax"), "git_commit": commit,
        "git_modified": git_modified(commit),
        "jax": jax.__version__, "mujoco": mujoco.__version__, "equinox": equinox.__version__,
        "optax": optax.__version__, **versions, "python": platform.python_version(),
        "backend": jax.default_backend(), "device": getattr(dev, "device_kind", str(dev)),
        "device_count": jax.device_count(),
        "matmul_precision": str(jax.config.jax_default_matmul_precision or "default"),
        "x64": bool(jax.config.jax_enable_x64), "time": time.strftime("%Y-%m-%d %H:%M:%S"),
        "cpu": cpu_name(), "cpu_count": available_cpus(), "mujoco_threads": threads_in_use(),
    }


# The run_info entries an evaluation's result.json records, and its names for them.
_SHORT_NAMES = {"jax": "jax_version", "mujoco": "mujoco_version",
                "mujoco_mjx": "mujoco_mjx_version", "walkerjax": "walkerjax_version"}


def short_run_info(info: dict | None = None) -> dict:
    """The versions and device that ``walkerjax expert``'s result.json records, from ``info``
    (default: :func:`run_info` now): ``jax_version``, ``mujoco_version``, ``mujoco_mjx_version``
    and ``walkerjax_version`` (the last two where installed), ``device`` (the platform, with the
    device kind where that says more, e.g. ``"gpu (NVIDIA H100 80GB HBM3)"``) and
    ``device_count``."""
    info = run_info() if info is None else info
    out = {name: info[key] for key, name in _SHORT_NAMES.items() if info.get(key) is not None}
    backend, kind = info["backend"], str(info["device"])
    out["device"] = backend if kind.lower() == backend else f"{backend} ({kind})"
    out["device_count"] = info["device_count"]
    return out


class ProgressPrinter:
    """One line per segment: steps, return, distance, steps/s and ETA (from this process's rate,
    so a resumed run's ETA ignores the ``start_steps`` done before it), on stderr; with
    ``info["info_metrics"]`` (the env's, e.g. a terrain curriculum's mean level) and
    ``info["job_returns"]`` (a sweep chunk's per-job returns) those too."""

    def __init__(self, total_steps: int, enabled: bool = True, stream=None, start_steps: int = 0):
        self.total = total_steps
        self.start = start_steps             # steps done before this process (a resumed run)
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()

    def update(self, info: dict) -> None:
        if not self.enabled:
            return
        done = info["env_steps"]
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / max(done - self.start, 1) * max(self.total - done, 0)
        frac = done / max(self.total, 1)
        bar = "#" * int(20 * frac) + "-" * (20 - int(20 * frac))
        print(f"[{bar}] {done:>11,d}/{self.total:,d} steps  return {info['episode_return']:9.3f}"
              f"  distance {info['episode_distance']:7.2f} m  {info['steps_per_second']:>10,.0f} steps/s"
              f"  ETA {eta:6.0f} s"
              + "".join(f"  {k} {v:.2f}" for k, v in info.get("info_metrics", {}).items())
              + _job_returns(info.get("job_returns")),
              file=self.stream, flush=True)


def _job_returns(returns) -> str:
    return "" if returns is None else "  by job: " + " ".join(f"{r:.1f}" for r in returns)


def write_metrics_csv(path: Path, metrics: dict, *, first_iteration: int = 1,
                      append: bool = False) -> None:
    """Rows ``iteration, <1-D metrics>`` of per-iteration ``metrics``, numbered from
    ``first_iteration``; ``append`` adds them to the file (no header) instead of replacing it."""
    keys = [k for k in metrics if np.ndim(metrics[k]) == 1]
    n = len(metrics[keys[0]]) if keys else 0
    with open(path, "a" if append else "w", newline="") as f:
        w = csv.writer(f)
        if not append:
            w.writerow(["iteration"] + keys)
        for i in range(n):
            w.writerow([first_iteration + i] + [float(metrics[k][i]) for k in keys])


def moving_mean(x, window: int) -> np.ndarray:
    """Trailing NaN-aware mean of a per-iteration curve over ``window`` iterations.

    Entry ``i`` averages the finite values among ``x[i - window + 1 : i + 1]`` (NaN marks an
    iteration with no completed episode) and is NaN when that slice has none.
    """
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    x = np.asarray(x, float)
    ok = np.isfinite(x)

    def windowed(a):
        c = np.concatenate([[0.0], np.cumsum(a)])
        return c[1:] - c[np.maximum(np.arange(1, len(a) + 1) - window, 0)]

    n = windowed(ok.astype(float))
    return np.where(n > 0, windowed(np.where(ok, x, 0.0)) / np.maximum(n, 1), np.nan)

"""Shared pytest setup: XLA's cheaper compiles and JAX's persistent compilation cache, so the MJX
programs the tests compile (tens of seconds each on CPU) cost less and are reused across test runs."""

import os
from pathlib import Path

# Most XLA optimisation passes off, here and in the CLI subprocesses the tests start: the tests'
# programs are small and compile-bound, so compiling them takes longer than running them
# (the suite: 16 min on 2 cores, 23-29 min with them on). Numbers and speed under it are not the
# optimised program's; no test asserts a speed, and those that compare two programs compile both.
os.environ.setdefault("JAX_DISABLE_MOST_OPTIMIZATIONS", "1")

import jax  # noqa: E402  (after the flag, which jax reads when it is imported)

_CACHE_DIR = Path(__file__).resolve().parents[1] / ".jax_cache"
_CACHE_DIR.mkdir(exist_ok=True)
jax.config.update("jax_compilation_cache_dir", str(_CACHE_DIR))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)

# The slowest files first (minutes each on 2 cores): pytest-xdist's ``--dist loadfile`` hands files
# to workers in collection order, so a slow file collected late would run alone at the end.
_SLOW_FIRST = ("test_train.py", "test_kill_resume.py", "test_sweep_sharding.py",
               "test_bipedal_walker.py", "test_cli_train.py", "test_nonfinite.py",
               "test_bipedal_transfer.py", "test_brax.py", "test_foreign_envs.py",
               "test_warp_backend.py")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(_SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))   # stable: the rest keep order

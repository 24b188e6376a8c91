"""Shared pytest setup: JAX's persistent compilation cache, so the MJX programs the tests compile
(tens of seconds each on CPU) are reused across test runs."""

from pathlib import Path

import jax

_CACHE_DIR = Path(__file__).resolve().parents[1] / ".jax_cache"
_CACHE_DIR.mkdir(exist_ok=True)
jax.config.update("jax_compilation_cache_dir", str(_CACHE_DIR))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)

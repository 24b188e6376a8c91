"""Orbax checkpoints of the full train state (resume) and of the final parameters (eval)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp


def _empty(x) -> bool:
    return hasattr(x, "shape") and 0 in tuple(x.shape)


def _drop_empty(tree: Any) -> Any:
    """Orbax refuses zero-size arrays (e.g. MJX ``Data.act`` of a model without actuator
    activations): they are saved as ``None`` and rebuilt from the target by :func:`_fill_empty`."""
    return jax.tree.map(lambda x: None if _empty(x) else x, jax.device_get(tree))


def _fill_empty(restored: Any, like: Any) -> Any:
    flat_like, treedef = jax.tree.flatten(like)
    it = iter(jax.tree.leaves(restored))
    leaves = [np.zeros(x.shape, x.dtype) if _empty(x) else next(it) for x in flat_like]
    return jax.tree.unflatten(treedef, leaves)


def _dir(out: Path) -> Path:
    return (Path(out) / "checkpoints").resolve()


def save(out: Path, segment: int, state: Any) -> None:
    """Saves the train state after ``segment`` segments (overwriting older segment checkpoints)."""
    d = _dir(out)
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"segment_{segment:05d}"
    with ocp.StandardCheckpointer() as c:
        c.save(path, _drop_empty(state), force=True)
    for old in d.glob("segment_*"):
        if old != path and old.is_dir():
            import shutil
            shutil.rmtree(old, ignore_errors=True)


def latest(out: Path) -> Path | None:
    paths = sorted(_dir(out).glob("segment_*")) if _dir(out).exists() else []
    return paths[-1] if paths else None


def restore(out: Path, like: Any) -> tuple[Any, int]:
    """Restores the latest train state into the structure of ``like``; returns (state, segment)."""
    path = latest(out)
    with ocp.StandardCheckpointer() as c:
        state = _fill_empty(c.restore(path, _drop_empty(like)), like)
    return state, int(path.name.split("_")[1])


def save_params(out: Path, params: Any) -> Path:
    path = (Path(out) / "params").resolve()
    with ocp.StandardCheckpointer() as c:
        c.save(path, _drop_empty(params), force=True)
    return path


def load_params(out: Path, like: dict) -> dict:
    """The saved params in the structure of ``like``, a dict: only the entries the run saved (an
    older run may lack newer ones)."""
    path = (Path(out) / "params").resolve()
    with ocp.StandardCheckpointer() as c:
        like = {k: v for k, v in like.items() if k in c.metadata(path).item_metadata}
        restored = c.restore(path, _drop_empty(like))
    return _fill_empty(restored, like)

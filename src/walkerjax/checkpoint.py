"""Orbax checkpoints of the full train state (resume) and of the final parameters (eval).

``checkpoints/`` is an orbax ``CheckpointManager`` directory (steps are segments, named
``segment_NNNNN``: :data:`STEP_NAMES`; the state is the ``default`` item); saves are atomic (orbax
writes a temporary directory and renames it when complete) and the newest ``keep`` are kept.
Each saved directory (``checkpoints/segment_NNNNN/``, ``params/``) gets a manifest,
``walkerjax_sha256.json``: the SHA-256 of every file orbax wrote. Loading re-hashes the files
first, before anything is deserialised, and raises :class:`CheckpointError` (one line naming the
file) when one differs or is missing; restored params must also be finite. Directories written
before manifests existed load without the hash check.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

from walkerjax.config import ConfigError
from walkerjax.reporting import write_json

MANIFEST = "walkerjax_sha256.json"
# How checkpoints/ names its steps: ocp.CheckpointManager(run / "checkpoints", options=
# ocp.CheckpointManagerOptions(step_name_format=STEP_NAMES)) lists and restores them.
STEP_NAMES = ocp.step.standard_name_format(step_prefix="segment", step_format_fixed_length=5)
ITEM = "default"            # the manager's name for a single saved item


class CheckpointError(ConfigError):
    """A checkpoint or params directory that is missing, garbled (a file's SHA-256 differs from
    its manifest) or holds non-finite values."""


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


# --- manifests -------------------------------------------------------------------------------
def _file_hashes(path: Path) -> dict[str, str]:
    out = {}
    for f in sorted(p for p in path.rglob("*") if p.is_file() and p.name != MANIFEST):
        h = hashlib.sha256()
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        out[f.relative_to(path).as_posix()] = h.hexdigest()
    return out


def write_manifest(path: Path) -> None:
    """Records the SHA-256 of every file under ``path`` (a finished orbax save)."""
    path = Path(path)
    write_json(path / MANIFEST, _file_hashes(path), indent=1, sort_keys=True)


def verify(path: Path) -> None:
    """Raises :class:`CheckpointError` naming the first file under ``path`` whose SHA-256 differs
    from the manifest's, or that is missing or unlisted. No manifest (an older run): no check."""
    path = Path(path)
    if not path.is_dir():
        raise CheckpointError(f"{path}: no such checkpoint directory")
    manifest = path / MANIFEST
    if not manifest.exists():
        return
    try:
        want = json.loads(manifest.read_text())
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise CheckpointError(f"{manifest}: unreadable manifest ({e}); the checkpoint is "
                              "corrupt") from None
    have = _file_hashes(path)
    for name in sorted(set(want) | set(have)):
        if want.get(name) != have.get(name):
            why = ("is missing" if name not in have else "is not in the manifest"
                   if name not in want else "does not match its SHA-256 in " + MANIFEST)
            raise CheckpointError(f"{path / name}: {why}; the checkpoint is corrupt or was "
                                  "changed after it was written")


def check_finite(tree: Any, where: str) -> None:
    """Raises :class:`CheckpointError` naming the first float leaf of ``tree`` holding NaN or
    infinity (``where``: the file or directory it came from)."""
    for keypath, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]:
        a = np.asarray(leaf)
        if np.issubdtype(a.dtype, np.floating) and not np.all(np.isfinite(a)):
            bad = int(np.size(a) - np.isfinite(a).sum())
            raise CheckpointError(f"{where}: {jax.tree_util.keystr(keypath)} holds {bad} "
                                  f"non-finite value(s) of {a.size}; the file is corrupt or the "
                                  "run diverged")


# --- train state -----------------------------------------------------------------------------
def _dir(out: Path) -> Path:
    return (Path(out) / "checkpoints").resolve()


def save(out: Path, segment: int, state: Any, keep: int = 1) -> None:
    """Saves the train state after ``segment`` segments; the newest ``keep`` saves stay. A later
    save of the same segment (a rerun) replaces it; leftovers of interrupted saves are removed."""
    d = _dir(out)
    d.mkdir(parents=True, exist_ok=True)
    for old in d.iterdir():
        if old.is_dir() and _SEGMENT.match(old.name) and (not complete(old)
                                                          or _segment(old) >= segment):
            shutil.rmtree(old, ignore_errors=True)
    options = ocp.CheckpointManagerOptions(max_to_keep=keep, step_name_format=STEP_NAMES,
                                           enable_async_checkpointing=False, create=False)
    with ocp.CheckpointManager(d, options=options) as manager:
        manager.save(segment, args=ocp.args.StandardSave(_drop_empty(state)), force=True)
        manager.wait_until_finished()
    write_manifest(d / STEP_NAMES.build_name(segment))


_SEGMENT = re.compile(r"segment_(\d+)")


def _segment(path: Path) -> int:
    return int(_SEGMENT.match(path.name).group(1))


def complete(path: Path) -> bool:
    """Whether ``path`` is a finished save: orbax committed it (``commit_success.txt``, written
    last, or the manifest written after it). Orbax's temporary ``*.orbax-checkpoint-tmp-*``
    directories and saves cut off by a crash or kill are not."""
    return (path / MANIFEST).is_file() or (path / "commit_success.txt").is_file()


def latest(out: Path) -> Path | None:
    """The newest complete ``checkpoints/segment_NNNNN/`` (:func:`complete`), or None; a save that
    a kill interrupted is passed over, so a resume starts from the one before it."""
    d = _dir(out)
    if not d.is_dir():
        return None
    paths = [p for p in d.iterdir() if p.is_dir() and _SEGMENT.fullmatch(p.name) and complete(p)]
    return max(paths, key=_segment, default=None)


def restore(out: Path, like: Any) -> tuple[Any, int]:
    """Restores the latest train state into the structure of ``like``; returns (state, segment).
    Raises :class:`CheckpointError` when there is none, or it is garbled or does not fit."""
    path = latest(out)
    if path is None:
        raise CheckpointError(f"{_dir(out)}: no checkpoint (segment_*) to resume from")
    verify(path)
    item = path / ITEM if (path / ITEM).is_dir() else path    # saves before the manager layout
    try:
        with ocp.StandardCheckpointer() as c:
            state = _fill_empty(c.restore(item, _drop_empty(like)), like)
    except (ValueError, TypeError, KeyError, OSError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"{path}: does not restore into this run's train state ({first}); "
                              "was it written by another config or version?") from None
    return state, _segment(path)


# --- final params ----------------------------------------------------------------------------
def save_params(out: Path, params: Any, name: str = "params") -> Path:
    """Writes ``params`` to ``out/name/`` (orbax, with its SHA-256 manifest)."""
    path = (Path(out) / name).resolve()
    with ocp.StandardCheckpointer() as c:
        c.save(path, _drop_empty(params), force=True)
    write_manifest(path)
    return path


def load_params(out: Path, like: dict, name: str = "params") -> dict:
    """The params saved in ``out/name/`` in the structure of ``like``, a dict: only the entries
    the run saved (an older run may lack newer ones). Raises :class:`CheckpointError` (one line
    naming the file) when the files are garbled, do not fit ``like``, or hold non-finite values."""
    path = (Path(out) / name).resolve()
    verify(path)
    error = None
    with ocp.StandardCheckpointer() as c:
        try:
            saved = c.metadata(path).item_metadata
            if saved is None:
                raise ValueError("its orbax metadata is unreadable")
            like = {k: v for k, v in like.items() if k in saved}
            restored = c.restore(path, _drop_empty(like))
        except (ValueError, TypeError, KeyError, OSError) as e:
            error = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    if error is not None:
        raise CheckpointError(f"{path}: cannot be read as this run's params ({error}); the "
                              "files are corrupt or from another config or version")
    params = _fill_empty(restored, like)
    check_finite(params, str(path))
    return params

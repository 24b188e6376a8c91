"""Figures and videos: gait analysis, learning curves, episode videos.

All output is file based (PNG / GIF / MP4) and works on headless machines. The modules:

- :mod:`~walkerjax.viz.figures`: :func:`gait_figure`, :func:`learning_curve`.
- :mod:`~walkerjax.viz.frames`: which steps become frames, writing MP4 / GIF.
- :mod:`~walkerjax.viz.mujoco_render`: MuJoCo's OpenGL ``mujoco.Renderer`` when an offscreen GL
  (EGL or OSMesa) works, and otherwise a matplotlib stick figure, which needs nothing beyond the
  pip packages.
- :mod:`~walkerjax.viz.bipedal_render`: the BipedalWalker envs, whose course is not part of the
  MuJoCo model, get a 2-D matplotlib side view instead (:func:`render_bipedal_frames`: terrain
  and obstacles, the walker, its lidar rays, a camera following the hull).

:func:`render_video` picks the renderer.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from walkerjax.viz.bipedal_render import (BIPEDAL_COLORS, BIPEDAL_VIEW_WIDTH, _render_bipedal,
                                          bipedal_geometry, bipedal_view, is_bipedal,
                                          render_bipedal_frames, terrain_height)
from walkerjax.viz.figures import gait_figure, learning_curve
from walkerjax.viz.frames import _frame_indices, mp4_available
from walkerjax.viz.mujoco_render import _gl_candidates, _mj_model, _render_gl, _render_stick

__all__ = ["BIPEDAL_COLORS", "BIPEDAL_VIEW_WIDTH", "bipedal_geometry", "bipedal_view",
           "gait_figure", "is_bipedal", "last_render_method", "learning_curve", "mp4_available",
           "render_bipedal_frames", "render_video", "terrain_height"]

# How the last render_video call made its frames: "gl:<MUJOCO_GL backend>", "stick" or
# "bipedal2d".
last_render_method: str | None = None


def render_video(env: Any, qpos_sequence: np.ndarray, path: str | os.PathLike, fps: float = 30,
                 width: int | None = None, height: int | None = None, *, dt: float | None = None,
                 method: str = "auto", terrain: Any = None, title: str | None = None) -> str:
    """Writes a video of ``qpos_sequence`` (T, nq), sampled every ``dt`` seconds (default
    ``env.dt``), subsampled to ``fps``. Returns the written path.

    ``method``: ``"gl"`` (MuJoCo's offscreen renderer, tried with the ``MUJOCO_GL`` backend set,
    else EGL then OSMesa, in a subprocess so a broken GL cannot crash the caller), ``"stick"``
    (a matplotlib stick figure, always available) or ``"auto"`` (GL, falling back to stick). The
    format follows ``path``'s suffix: ``.mp4`` when an ffmpeg writer (imageio-ffmpeg or av) is
    installed, otherwise a ``.gif`` beside it. :data:`last_render_method` records what was used.
    ``width`` x ``height`` default to 480 x 320 (600 x 400 for the BipedalWalker).

    BipedalWalker envs (or any call with a ``terrain``) get the 2-D side view of
    :func:`render_bipedal_frames` instead (``method`` ``"auto"`` or ``"stick"``;
    :data:`last_render_method` ``"bipedal2d"``): ``terrain`` is the episode's course (e.g.
    ``jax.tree.map(lambda a: a[0], traj["terrain"])`` for episode 0 of a rollout), drawn with the
    walker and its lidar rays; ``title`` goes in the corner. ``method="gl"`` renders the MuJoCo
    model there too, which has no terrain.
    """
    global last_render_method
    if method not in ("auto", "gl", "stick"):
        raise ValueError(f"method must be 'auto', 'gl' or 'stick', got {method!r}")
    model = _mj_model(env)
    qpos = np.asarray(qpos_sequence, np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq or len(qpos) == 0:
        raise ValueError(f"qpos_sequence must have shape (T, {model.nq}), got {qpos.shape}")
    if dt is None:
        dt = float(env.dt) if hasattr(env, "dt") else float(model.opt.timestep)
    path = str(path)
    if not path.endswith((".gif", ".mp4")) or (path.endswith(".mp4") and not mp4_available()):
        path = os.path.splitext(path)[0] + ".gif"
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    qpos = qpos[_frame_indices(len(qpos), dt, fps)]
    if method != "gl" and (terrain is not None or is_bipedal(env)):
        _render_bipedal(qpos, terrain, 1.0 / fps, path, fps, width or 600, height or 400, title)
        last_render_method = "bipedal2d"
        return path
    width, height = width or 480, height or 320
    if method in ("auto", "gl"):
        gl = _render_gl(model, qpos, path, fps, width, height)
        if gl is not None:
            last_render_method = f"gl:{gl}"
            return path
        if method == "gl":
            raise RuntimeError("no working offscreen OpenGL (tried MUJOCO_GL="
                               f"{', '.join(_gl_candidates()) or 'none'})")
    _render_stick(model, qpos, 1.0 / fps, path, fps, width, height)
    last_render_method = "stick"
    return path
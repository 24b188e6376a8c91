"""MuJoCo model renderers: MuJoCo's offscreen OpenGL renderer (in a subprocess, so a broken GL
cannot crash the caller) and a matplotlib stick figure drawn from native-MuJoCo kinematics, which
needs nothing beyond the pip packages; plus the model lookups the gait figure shares."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from walkerjax.viz import frames as frame_io

# MUJOCO_GL backends that failed once in this process: not tried again.
_GL_FAILED: set[str] = set()


def _mj_model(env_or_model: Any) -> mujoco.MjModel:
    """The MjModel of an env (``.mj_model``, possibly behind wrappers) or the model itself."""
    if isinstance(env_or_model, mujoco.MjModel):
        return env_or_model
    model = getattr(env_or_model, "mj_model", None)
    if model is None:
        model = getattr(getattr(env_or_model, "unwrapped", None), "mj_model", None)
    if model is None:
        raise TypeError(f"expected an env with .mj_model or a mujoco.MjModel, got "
                        f"{type(env_or_model).__name__}")
    return model


def _kinematics(model: mujoco.MjModel, qpos: np.ndarray):
    """Body positions / orientations and geom poses for each row of ``qpos`` (native MuJoCo)."""
    data = mujoco.MjData(model)
    T = qpos.shape[0]
    xpos = np.empty((T, model.nbody, 3))
    xmat = np.empty((T, model.nbody, 9))
    gpos = np.empty((T, model.ngeom, 3))
    gmat = np.empty((T, model.ngeom, 9))
    for t in range(T):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        xpos[t], xmat[t] = data.xpos, data.xmat
        gpos[t], gmat[t] = data.geom_xpos, data.geom_xmat
    return xpos, xmat, gpos, gmat


def _root_body(model: mujoco.MjModel) -> int:
    """The first body below the world (the torso / trunk of a floating-base robot)."""
    for b in range(1, model.nbody):
        if model.body_parentid[b] == 0:
            return b
    return 0


_GL_SCRIPT = r"""
import sys, numpy as np, mujoco
model_path, qpos_path, out_path, fps, width, height = sys.argv[1:7]
fps, width, height = float(fps), int(width), int(height)
# load viz/frames.py on its own: importing the walkerjax package would import JAX (and maybe grab
# a GPU)
import importlib.util
spec = importlib.util.spec_from_file_location("_walkerjax_frames", sys.argv[7])
frame_io = importlib.util.module_from_spec(spec)
spec.loader.exec_module(frame_io)
m = mujoco.MjModel.from_binary_path(model_path)
m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), width)
m.vis.global_.offheight = max(int(m.vis.global_.offheight), height)
d = mujoco.MjData(m)
qpos = np.load(qpos_path)
r = mujoco.Renderer(m, height, width)
cam = mujoco.MjvCamera()
if m.ncam > 0:
    cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
    cam.fixedcamid = 0
else:
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = 1
    cam.distance, cam.azimuth, cam.elevation = 2.5 * float(m.stat.extent), 90.0, -10.0
frames = []
for q in qpos:
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    r.update_scene(d, camera=cam)
    frames.append(r.render().copy())
r.close()
frame_io._write_frames(frames, out_path, fps)
print("WALKERJAX_RENDER_OK", len(frames), flush=True)
"""


def _gl_candidates() -> list[str]:
    env = os.environ.get("MUJOCO_GL", "").strip().lower()
    if env in ("disable", "disabled", "off", "false", "0"):
        return []
    if env:
        return [env]
    cands = ["egl", "osmesa"]
    if os.environ.get("DISPLAY"):
        cands.append("glfw")
    return cands


def _render_gl(model: mujoco.MjModel, qpos: np.ndarray, path: str, fps: float, width: int,
               height: int, timeout: float = 300.0) -> str | None:
    """Renders with mujoco.Renderer in a subprocess (a broken GL cannot crash us); returns the
    MUJOCO_GL backend that worked, or None."""
    frames_file = str(Path(frame_io.__file__).resolve())
    with tempfile.TemporaryDirectory() as tmp:
        mpath, qpath = os.path.join(tmp, "model.mjb"), os.path.join(tmp, "qpos.npy")
        mujoco.mj_saveModel(model, mpath, None)
        np.save(qpath, qpos)
        for gl in _gl_candidates():
            if gl in _GL_FAILED:
                continue
            env = dict(os.environ, MUJOCO_GL=gl, XLA_PYTHON_CLIENT_PREALLOCATE="false")
            if gl in ("egl", "osmesa"):
                env["PYOPENGL_PLATFORM"] = gl
            try:
                res = subprocess.run([sys.executable, "-c", _GL_SCRIPT, mpath, qpath, path,
                                      str(fps), str(width), str(height), frames_file],
                                     env=env, capture_output=True, text=True, timeout=timeout)
                # EGL may complain while tearing down at exit; the marker means the file is done.
                ok = "WALKERJAX_RENDER_OK" in res.stdout and os.path.exists(path)
            except (OSError, subprocess.SubprocessError):
                ok = False
            if ok:
                return gl
            _GL_FAILED.add(gl)
    return None


def _nice_step(x: float) -> float:
    """1, 2 or 5 times a power of ten, at least ``x``."""
    p = 10.0 ** np.floor(np.log10(x))
    return float(next(m * p for m in (1, 2, 5, 10) if m * p >= x))


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (monotone chain) of 2-D points, counter-clockwise."""
    pts = sorted(map(tuple, np.round(points, 9)))
    if len(pts) <= 2:
        return np.asarray(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.asarray(lower[:-1] + upper[:-1])


class _GeomTypes:
    """The geom types the stick figure draws, as ints (``model.geom_type`` holds ints)."""
    mjGEOM_PLANE, mjGEOM_SPHERE, mjGEOM_CAPSULE, mjGEOM_ELLIPSOID = (
        int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_SPHERE),
        int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_ELLIPSOID))
    mjGEOM_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
    mjGEOM_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)


def _render_stick(model: mujoco.MjModel, qpos: np.ndarray, dt_frame: float, path: str,
                  fps: float, width: int, height: int) -> str:
    """Side view (x-z) stick figure drawn with matplotlib from native-MuJoCo kinematics."""
    from matplotlib.patches import Circle, Polygon

    xpos, _, gpos, gmat = _kinematics(model, qpos)
    G = _GeomTypes
    root = _root_body(model)

    def rgba(g):
        mat = model.geom_matid[g]
        c = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
        return tuple(np.clip(c[:3], 0, 1)) + (1.0,)

    ground_z = [float(model.geom_pos[g][2]) for g in range(model.ngeom)
                if int(model.geom_type[g]) == G.mjGEOM_PLANE and model.geom_bodyid[g] == 0]
    drawn = [g for g in range(model.ngeom)
             if model.geom_bodyid[g] != 0 and model.geom_group[g] < 3
             and model.geom_rgba[g][3] > 0 and int(model.geom_type[g]) in (
                 G.mjGEOM_SPHERE, G.mjGEOM_CAPSULE, G.mjGEOM_CYLINDER, G.mjGEOM_ELLIPSOID,
                 G.mjGEOM_BOX)]
    bones = [(int(model.body_parentid[b]), b) for b in range(1, model.nbody)
             if model.body_parentid[b] != 0]

    # window: fixed height covering the motion, equal aspect, following the root body in x
    zmax = float(np.max(gpos[:, drawn, 2]) if drawn else np.max(xpos[:, 1:, 2]))
    zmin = min(ground_z + [float(np.min(xpos[:, 1:, 2]))])
    scale = max(zmax - zmin, 0.05)
    z_lo, z_hi = zmin - 0.15 * scale, zmax + 0.15 * scale
    span_z = z_hi - z_lo
    pts_x = gpos[:, drawn, 0] if drawn else xpos[:, 1:, 0]
    half_w = float(np.max(np.abs(pts_x - xpos[:, root, 0][:, None]))) + 0.1 * scale
    span_x = max(span_z * width / height, 2.4 * half_w)
    if span_x > span_z * width / height:   # a long robot: widen the view, keep the ground low
        span_z = span_x * height / width
        z_hi = z_lo + span_z
    px_per_m = height / span_z
    pt_per_m = px_per_m * 72.0 / 100.0

    fig = Figure(figsize=(width / 100, height / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_axis_off()
    ax.set_ylim(z_lo, z_hi)
    ax.set_aspect("equal", adjustable="datalim")
    x_all = xpos[:, root, 0]
    xa, xb = float(x_all.min()) - span_x, float(x_all.max()) + span_x
    step = _nice_step(span_x / 6)
    for gz in ground_z:
        ax.fill_between([xa, xb], [z_lo - 1, z_lo - 1], [gz, gz], color="0.85", zorder=0)
        ax.plot([xa, xb], [gz, gz], color="0.3", lw=1.5, zorder=1)
        for j, xt in enumerate(np.arange(np.floor(xa / step) * step, xb, step)):
            major = round(xt / step) % 2 == 0
            ax.plot([xt, xt], [gz, gz - (0.04 if major else 0.02) * span_z], color="0.3", lw=1,
                    zorder=1)
            if major:
                ax.text(xt, gz - 0.05 * span_z, f"{round(xt / step) * step + 0.0:.6g} m",
                        ha="center", va="top", fontsize=7,
                        color="0.3", zorder=1)

    bone_lines = [ax.plot([], [], color="0.4", lw=2, zorder=2)[0] for _ in bones]
    artists = []   # (geom id, kind, artist, half length / half sizes)
    for g in drawn:
        gt, size = int(model.geom_type[g]), model.geom_size[g]
        depth = -float(gpos[0, g, 1])   # camera looks along +y: smaller y is closer
        z = 3 + depth
        if gt in (G.mjGEOM_CAPSULE, G.mjGEOM_CYLINDER):
            lw = max(1.0, 2 * size[0] * pt_per_m)
            line = ax.plot([], [], color=rgba(g), lw=lw, solid_capstyle="round"
                           if gt == G.mjGEOM_CAPSULE else "butt", zorder=z)[0]
            artists.append((g, "seg", line, float(size[1])))
        elif gt in (G.mjGEOM_SPHERE, G.mjGEOM_ELLIPSOID):
            radius = float(size[0] if gt == G.mjGEOM_SPHERE else max(size[0], size[2]))
            circ = Circle((0, 0), radius, color=rgba(g), zorder=z + 0.01)
            ax.add_patch(circ)
            artists.append((g, "circle", circ, None))
        else:
            poly = Polygon(np.zeros((4, 2)), closed=True, color=rgba(g), zorder=z)
            ax.add_patch(poly)
            artists.append((g, "box", poly, np.asarray(size[:3])))
    label = ax.text(0.02, 0.96, "", transform=ax.transAxes, va="top", fontsize=9,
                    family="monospace", zorder=10)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])

    frames = []
    x_start = float(x_all[0])
    for k in range(qpos.shape[0]):
        xc = float(xpos[k, root, 0])
        ax.set_xlim(xc - span_x / 2, xc + span_x / 2)
        for line, (p, b) in zip(bone_lines, bones):
            line.set_data([xpos[k, p, 0], xpos[k, b, 0]], [xpos[k, p, 2], xpos[k, b, 2]])
        for g, kind, art, extra in artists:
            c = gpos[k, g]
            R = gmat[k, g].reshape(3, 3)
            if kind == "seg":
                a, b = c - R[:, 2] * extra, c + R[:, 2] * extra
                art.set_data([a[0], b[0]], [a[2], b[2]])
            elif kind == "circle":
                art.center = (c[0], c[2])
            else:
                corners = c + (signs * extra) @ R.T
                art.set_xy(_hull(corners[:, [0, 2]]))
        label.set_text(f"t = {k * dt_frame:5.2f} s   x = {xc - x_start:5.2f} m")
        canvas.draw()
        frames.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    return frame_io._write_frames(frames, path, fps)


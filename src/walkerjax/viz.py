"""Figures and videos: gait analysis, learning curves, episode videos.

All output is file based (PNG / GIF / MP4), drawn on matplotlib ``Figure`` objects with the Agg
canvas (pyplot and its global backend are never touched), so it works on headless machines.
:func:`render_video` uses MuJoCo's OpenGL ``mujoco.Renderer`` when an offscreen
GL (EGL or OSMesa) works, and otherwise draws a stick figure with matplotlib, which needs nothing
beyond the pip packages. The BipedalWalker envs, whose course is not part of the MuJoCo model, get
a 2-D matplotlib side view instead (:func:`render_bipedal_frames`: terrain and obstacles, the
walker, its lidar rays, a camera following the hull).
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable, Sequence

import matplotlib
import mujoco
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

# How the last render_video call made its frames: "gl:<MUJOCO_GL backend>" or "stick".
last_render_method: str | None = None
_GL_FAILED: set[str] = set()


# --- model helpers ---------------------------------------------------------------------------
def _mj_model(env_or_model: Any) -> mujoco.MjModel:
    if isinstance(env_or_model, mujoco.MjModel):
        return env_or_model
    model = getattr(env_or_model, "mj_model", None)
    if model is None:
        model = getattr(getattr(env_or_model, "unwrapped", None), "mj_model", None)
    if model is None:
        raise TypeError(f"expected an env with .mj_model or a mujoco.MjModel, got "
                        f"{type(env_or_model).__name__}")
    return model


def _actuated_joints(model: mujoco.MjModel) -> list[int]:
    joints = []
    for a in range(model.nu):
        if int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT):
            j = int(model.actuator_trnid[a, 0])
            if j not in joints:
                joints.append(j)
    return joints


def _pitch_from_xmat(xmat: np.ndarray) -> np.ndarray:
    """Rotation about world y of a body (rad, + = nose down for x forward, z up)."""
    R = xmat.reshape(xmat.shape[:-1] + (3, 3)) if xmat.shape[-1] == 9 else xmat
    return np.arctan2(R[..., 0, 2], R[..., 2, 2])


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


def _foot_names(model: mujoco.MjModel | None, n: int) -> list[str]:
    if model is not None:
        for names in ([model.body(b).name for b in range(model.nbody)],
                      [model.geom(g).name for g in range(model.ngeom)]):
            names = [s for s in names if "foot" in s.lower()]
            if len(names) == n:
                return [s.replace("_", " ") for s in names]
    return [f"foot {i}" for i in range(n)]


def _intervals(mask: np.ndarray, t: np.ndarray, dt: float) -> list[tuple[float, float]]:
    """(start, width) spans of consecutive True entries of ``mask`` sampled at times ``t``."""
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        if (not m or i == len(mask) - 1) and start is not None:
            end = i if m else i - 1
            out.append((t[start] - dt / 2, (end - start + 1) * dt))
            start = None
    return out


# --- gait figure -----------------------------------------------------------------------------
def gait_figure(traj: dict, dt: float, env_index: int = 0, path: str | os.PathLike = "gait.png",
                *, model: Any = None, title: str | None = None,
                t_max: float | None = None) -> str:
    """A gait-analysis figure of one episode of a :func:`walkerjax.evaluation.rollout` trajectory.

    Panels: actuated joint positions and velocities vs time (hinges in rad, slides in m), torso
    pitch and forward speed, a foot-contact Gantt chart with foot heights, and the torso path in
    the x-z plane. ``model`` (an env or MjModel) names the joints and gives the torso pose through
    kinematics; the trajectory needs ``qpos`` (``record_qpos=True``) for the joint and torso panels.
    ``t_max`` limits the time-series panels to the first ``t_max`` seconds. Returns the path.

    For a BipedalWalker ``model`` (its joints have no MuJoCo actuators: each is a rotor and a
    clutch hinge) the panels show the four joint angles and speeds [hip 0, knee 0, hip 1, knee 1]
    (rotor + clutch, as ``bipedal_walker.joint_angles``, less the Box2D reference angles where the
    env has them: the observation's angles), the hull angle (``qpos[2]``, + = nose up),
    the lower legs' ground contact (``traj["foot_contact"]``, the observation's flags) and their
    clearance above the terrain (lowest corner of each lower leg minus the terrain height there,
    from ``traj["terrain"]``), and the hull origin's path drawn over the course's profile. Leg 0
    is the light leg of :func:`render_video`, leg 1 the dark one.
    """
    i = env_index
    alive = np.asarray(traj["alive"])[:, i] > 0
    n = int(alive.sum())
    if n == 0:
        raise ValueError(f"env {i} has no alive steps to plot")
    t = (np.arange(n) + 1) * dt
    bipedal = is_bipedal(model)
    mj = _mj_model(model) if model is not None else None
    qpos = np.asarray(traj["qpos"])[:n, i] if "qpos" in traj else None
    qvel = np.asarray(traj["qvel"])[:n, i] if "qvel" in traj else None
    if qvel is None and qpos is not None:
        qvel = np.gradient(qpos, dt, axis=0)
    q_all = qpos
    if qpos is not None and "qpos0" in traj:
        q_all = np.concatenate([np.asarray(traj["qpos0"])[i][None], qpos])
    terrain = None
    if bipedal and traj.get("terrain") is not None:
        tr = traj["terrain"]
        terrain = _one_terrain(type(tr)(*(np.asarray(a)[i] for a in tr)))

    # joints: (label, positions (n,), velocities (n,), is_slide)
    joints = []
    if qpos is not None:
        if bipedal:
            from walkerjax.envs import bipedal_walker as bw
            ang, vel = bw.box2d_joint_angles(qpos), bw.joint_angles(qvel)   # the observation's
            joints = [(f"{name[:-1]} {name[-1]}", ang[:, k], vel[:, k], False)
                      for k, name in enumerate(bw.JOINTS)]
        elif mj is not None:
            for j in _actuated_joints(mj):
                jt = int(mj.jnt_type[j])
                if jt in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                    qa, da = int(mj.jnt_qposadr[j]), int(mj.jnt_dofadr[j])
                    joints.append((mj.joint(j).name.replace("_", " "), qpos[:, qa], qvel[:, da],
                                   jt == int(mujoco.mjtJoint.mjJNT_SLIDE)))
        else:
            joints = [(f"qpos[{k}]", qpos[:, k], qvel[:, k], False) for k in range(qpos.shape[1])]
    hinges = [j for j in joints if not j[3]]
    slides = [j for j in joints if j[3]]

    # torso pose
    torso = "hull" if bipedal else "torso"
    if qpos is not None and bipedal:
        torso_xz = q_all[:, :2]
        pitch = qpos[:, 2]
    elif qpos is not None and mj is not None:
        xpos, xmat, _, _ = _kinematics(mj, q_all)
        root = _root_body(mj)
        torso_xz = xpos[:, root][:, [0, 2]]
        pitch = _pitch_from_xmat(xmat[-n:, root])
    else:
        torso_xz = pitch = None
    if torso_xz is not None:
        torso_t = np.arange(len(q_all)) * dt + (dt if "qpos0" not in traj else 0.0)

    rows = [("hinge", hinges)] if hinges else []
    if slides:
        rows.append(("slide", slides))
    n_rows = len(rows) + 3
    fig = Figure(figsize=(13, 2.6 * n_rows), layout="constrained")
    FigureCanvasAgg(fig)
    gs = fig.add_gridspec(n_rows, 2)
    tlim = (0.0, min(t[-1], t_max) if t_max else t[-1])
    colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]

    r = 0
    for kind, js in rows:
        ax_p, ax_v = fig.add_subplot(gs[r, 0]), fig.add_subplot(gs[r, 1])
        unit, vunit = ("rad", "rad/s") if kind == "hinge" else ("m", "m/s")
        for c, (name, pos, vel, _) in enumerate(js):
            ax_p.plot(t, pos, color=colors[c % len(colors)], lw=1.2, label=name)
            ax_v.plot(t, vel, color=colors[c % len(colors)], lw=1.0, label=name)
        if kind == "hinge":
            ylab, vlab, ttl, vttl = ("joint angle", "joint velocity", "joint angles (hinge joints)",
                                     "joint angular velocities")
            if bipedal:
                ttl = "joint angles (rotor + clutch hinge, Box2D convention)"
        else:
            ylab, vlab, ttl, vttl = ("joint position", "joint velocity",
                                     "prismatic joint positions", "prismatic joint velocities")
        ax_p.set(ylabel=f"{ylab} [{unit}]", xlabel="time [s]", xlim=tlim, title=ttl)
        ax_v.set(ylabel=f"{vlab} [{vunit}]", xlabel="time [s]", xlim=tlim, title=vttl)
        for ax in (ax_p, ax_v):
            ax.grid(alpha=0.3)
            if len(js) <= 4:
                ax.legend(loc="best", fontsize=8, ncol=len(js), framealpha=0.85)
        if len(js) > 4:   # many joints: one legend outside the velocity panel
            ax_v.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7,
                        ncol=1 if len(js) <= 12 else 2, borderaxespad=0)
        r += 1

    # torso pitch and forward speed
    ax_pitch, ax_speed = fig.add_subplot(gs[r, 0]), fig.add_subplot(gs[r, 1])
    if pitch is not None:
        ax_pitch.plot(t, np.degrees(pitch), color="tab:purple", lw=1.2)
    else:
        ax_pitch.text(0.5, 0.5, "no qpos / model recorded", ha="center",
                      transform=ax_pitch.transAxes)
    if bipedal:
        ax_pitch.set(xlabel="time [s]", ylabel="hull angle [deg]",
                     title="hull angle (+ = nose up)", xlim=tlim)
    else:
        ax_pitch.set(xlabel="time [s]", ylabel="torso pitch [deg]", title="torso pitch",
                     xlim=tlim)
    if "forward_velocity" in traj:
        v = np.asarray(traj["forward_velocity"])[:n, i]
        ax_speed.plot(t, v, color="tab:green", lw=0.8, alpha=0.6, label="per control step")
        w = max(1, int(round(1.0 / dt)))
        if n >= w:
            smooth = np.convolve(v, np.ones(w) / w, mode="valid")
            ax_speed.plot(t[w - 1:], smooth, color="k", lw=1.5, label="1 s moving average")
        ax_speed.legend(loc="lower right", fontsize=8)
    ax_speed.set(xlabel="time [s]", ylabel="forward speed [m/s]",
                 title=f"{torso} forward speed", xlim=tlim)
    for ax in (ax_pitch, ax_speed):
        ax.grid(alpha=0.3)
    r += 1

    # contacts (Gantt) and foot heights
    ax_c, ax_h = fig.add_subplot(gs[r, 0]), fig.add_subplot(gs[r, 1])
    heights = np.asarray(traj["foot_heights"])[:n, i] if "foot_heights" in traj else None
    height_title = "foot heights"
    if bipedal and heights is None and qpos is not None and terrain is not None:
        legs = bipedal_geometry(qpos)["legs"][:, [1, 3]]            # (n, 2, 4, 2) lower legs
        heights = np.min(legs[..., 1] - terrain_height(terrain, legs[..., 0]), axis=-1)
        height_title = "lower legs' clearance above the terrain (lowest corner)"
    contact = np.asarray(traj["foot_contact"])[:n, i] > 0 if "foot_contact" in traj else None
    n_feet = (contact if contact is not None else heights).shape[1] if (
        contact is not None or heights is not None) else 0
    names = (["leg 0 (light)", "leg 1 (dark)"] if bipedal and n_feet == 2
             else _foot_names(mj, n_feet))
    if contact is not None:
        for f in range(n_feet):
            spans = _intervals(contact[:, f], t, dt)
            ax_c.broken_barh(spans, (f - 0.35, 0.7), color=colors[f % len(colors)])
            duty = contact[:, f].mean()
            names[f] = f"{names[f]}\n(duty {duty:.0%})"
        ax_c.set_yticks(range(n_feet), names)
        ax_c.set_ylim(-0.6, n_feet - 0.4)
        ax_c.invert_yaxis()
    else:
        ax_c.text(0.5, 0.5, "no contact signal", ha="center", transform=ax_c.transAxes)
    ax_c.set(xlabel="time [s]", xlim=tlim, title="lower-leg ground contact (bars = contact)"
             if bipedal else "foot-ground contact (bars = stance)")
    ax_c.grid(alpha=0.3, axis="x")
    if heights is not None:
        for f in range(n_feet):
            ax_h.plot(t, heights[:, f], color=colors[f % len(colors)], lw=1.0,
                      label=names[f].split("\n")[0])
        ax_h.legend(loc="upper right", fontsize=8)
    else:
        ax_h.text(0.5, 0.5, "no foot heights", ha="center", transform=ax_h.transAxes)
    ax_h.set(xlabel="time [s]", ylabel="foot height [m]", title=height_title, xlim=tlim)
    ax_h.grid(alpha=0.3)
    r += 1

    # torso path x-z
    ax_path = fig.add_subplot(gs[r, :])
    if torso_xz is not None:
        if terrain is not None:
            xs = np.linspace(torso_xz[:, 0].min() - 1.0, torso_xz[:, 0].max() + 1.0, 800)
            ys = terrain_height(terrain, xs)
            ax_path.fill_between(xs, ys.min() - 0.5, ys, color=_rgb("ground"), alpha=0.6, lw=0,
                                 zorder=0, label="terrain")
        ax_path.plot(torso_xz[:, 0], torso_xz[:, 1], color="0.75", lw=0.8, zorder=1)
        sc = ax_path.scatter(torso_xz[:, 0], torso_xz[:, 1], c=torso_t, s=3, cmap="viridis",
                             zorder=2)
        ax_path.plot(torso_xz[[0], 0], torso_xz[[0], 1], "o", color="k", ms=5, label="start")
        ax_path.plot(torso_xz[[-1], 0], torso_xz[[-1], 1], "s", color="k", ms=5, label="end")
        fig.colorbar(sc, ax=ax_path, label="time [s]", pad=0.01)
        ax_path.legend(loc="best", fontsize=8)
    elif "x_position" in traj:
        x = np.asarray(traj["x_position"])[:n, i]
        ax_path.plot(t, x)
    if bipedal:
        ax_path.set(xlabel="hull x (forward) [m]", ylabel="hull y (height) [m]",
                    title="hull origin path over the terrain")
    else:
        ax_path.set(xlabel="torso x (forward) [m]", ylabel="torso z (height) [m]",
                    title="torso (centre of mass) path in the sagittal plane")
    ax_path.grid(alpha=0.3)

    if "fell" in traj:     # the env tells falls from other terminations (a finish line)
        fell = bool((np.asarray(traj["fell"])[:n, i] > 0).any())
    else:
        fell = bool(np.asarray(traj["done"])[:n, i].sum() > 0 and (
            "truncation" not in traj or np.asarray(traj["truncation"])[:n, i].sum() == 0))
    finished = "finished" in traj and bool((np.asarray(traj["finished"])[:n, i] > 0).any())
    status = "fell" if fell else "finished" if finished else "did not fall"
    if "x0" in traj and "x_position" in traj:
        dist = float(np.asarray(traj["x_position"])[n - 1, i] - np.asarray(traj["x0"])[i])
        summary = (f"episode {i}: {n * dt:.2f} s, distance {dist:.2f} m, "
                   f"mean speed {dist / (n * dt):.2f} m/s, {status}")
    else:
        summary = f"episode {i}: {n * dt:.2f} s"
    if "reward" in traj:
        summary += f", return {float(np.asarray(traj['reward'])[:n, i].sum()):.1f}"
    fig.suptitle(f"{title}\n{summary}" if title else summary, fontsize=12)
    path = str(path)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path


# --- learning curve --------------------------------------------------------------------------
def learning_curve(metrics: dict, path: str | os.PathLike, x: str = "env_steps",
                   ys: Sequence[str] = ("episode_return",), title: str | None = None) -> str:
    """One panel per ``ys`` key of ``metrics`` (dict of equal-length sequences) against ``x``
    (the sample index when ``metrics`` has no ``x``). Missing ``ys`` keys are skipped; none
    present is an error. Returns the path."""
    if isinstance(ys, str):
        ys = (ys,)
    present = [k for k in ys if k in metrics]
    if not present:
        raise KeyError(f"none of {list(ys)} in metrics; available: {sorted(metrics)}")
    xs = np.asarray(metrics[x], np.float64) if x in metrics else None
    fig = Figure(figsize=(7, 2.8 * len(present)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(present), 1, squeeze=False, sharex=True)
    for ax, k in zip(axes[:, 0], present):
        y = np.asarray(metrics[k], np.float64).reshape(len(metrics[k]), -1)
        xv = xs if xs is not None else np.arange(len(y))
        ax.plot(xv[:len(y)], y, lw=1.3)
        ax.set_ylabel(k.replace("_", " "))
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel(x.replace("_", " ") if xs is not None else "iteration")
    if title:
        fig.suptitle(title)
    path = str(path)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path


# --- video -----------------------------------------------------------------------------------
def mp4_available() -> bool:
    """Whether imageio can write MP4 (needs the imageio-ffmpeg or av package)."""
    return any(importlib.util.find_spec(m) is not None for m in ("imageio_ffmpeg", "av"))


def _frame_indices(T: int, dt: float, fps: float) -> np.ndarray:
    duration = (T - 1) * dt
    n_frames = int(np.floor(duration * fps + 1e-9)) + 1
    idx = np.round(np.arange(n_frames) / fps / dt).astype(int)
    return np.clip(idx, 0, T - 1)


def _write_frames(frames, path: str, fps: float) -> str:
    if path.endswith(".mp4"):
        import imageio.v2 as imageio
        imageio.mimwrite(path, list(frames), fps=fps, macro_block_size=1)
        return path
    from PIL import Image
    images = [Image.fromarray(np.asarray(f)[..., :3]) for f in frames]
    # GIF delays are whole centiseconds: alternate them (30 fps -> 30, 30, 40 ms) for real time.
    ends = np.round(np.arange(len(images) + 1) * 100.0 / fps).astype(int)
    durations = [int(10 * max(2, d)) for d in np.diff(ends)]
    images[0].save(path, save_all=True, append_images=images[1:], loop=0,
                   duration=durations if len(images) > 1 else durations[0], optimize=False)
    return path


_GL_SCRIPT = r"""
import sys, numpy as np, mujoco
model_path, qpos_path, out_path, fps, width, height = sys.argv[1:7]
fps, width, height = float(fps), int(width), int(height)
# load this file on its own: importing the walkerjax package would import JAX (and maybe grab a GPU)
import importlib.util
spec = importlib.util.spec_from_file_location("_walkerjax_viz", sys.argv[7])
viz = importlib.util.module_from_spec(spec)
spec.loader.exec_module(viz)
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
viz._write_frames(frames, out_path, fps)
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
    this_file = str(Path(__file__).resolve())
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
                                      str(fps), str(width), str(height), this_file],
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
    return _write_frames(frames, path, fps)


# --- BipedalWalker: 2-D side view with terrain and lidar ---------------------------------------
# Gymnasium's BipedalWalker colours (RGB 0-255): sky, terrain fill and edge, obstacle boxes, hull,
# the two legs (light = legs[0, 1], dark = legs[2, 3]), lidar rays, the start flag.
BIPEDAL_COLORS = {
    "sky": (215, 215, 255), "ground": (102, 153, 76), "ground_edge": (76, 230, 76),
    "box": (255, 255, 255), "box_edge": (153, 153, 153),
    "hull": (127, 51, 229), "hull_edge": (76, 76, 127),
    "leg0": (178, 101, 152), "leg0_edge": (127, 76, 101),
    "leg1": (128, 51, 102), "leg1_edge": (77, 26, 51),
    "lidar": (255, 0, 0), "flag": (230, 51, 0), "finish": (20, 20, 20),
}
BIPEDAL_VIEW_WIDTH = 12.0    # m of course across a frame
_BIPEDAL_LEFT = 0.3          # hull origin this far (fraction of the view) from the left edge
_BIPEDAL_HULL_Z = 0.62       # ... and this far from the bottom (smoothed, see bipedal_view)


def _rgb(name: str) -> tuple[float, float, float]:
    return tuple(c / 255.0 for c in BIPEDAL_COLORS[name])


def is_bipedal(env: Any) -> bool:
    """Whether ``env`` (possibly wrapped) is a
    :class:`walkerjax.envs.bipedal_walker.BipedalWalker`."""
    if env is None or isinstance(env, mujoco.MjModel):
        return False
    from walkerjax.envs.bipedal_walker import BipedalWalker
    return isinstance(getattr(env, "unwrapped", env), BipedalWalker)


def _one_terrain(terrain: Any):
    """One episode's terrain (a ``Terrain`` of numpy / JAX arrays) as a ``Terrain`` of numpy
    arrays."""
    from walkerjax.envs.bipedal_terrain import Terrain
    t = Terrain(*(np.asarray(a) for a in (terrain.x, terrain.y, terrain.box_lo, terrain.box_hi,
                                          terrain.box_count)))
    if t.x.ndim != 1 or t.box_lo.ndim != 2 or t.box_count.ndim != 0:
        raise ValueError(f"expected one episode's terrain (x of shape (L,)), got x {t.x.shape}: "
                         "index the batch first, e.g. jax.tree.map(lambda a: a[0], terrain)")
    return t


def terrain_height(terrain: Any, x: np.ndarray) -> np.ndarray:
    """Numpy :func:`walkerjax.envs.bipedal_terrain.height_at`: the top of the terrain at ``x``."""
    t = _one_terrain(terrain)
    x = np.asarray(x, np.float64)
    h = np.interp(x, t.x, t.y)
    n = int(t.box_count)
    lo, hi = t.box_lo[:n], t.box_hi[:n]
    cover = (x[..., None] >= lo[:, 0]) & (x[..., None] <= hi[:, 0])
    top = np.max(np.where(cover, hi[:, 1], -np.inf), -1, initial=-np.inf)
    return np.maximum(h, top)


_BIPEDAL_GEOM_FN = None


def bipedal_geometry(qpos: np.ndarray, terrain: Any = None,
                     lidar: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """World-frame drawing geometry of BipedalWalker states ``qpos`` (T, 11), computed with the
    env's own functions (``bipedal_walker.leg_polygons``, ``_transform``,
    ``bipedal_terrain.lidar``):

    ``hull`` (T, 5, 2) hull polygon, ``legs`` (T, 4, 4, 2) leg boxes [upper0, lower0, upper1,
    lower1], ``origin`` (T, 2) hull origin (the lidar's), and with a ``terrain`` or the
    observations' ``lidar`` fractions (T, 10): ``lidar`` (T, 10) fractions and ``ray_end``
    (T, 10, 2) the rays' hit points (the full 160/30 m where a ray hits nothing).
    """
    global _BIPEDAL_GEOM_FN
    import jax
    import jax.numpy as jnp

    from walkerjax.envs import bipedal_terrain as bt
    from walkerjax.envs import bipedal_walker as bw
    qpos = np.asarray(qpos, np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != 11:
        raise ValueError(f"expected BipedalWalker qpos of shape (T, 11), got {qpos.shape}")
    if _BIPEDAL_GEOM_FN is None:
        hull_local = jnp.asarray(bw.HULL_POLY, jnp.float32)

        def geom(q, terrain):
            hull = bw._transform(hull_local, q[:2], q[2])
            legs = bw.leg_polygons(q)
            frac = bt.lidar(terrain, q[:2]) if terrain is not None else jnp.ones(bt.N_LIDAR)
            return hull, legs, frac

        _BIPEDAL_GEOM_FN = jax.jit(jax.vmap(geom, in_axes=(0, None)))
    t = None
    if terrain is not None and lidar is None:
        t = bt.Terrain(*(jnp.asarray(a) for a in _one_terrain(terrain)))
    hull, legs, frac = _BIPEDAL_GEOM_FN(jnp.asarray(qpos, jnp.float32), t)
    out = {"hull": np.asarray(hull, np.float64), "legs": np.asarray(legs, np.float64),
           "origin": qpos[:, :2].copy()}
    if lidar is not None:
        frac = np.asarray(lidar, np.float64)
        if frac.shape != (len(qpos), bt.N_LIDAR):
            raise ValueError(f"lidar must have shape ({len(qpos)}, {bt.N_LIDAR}), got {frac.shape}")
    if lidar is not None or terrain is not None:
        d = np.asarray(bt._RAY_D, np.float64)                    # (10, 2): full-range offsets
        out["lidar"] = np.asarray(frac, np.float64)
        out["ray_end"] = out["origin"][:, None] + out["lidar"][..., None] * d
    return out


def bipedal_view(qpos: np.ndarray, dt_frame: float, width: int, height: int,
                 view_width: float = BIPEDAL_VIEW_WIDTH
                 ) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The camera of each frame of ``qpos`` (T, 11): (left (T,), bottom (T,), view width, view
    height) in metres. The view follows the hull origin: it sits 30 % from the left edge, and
    its height, smoothed over a 1.5 s moving average, 62 % from the bottom; the view height keeps
    the pixels square (``view_width * height / width``). World (x, y) is at pixel column
    ``(x - left) / W * width`` and row ``(bottom + H - y) / H * height``."""
    qpos = np.asarray(qpos, np.float64)
    W = float(view_width)
    H = W * height / width
    z = qpos[:, 1]
    w = max(1, int(round(1.5 / dt_frame)))
    if w > 1 and len(z) > 1:
        pad = np.pad(z, (w // 2, w - 1 - w // 2), mode="edge")
        z = np.convolve(pad, np.ones(w) / w, mode="valid")
    return qpos[:, 0] - _BIPEDAL_LEFT * W, z - _BIPEDAL_HULL_Z * H, W, H


class _FrameSink:
    """Collects RGB frames into a GIF (palettised as they come, 1 byte a pixel) or streams them
    into an MP4 writer."""

    def __init__(self, path: str, fps: float):
        self.path, self.fps, self.images, self.writer = path, fps, [], None
        if path.endswith(".mp4"):
            import imageio.v2 as imageio
            self.writer = imageio.get_writer(path, fps=fps, macro_block_size=1)

    def append(self, frame: np.ndarray) -> None:
        if self.writer is not None:
            self.writer.append_data(frame)
            return
        from PIL import Image
        self.images.append(Image.fromarray(frame).quantize(
            colors=128, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE))

    def close(self) -> str:
        if self.writer is not None:
            self.writer.close()
            return self.path
        ends = np.round(np.arange(len(self.images) + 1) * 100.0 / self.fps).astype(int)
        durations = [int(10 * max(2, d)) for d in np.diff(ends)]
        self.images[0].save(self.path, save_all=True, append_images=self.images[1:], loop=0,
                            duration=durations if len(self.images) > 1 else durations[0],
                            optimize=False)
        return self.path


def render_bipedal_frames(qpos: np.ndarray, terrain: Any, dt_frame: float, width: int = 600,
                          height: int = 400, *, lidar: np.ndarray | None = None,
                          view_width: float = BIPEDAL_VIEW_WIDTH, title: str | None = None,
                          sink: Callable[[np.ndarray], None] | None = None
                          ) -> list[np.ndarray] | None:
    """Draws BipedalWalker frames, one per row of ``qpos`` (T, 11), ``dt_frame`` seconds apart:
    the course of ``terrain`` (one episode's ``Terrain``; None: a flat course at the start
    height), the walker (hull and the four leg boxes in Gymnasium's colours), the 10 lidar rays
    to their hit points (from ``terrain`` unless the observations' fractions ``lidar`` (T, 10) are
    given), the start flag and the finish line, time and distance in the top-left corner; the
    camera is :func:`bipedal_view`'s. Each frame is an RGB uint8 (height, width, 3) array, passed
    to ``sink`` as it is drawn (returns None), or returned as a list."""
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.patches import Polygon

    from walkerjax.envs import bipedal_terrain as bt
    from walkerjax.envs import bipedal_walker as bw
    qpos = np.asarray(qpos, np.float64)
    if terrain is None:
        xs = np.arange(bt.TERRAIN_LENGTH) * bt.TERRAIN_STEP
        terrain = bt.Terrain(xs, np.full_like(xs, bt.TERRAIN_HEIGHT),
                             np.zeros((0, 2)), np.zeros((0, 2)), np.array(0))
    terrain = _one_terrain(terrain)
    geo = bipedal_geometry(qpos, terrain, lidar)
    left, bottom, W, H = bipedal_view(qpos, dt_frame, width, height, view_width)

    fig = Figure(figsize=(width / 100, height / 100), dpi=100, facecolor=_rgb("sky"))
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    ax.set_facecolor(_rgb("sky"))

    # static course: the polyline filled far down, extended 30 m at both ends (height held)
    tx, ty = terrain.x.astype(np.float64), terrain.y.astype(np.float64)
    n_box = int(terrain.box_count)
    lo, hi = terrain.box_lo[:n_box].astype(np.float64), terrain.box_hi[:n_box].astype(np.float64)
    floor = min(float(ty.min()), float(lo[:, 1].min()) if n_box else np.inf) - 50.0
    ex = np.concatenate([[tx[0] - 30.0], tx, [tx[-1] + 30.0]])
    ey = np.concatenate([[ty[0]], ty, [ty[-1]]])
    ax.add_patch(Polygon(np.column_stack([np.r_[ex[0], ex, ex[-1]], np.r_[floor, ey, floor]]),
                         closed=True, facecolor=_rgb("ground"), edgecolor="none", zorder=1))
    ax.plot(ex, ey, color=_rgb("ground_edge"), lw=1.5, zorder=2, solid_joinstyle="round")
    if n_box:
        rects = np.stack([lo, np.column_stack([hi[:, 0], lo[:, 1]]), hi,
                          np.column_stack([lo[:, 0], hi[:, 1]])], 1)
        ax.add_collection(PolyCollection(rects, facecolors=_rgb("box"),
                                         edgecolors=_rgb("box_edge"), linewidths=1.0, zorder=3))
    # x marks every 5 m just below the surface
    marks = np.arange(5.0, tx[-1], 5.0)
    surf = terrain_height(terrain, marks)
    ax.add_collection(LineCollection([[(m, s), (m, s - 0.3)] for m, s in zip(marks, surf)],
                                     colors="white", linewidths=1.0, zorder=2.5))
    # texts cost most of a frame's drawing: only those in view are drawn
    texts = [(m, ax.text(m, s - 0.35, f"{m:g} m", ha="center", va="top", fontsize=7,
                         color="white", zorder=2.5, clip_on=True)) for m, s in zip(marks, surf)]
    # start flag (Gymnasium's) and the finish line
    fx = bt.TERRAIN_STEP * 3
    fy1 = float(terrain_height(terrain, fx))
    fy2 = fy1 + 50 / bw.SCALE
    ax.plot([fx, fx], [fy1, fy2], color="black", lw=1.0, zorder=2.5)
    ax.add_patch(Polygon([(fx, fy2), (fx, fy2 - 10 / bw.SCALE), (fx + 25 / bw.SCALE,
                                                                    fy2 - 5 / bw.SCALE)],
                         closed=True, facecolor=_rgb("flag"), edgecolor="black", lw=0.5,
                         zorder=2.5))
    gx = float(bw.FINISH_X)
    gy = float(terrain_height(terrain, gx))
    ax.plot([gx, gx], [gy, gy + 4.0], color=_rgb("finish"), lw=3, zorder=2.5)
    ax.plot([gx, gx], [gy, gy + 4.0], color="white", lw=3, ls=(0, (2, 2)), zorder=2.6)
    texts.append((gx, ax.text(gx, gy + 4.1, "finish", ha="center", va="bottom", fontsize=8,
                              zorder=2.6, clip_on=True)))

    # moving parts
    rays = hits = None
    if "ray_end" in geo:
        rays = LineCollection([], colors=_rgb("lidar"), linewidths=1.0, zorder=4)
        ax.add_collection(rays)
        hits = ax.scatter([], [], s=6, color=_rgb("lidar"), zorder=4.1, linewidths=0)
    legs = []
    for k in range(4):   # Gymnasium's draw order: legs[0], legs[1] (light), legs[2], legs[3], hull
        c = "leg0" if k < 2 else "leg1"
        legs.append(ax.add_patch(Polygon(np.zeros((4, 2)), closed=True, facecolor=_rgb(c),
                                         edgecolor=_rgb(c + "_edge"), lw=1.0, zorder=5 + 0.1 * k)))
    hull = ax.add_patch(Polygon(np.zeros((5, 2)), closed=True, facecolor=_rgb("hull"),
                                edgecolor=_rgb("hull_edge"), lw=1.0, zorder=6))
    label = ax.text(0.015, 0.975, "", transform=ax.transAxes, va="top", ha="left", fontsize=9,
                    family="monospace", zorder=10,
                    bbox=dict(boxstyle="round,pad=0.3", facecolor="white", alpha=0.7, lw=0))
    head = f"{title}\n" if title else ""

    frames = []
    for k in range(len(qpos)):
        ax.set_xlim(left[k], left[k] + W)
        ax.set_ylim(bottom[k], bottom[k] + H)
        for tx_, text in texts:
            text.set_visible(left[k] - 1.0 <= tx_ <= left[k] + W + 1.0)
        hull.set_xy(geo["hull"][k])
        for j in range(4):
            legs[j].set_xy(geo["legs"][k, j])
        if rays is not None:
            ends = geo["ray_end"][k]
            rays.set_segments(np.stack([np.broadcast_to(geo["origin"][k], ends.shape), ends], 1))
            hits.set_offsets(ends[geo["lidar"][k] < 1.0].reshape(-1, 2))
        label.set_text(f"{head}t = {k * dt_frame:5.2f} s   x = {qpos[k, 0]:6.2f} m "
                       f"(finish at {gx:.2f} m)")
        canvas.draw()
        frame = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        if sink is not None:
            sink(frame)
        else:
            frames.append(frame)
    return None if sink is not None else frames


def _render_bipedal(qpos: np.ndarray, terrain: Any, dt_frame: float, path: str, fps: float,
                    width: int, height: int, title: str | None = None) -> str:
    out = _FrameSink(path, fps)
    render_bipedal_frames(qpos, terrain, dt_frame, width, height, title=title, sink=out.append)
    return out.close()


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

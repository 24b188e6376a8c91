"""Figures of a run: the gait analysis of one evaluation episode and learning curves.

Drawn on matplotlib ``Figure`` objects with the Agg canvas (pyplot and its global backend are
never touched), so they work on headless machines; the outputs are PNG files.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import matplotlib
import mujoco
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from walkerjax.viz.bipedal_render import (_one_terrain, _rgb, bipedal_geometry, is_bipedal,
                                          terrain_height)
from walkerjax.viz.mujoco_render import _kinematics, _mj_model, _root_body


def _actuated_joints(model: mujoco.MjModel) -> list[int]:
    """The joints that actuators drive directly, in actuator order, each once."""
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


def _foot_names(model: mujoco.MjModel | None, n: int) -> list[str]:
    """Labels of ``n`` feet: the model's ``n`` body (else geom) names holding "foot", if it has
    exactly that many, else "foot 0", "foot 1", ..."""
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
    return _save(fig, path)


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
    return _save(fig, path)


def _save(fig: Figure, path: str | os.PathLike) -> str:
    """Writes ``fig`` to ``path`` at 100 dpi, making its directory; returns the path."""
    path = str(path)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path

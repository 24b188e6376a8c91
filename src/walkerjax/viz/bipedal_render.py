"""BipedalWalker drawing: a 2-D matplotlib side view of the course (terrain and obstacles), the
walker in Gymnasium's colours, its lidar rays and a camera following the hull. The course is not
part of the MuJoCo model, so the MuJoCo renderers cannot show it."""

from __future__ import annotations

import functools
from typing import Any, Callable

import mujoco
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from walkerjax.viz.frames import _FrameSink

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
    """A :data:`BIPEDAL_COLORS` colour as matplotlib's 0-1 RGB."""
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


@functools.cache
def _geometry_fn():
    """The jitted hull, leg boxes and lidar fractions of a batch of BipedalWalker states: built
    once a process, on first use (JAX and the env modules load only when a walker is drawn)."""
    import jax
    import jax.numpy as jnp

    from walkerjax.envs import bipedal_terrain as bt
    from walkerjax.envs import bipedal_walker as bw
    hull_local = jnp.asarray(bw.HULL_POLY, jnp.float32)

    def geom(q, terrain):
        hull = bw._transform(hull_local, q[:2], q[2])
        legs = bw.leg_polygons(q)
        frac = bt.lidar(terrain, q[:2]) if terrain is not None else jnp.ones(bt.N_LIDAR)
        return hull, legs, frac

    return jax.jit(jax.vmap(geom, in_axes=(0, None)))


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
    import jax.numpy as jnp

    from walkerjax.envs import bipedal_terrain as bt
    qpos = np.asarray(qpos, np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != 11:
        raise ValueError(f"expected BipedalWalker qpos of shape (T, 11), got {qpos.shape}")
    t = None
    if terrain is not None and lidar is None:
        t = bt.Terrain(*(jnp.asarray(a) for a in _one_terrain(terrain)))
    hull, legs, frac = _geometry_fn()(jnp.asarray(qpos, jnp.float32), t)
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
    """:func:`render_bipedal_frames` streamed into the video file ``path``."""
    out = _FrameSink(path, fps)
    render_bipedal_frames(qpos, terrain, dt_frame, width, height, title=title, sink=out.append)
    return out.close()


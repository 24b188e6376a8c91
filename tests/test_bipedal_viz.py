"""Tests for the BipedalWalker's 2-D renderer, gait figure and ``walkerjax expert`` output (CPU).

* A hand-made course (flat ground at a known height, one stump) rendered to an array: the pixels
  at known world points must have the terrain / box / sky / hull / leg / lidar colours, and the
  ground's top edge must be on the pixel row of the terrain height (a renderer that drew the
  course at the wrong height or scale, or the walker in the wrong place, fails).
* Lidar ray end points on generated hardcore courses lie on the terrain's boundary (edge
  polyline or an obstacle box) to 2 mm; rays that miss end in free space; some end on boxes.
* ``walkerjax expert bipedal_walker`` with 1 episode of 1 s writes the GIF (drawn by the 2-D
  renderer, the walker's feet on the drawn ground in the first frame), gait.png and result.json
  with the finish rate; the renderer's lidar equals the episode's observations. This is the one
  MJX program compiled here (1 env x 50 steps, ~30-50 s on CPU, then cached by conftest.py).
"""

import functools
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from PIL import Image

from walkerjax import cli, evaluation, viz
from walkerjax.envs import bipedal_terrain as bt
from walkerjax.envs import bipedal_walker as bw

W_PX, H_PX = 600, 400
FLAT_Y = 3.0
STUMP_LO, STUMP_HI = (8.0, FLAT_Y), (8.0 + 2 * bt.TERRAIN_STEP, FLAT_Y + 2 * bt.TERRAIN_STEP)


def _flat_terrain_with_stump() -> bt.Terrain:
    x = np.arange(bt.TERRAIN_LENGTH, dtype=np.float32) * bt.TERRAIN_STEP
    lo = np.full((bt.MAX_BOXES, 2), [bt.PARK_X, bt.PARK_Y], np.float32)
    hi = lo.copy()
    lo[0], hi[0] = STUMP_LO, STUMP_HI
    return bt.Terrain(x, np.full_like(x, FLAT_Y), lo, hi, np.int32(1))


# a stride pose (geometric joint angles hip0, knee0, hip1, knee1) with the legs apart, so both
# leg colours show
POSE = (0.6, -0.9, -0.1, -0.6)


def _standing_qpos(x: float, ground: float) -> np.ndarray:
    """``POSE`` with the hull level at ``x`` and the lowest foot corner 2 cm above ``ground``."""
    q = np.zeros(11)
    q[0], q[bw.CLUTCH_IDX] = x, POSE
    feet = np.asarray(bw.leg_polygons(jnp.asarray(q, jnp.float32)))[[1, 3]]
    q[1] = ground + 0.02 - float(feet[..., 1].min())
    return q


def _pixel(view, k, x, y):
    """(row, col) of world point (x, y) in frame k of a bipedal_view."""
    left, bottom, W, H = view
    col = (x - left[k]) / W * W_PX
    row = (bottom[k] + H - y) / H * H_PX
    return int(np.floor(row)), int(np.floor(col))


def _close(rgb, name, tol=12.0):
    return float(np.max(np.abs(np.asarray(rgb, float) - viz.BIPEDAL_COLORS[name]))) <= tol


def test_frame_draws_course_walker_and_rays_at_their_places():
    terrain = _flat_terrain_with_stump()
    q = _standing_qpos(5.0, FLAT_Y)[None]
    (frame,) = viz.render_bipedal_frames(q, terrain, 1 / 30, W_PX, H_PX)
    assert frame.shape == (H_PX, W_PX, 3) and frame.dtype == np.uint8
    view = viz.bipedal_view(q, 1 / 30, W_PX, H_PX)
    left, bottom, W, H = view
    assert W == viz.BIPEDAL_VIEW_WIDTH and np.isclose(H, W * H_PX / W_PX)
    assert np.isclose(left[0], 5.0 - 0.3 * W)
    px = functools.partial(_pixel, view, 0)

    # ground below the surface, sky above it (left of the walker, away from the rays)
    assert _close(frame[px(2.5, FLAT_Y - 0.5)], "ground")
    assert _close(frame[px(2.5, FLAT_Y - 2.0)], "ground")
    assert _close(frame[px(2.5, FLAT_Y + 0.5)], "sky")
    assert _close(frame[px(2.5, FLAT_Y + 3.0)], "sky")
    # the ground's top edge is on the terrain height's row (the edge line is 1.5 pt wide): scan
    # columns between the start flag and the walker down from below the corner label
    for x in (2.6, 3.0, 3.4):
        col = frame[80:, px(x, 0.0)[1]]
        not_sky = np.abs(col.astype(int) - viz.BIPEDAL_COLORS["sky"]).max(-1) > 30
        first = 80 + int(np.argmax(not_sky))
        assert abs(first - px(x, FLAT_Y)[0]) <= 2, (x, first, px(x, FLAT_Y)[0])
    # the stump's inside is box-coloured, the air above it sky
    cx = 0.5 * (STUMP_LO[0] + STUMP_HI[0])
    assert _close(frame[px(cx, 0.5 * (STUMP_LO[1] + STUMP_HI[1]))], "box")
    assert _close(frame[px(cx + 0.2, STUMP_HI[1] + 1.5)], "sky")

    # the walker: hull around its origin, the dark lower leg (drawn over the light legs) at its
    # middle, the light leg visible somewhere
    geo = viz.bipedal_geometry(q, terrain)
    hull_pt = bw._transform(np.array([[-0.4, 0.05]]), q[0, :2], q[0, 2])[0]
    assert _close(frame[px(*np.asarray(hull_pt))], "hull")
    assert _close(frame[px(*geo["legs"][0, 3].mean(0))], "leg1")
    light = np.abs(frame.astype(int) - viz.BIPEDAL_COLORS["leg0"]).max(-1) <= 12
    assert light.sum() > 50

    # rays: the walker stands on flat ground 3 m before the stump: rays 0-6 hit the ground, ray 7
    # the stump's left face, ray 8 its top, ray 9 (the flattest) nothing; the hit points clear of
    # the legs are red dots
    frac = geo["lidar"][0]
    ends = geo["ray_end"][0]
    assert np.all(frac[:9] < 1.0) and frac[9] == 1.0
    np.testing.assert_allclose(ends[:7, 1], FLAT_Y, atol=1e-4)
    assert np.all(ends[:7, 0] < STUMP_LO[0])
    np.testing.assert_allclose(ends[7, 0], STUMP_LO[0], atol=1e-4)
    assert STUMP_LO[1] < ends[7, 1] < STUMP_HI[1]
    np.testing.assert_allclose(ends[8, 1], STUMP_HI[1], atol=1e-4)
    assert STUMP_LO[0] < ends[8, 0] < STUMP_HI[0]
    for k in range(4, 9):
        r, c = px(*geo["ray_end"][0, k])
        patch = frame[r - 2:r + 3, c - 2:c + 3].reshape(-1, 3).astype(int)
        assert np.any(np.abs(patch - viz.BIPEDAL_COLORS["lidar"]).max(-1) <= 40), k


def _boundary_distance(terrain: bt.Terrain, p: np.ndarray) -> tuple[float, float]:
    """(distance to the edge polyline, distance to the nearest valid box's boundary) of p (2,)."""
    a = np.stack([terrain.x[:-1], terrain.y[:-1]], -1).astype(np.float64)
    b = np.stack([terrain.x[1:], terrain.y[1:]], -1).astype(np.float64)

    def seg_dist(a, b):
        ab = b - a
        t = np.clip(np.sum((p - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-30), 0, 1)
        return np.min(np.linalg.norm(p - (a + t[:, None] * ab), axis=-1))

    n = int(terrain.box_count)
    lo, hi = np.asarray(terrain.box_lo[:n], np.float64), np.asarray(terrain.box_hi[:n], np.float64)
    c = np.stack([lo, np.stack([hi[:, 0], lo[:, 1]], -1), hi,
                  np.stack([lo[:, 0], hi[:, 1]], -1)], 1)
    box = seg_dist(c.reshape(-1, 2), np.roll(c, -1, 1).reshape(-1, 2)) if n else np.inf
    return float(seg_dist(a, b)), float(box)


def test_lidar_ray_ends_lie_on_the_terrain():
    gen = jax.jit(jax.vmap(functools.partial(bt.generate, hardcore=True)))
    courses = jax.device_get(gen(jax.random.split(jax.random.key(3), 3)))
    n_hits = n_box_hits = n_miss = 0
    for c in range(3):
        terrain = jax.tree.map(lambda a, c=c: np.asarray(a[c]), courses)
        xs = np.linspace(6.0, 85.0, 60)
        q = np.stack([_standing_qpos(x, float(viz.terrain_height(terrain, x))) for x in xs])
        geo = viz.bipedal_geometry(q, terrain)
        assert geo["ray_end"].shape == (60, bt.N_LIDAR, 2)
        # the drawn ray is origin + fraction * 160/30 m along (sin(1.5 i/10), -cos(1.5 i/10))
        ang = 1.5 * np.arange(bt.N_LIDAR) / 10
        d = np.stack([np.sin(ang), -np.cos(ang)], -1) * 160 / 30
        np.testing.assert_allclose(geo["ray_end"], q[:, None, :2] + geo["lidar"][..., None] * d,
                                   atol=1e-5)
        for t in range(len(xs)):
            for k in range(bt.N_LIDAR):
                end = geo["ray_end"][t, k]
                d_edge, d_box = _boundary_distance(terrain, end)
                if geo["lidar"][t, k] < 1.0:
                    assert min(d_edge, d_box) < 2e-3, (c, xs[t], k, d_edge, d_box)
                    n_hits += 1
                    n_box_hits += d_box < 2e-3 < d_edge
                else:   # a miss ends in the air: above the polyline, outside every box
                    assert end[1] > np.interp(end[0], terrain.x, terrain.y)
                    n = int(terrain.box_count)
                    inside = np.all((end >= terrain.box_lo[:n]) & (end <= terrain.box_hi[:n]), -1)
                    assert not inside.any()
                    n_miss += 1
    assert n_hits > 500 and n_box_hits > 30 and n_miss > 50, (n_hits, n_box_hits, n_miss)


def test_cli_expert_bipedal_writes_video_gait_and_result(tmp_path, capsys):
    out = tmp_path / "expert"
    rc = cli.main(["expert", "bipedal_walker", "--episodes", "1", "--seconds", "1", "--fps", "10",
                   "--video", "gif", "--out", str(out)])
    assert rc == 0
    result = json.loads((out / "result.json").read_text())
    assert result["env"] == "bipedal_walker" and result["episodes"] == 1
    assert result["video_renderer"] == "bipedal2d" and result["video"] == "episode.gif"
    assert 0.0 <= result["finish_rate"] <= 1.0 and np.isfinite(result["mean_return"])
    # 1 s cannot reach the finish 88.7 m away: the finished episodes' entries are there, empty
    assert result["finish_return"] is None and result["finish_time_s"] is None
    assert (out / "gait.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = capsys.readouterr().out
    assert "finish rate" in text and "mean return" in text

    # the same episode again (the compiled program is reused): frames, feet and lidar
    summary, traj = evaluation.evaluate("bipedal_walker", "expert", episodes=1, seed=0,
                                        record_qpos=True, episode_seconds=1.0)
    n = int(traj["alive"][:, 0].sum())
    qpos = np.concatenate([traj["qpos0"][0][None], traj["qpos"][:n, 0]])
    terrain = jax.tree.map(lambda a: a[0], traj["terrain"])
    with Image.open(out / "episode.gif") as im:
        assert im.size == (W_PX, H_PX)
        assert im.n_frames == len(viz._frame_indices(len(qpos), summary["dt"], 10))
        im.seek(0)
        first = np.asarray(im.convert("RGB"))
    # the walker stands on the start pad: its feet's lowest corner is on the drawn ground's top
    q0 = qpos[:1]
    view = viz.bipedal_view(q0, 0.1, W_PX, H_PX)
    geo = viz.bipedal_geometry(q0, terrain)
    foot = geo["legs"][0, 3][np.argmin(geo["legs"][0, 3, :, 1])]
    ground = float(viz.terrain_height(terrain, foot[0]))
    assert abs(foot[1] - ground) < 0.03
    assert _close(first[_pixel(view, 0, foot[0], ground - 1.0)], "ground", tol=20)
    assert _close(first[_pixel(view, 0, foot[0] + 1.5, ground - 0.1)], "ground", tol=20)
    assert _close(first[_pixel(view, 0, foot[0] - 1.5, ground + 1.0)], "sky", tol=20)
    # the renderer's lidar (from the terrain) is the observation's (obs[t] is at qpos[t])
    lidar = viz.bipedal_geometry(qpos[:n], terrain)["lidar"]
    np.testing.assert_allclose(lidar, traj["obs"][:n, 0, 14:24], atol=1e-5)

    env = evaluation.get_eval_env("bipedal_walker", 1.0)
    path = viz.gait_figure(traj, summary["dt"], 0, tmp_path / "g.png", model=env)
    assert open(path, "rb").read(4) == b"\x89PNG"

"""Video frames: which trajectory steps become frames, and writing frames to MP4 or GIF.

This module imports nothing from walkerjax (nor JAX): the GL renderer's subprocess loads it on its
own, by file path, to write the frames it renders.
"""

from __future__ import annotations

import importlib.util

import numpy as np


def mp4_available() -> bool:
    """Whether imageio can write MP4 (needs the imageio-ffmpeg or av package)."""
    return any(importlib.util.find_spec(m) is not None for m in ("imageio_ffmpeg", "av"))


def _frame_indices(T: int, dt: float, fps: float) -> np.ndarray:
    """The steps of a ``T``-step trajectory sampled every ``dt`` s that make ``fps`` frames/s."""
    duration = (T - 1) * dt
    n_frames = int(np.floor(duration * fps + 1e-9)) + 1
    idx = np.round(np.arange(n_frames) / fps / dt).astype(int)
    return np.clip(idx, 0, T - 1)


def _save_gif(images: list, path: str, fps: float) -> str:
    """Saves PIL ``images`` as a looping GIF at ``fps``."""
    # GIF delays are whole centiseconds: alternate them (30 fps -> 30, 30, 40 ms) for real time.
    ends = np.round(np.arange(len(images) + 1) * 100.0 / fps).astype(int)
    durations = [int(10 * max(2, d)) for d in np.diff(ends)]
    images[0].save(path, save_all=True, append_images=images[1:], loop=0,
                   duration=durations if len(images) > 1 else durations[0], optimize=False)
    return path


def _write_frames(frames, path: str, fps: float) -> str:
    """Writes RGB(A) ``frames`` to ``path``: MP4 for a ``.mp4`` path, else a GIF (PIL's own
    palette per frame)."""
    if path.endswith(".mp4"):
        import imageio.v2 as imageio
        imageio.mimwrite(path, list(frames), fps=fps, macro_block_size=1)
        return path
    from PIL import Image
    return _save_gif([Image.fromarray(np.asarray(f)[..., :3]) for f in frames], path, fps)


class _FrameSink:
    """Collects RGB frames into a GIF (palettised as they come, 1 byte a pixel) or streams them
    into an MP4 writer, so a long episode never holds all its frames as RGB."""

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
        return _save_gif(self.images, self.path, self.fps)

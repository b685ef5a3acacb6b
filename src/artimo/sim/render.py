"""Offscreen video of a recorded clip (rendered afterwards from the states, never in the physics loop).

Uses :class:`mujoco.Renderer` (backend from ``MUJOCO_GL``: ``egl`` or ``osmesa`` on a machine without
a display) and imageio-ffmpeg; a tracking camera follows the root. Software rendering costs about
60-120 ms per frame here.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from artimo.atomic import atomic_path
from artimo.errors import SimulationError

__all__ = ["RenderConfig", "render_frames", "write_video"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RenderConfig:
    """Video settings.

    Attributes:
        width, height: pixels.
        distance: camera distance to the root, m.
        elevation, azimuth: camera angles, degrees.
        smoothing: exponential smoothing of the camera target per frame (0: rigid follow).
    """

    width: int = 640
    height: int = 480
    distance: float = 3.5
    elevation: float = -15.0
    azimuth: float = 120.0
    smoothing: float = 0.9


def _default_gl() -> None:
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"


def render_frames(model: mujoco.MjModel, qpos: np.ndarray, config: RenderConfig = RenderConfig(),
                  on_frame: Callable[[int], None] | None = None):
    """Yield RGB frames (H, W, 3) uint8 of ``qpos`` (F, nq); the renderer is closed at the end."""
    _default_gl()
    try:
        renderer = mujoco.Renderer(model, config.height, config.width)
    except Exception as exc:
        raise SimulationError(
            f"cannot open an offscreen renderer ({exc}); set MUJOCO_GL=egl (Debian: libegl1 libegl-mesa0 "
            "libgl1-mesa-dri) or MUJOCO_GL=osmesa, or record with --no-video"
        ) from exc
    try:
        data = mujoco.MjData(model)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.distance = config.distance
        cam.elevation = config.elevation
        cam.azimuth = config.azimuth
        target = None
        for f in range(qpos.shape[0]):
            data.qpos[:] = qpos[f]
            mujoco.mj_forward(model, data)
            root = np.array(data.qpos[0:3])
            root[2] = 0.9
            target = root if target is None else config.smoothing * target + (1 - config.smoothing) * root
            cam.lookat[:] = target
            renderer.update_scene(data, camera=cam)
            yield renderer.render().copy()
            if on_frame is not None:
                on_frame(f)
    finally:
        renderer.close()


def write_video(path: str | Path, model: mujoco.MjModel, qpos: np.ndarray, fps: float,
                config: RenderConfig = RenderConfig(), on_frame: Callable[[int], None] | None = None) -> Path:
    """Render ``qpos`` (F, nq) to an H.264 ``.mp4`` at ``fps``, atomically."""
    import imageio.v2 as imageio

    path = Path(path)
    with atomic_path(path) as tmp:
        writer = imageio.get_writer(str(tmp), format="FFMPEG", fps=fps, codec="libx264", quality=7,
                                    macro_block_size=16)
        try:
            for frame in render_frames(model, qpos, config, on_frame):
                writer.append_data(frame)
        finally:
            writer.close()
    return path

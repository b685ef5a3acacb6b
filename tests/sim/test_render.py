"""Offscreen video with MUJOCO_GL=egl (in a subprocess: the GL backend is fixed at mujoco's import)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy as np
    sys.path.insert(0, sys.argv[2])
    from sim_factory import TINY_FEET, tiny_skeleton, standing_motion
    from artimo.sim.humanoid import build_humanoid
    from artimo.sim.reference import build_reference
    from artimo.sim.render import RenderConfig, render_frames, write_video
    import imageio.v2 as imageio
    h = build_humanoid(tiny_skeleton(), feet=TINY_FEET)
    ref = build_reference(h, standing_motion(h.skeleton, frames=3))
    cfg = RenderConfig(width=160, height=120)
    frames = list(render_frames(h.model, ref.qpos, cfg))
    write_video(sys.argv[1], h.model, ref.qpos, 30.0, cfg)
    back = [f for f in imageio.get_reader(sys.argv[1])]
    f = frames[0].astype(float)
    # the body (bluish capsules) is on screen and the image is not one colour
    blue = (f[..., 2] > f[..., 0] + 30).mean()
    print(len(frames), frames[0].shape, round(float(f.std()), 2), round(float(blue), 4), len(back))
    """
)


def test_video_renders_frames_that_are_not_blank(tmp_path) -> None:
    env = dict(os.environ, MUJOCO_GL="egl")
    here = os.path.dirname(__file__)
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / "v.mp4"), here], env=env,
                          capture_output=True, text=True, timeout=120, check=False)
    if proc.returncode != 0 and "OpenGL platform library" in proc.stderr + proc.stdout:
        pytest.skip(f"no EGL here: {proc.stderr[-300:]}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    parts = proc.stdout.strip().splitlines()[-1].split()
    assert parts[0] == "3"
    std, blue, n_back = float(parts[-3]), float(parts[-2]), int(parts[-1])
    assert std > 10.0
    assert blue > 0.005
    assert n_back == 3
    assert (tmp_path / "v.mp4").stat().st_size > 1000

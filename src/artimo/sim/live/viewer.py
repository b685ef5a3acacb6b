"""The ``artimo play`` app: MuJoCo's passive viewer on top of the live loop.

The live loop (:class:`~artimo.sim.live.loop.LiveLoop`) owns the physics and its ``MjData``; the
viewer draws a copy (``view_data``), so its render thread never waits for a physics frame. Each
frame, :class:`PlayApp` reads the command (:class:`~artimo.sim.live.input_devices.CommandState`, fed by
the key callback and the gamepad thread), steps the loop, then under ``viewer.lock()`` copies the
state, moves the camera to follow the character (F10: also turn it behind the heading), draws the
kinematic reference as a translucent ghost beside the simulated body (extra geoms in
``viewer.user_scn``; F8 hides it) and sets the text overlay (command, gait, style weights, the assist
as a bar against its cap, the look-ahead, fall and resets, recording, frame time and the key map), and calls
``viewer.sync()``. Frames are paced to the loop's rate (30 fps); a late frame is not made up.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from artimo.errors import ArtimoError
from artimo.sim.live.extras import ExtraCharacters
from artimo.sim.live.input_devices import KEYMAP, CommandState
from artimo.sim.live.loop import FrameInfo, LiveLoop

__all__ = ["GhostConfig", "PlayApp", "ViewerUnavailable", "check_display", "draw_ghost", "overlay_texts"]

log = logging.getLogger(__name__)


class ViewerUnavailable(ArtimoError):
    """The passive viewer cannot open (no display, no OpenGL)."""


NO_VIEWER_HINT = ("record a clip headless instead: `artimo record --control SCRIPT.json --out DIR` "
                  "(or `--bvh FILE`), which writes the same clip folder with a rendered video.mp4")


def check_display() -> None:
    """Raise :class:`ViewerUnavailable` where the GLFW viewer cannot open a window (Linux without X)."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ViewerUnavailable(f"no display (DISPLAY is not set), so MuJoCo's viewer cannot open; {NO_VIEWER_HINT}")


@dataclass(frozen=True)
class GhostConfig:
    """The kinematic reference drawn beside the body.

    Attributes:
        offset: (x, y, z) m, world offset of the ghost from the reference (beside the body).
        rgba: its colour (translucent orange, unlike the blue body).
    """

    offset: tuple[float, float, float] = (1.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (1.0, 0.55, 0.1, 0.45)


def draw_ghost(scene: mujoco.MjvScene, model: mujoco.MjModel, ghost: mujoco.MjData, qpos: np.ndarray,
               config: GhostConfig = GhostConfig(), start: int = 0) -> int:
    """Write the bodies' geoms at ``qpos``, shifted and tinted, into ``scene`` from geom ``start`` on (the
    ones before it are kept, those after it dropped); returns how many were written."""
    ghost.qpos[:] = qpos
    mujoco.mj_kinematics(model, ghost)
    offset = np.asarray(config.offset, dtype=np.float64)
    rgba = np.asarray(config.rgba, dtype=np.float32)
    n = start
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0 or n >= scene.maxgeom:
            continue
        mujoco.mjv_initGeom(scene.geoms[n], int(model.geom_type[g]), model.geom_size[g].copy(),
                            ghost.geom_xpos[g] + offset, ghost.geom_xmat[g].copy(), rgba)
        n += 1
    scene.ngeom = n
    return n - start


def assist_bar(assist_bw: float, cap_bw: float, width: int = 10) -> str:
    """The assist as a text bar against its cap: ``0.12 bw [####------] of 0.30``."""
    if cap_bw <= 0:
        return f"{assist_bw:.2f} bw (strict: none)"
    full = max(0, min(width, round(width * assist_bw / cap_bw)))
    return f"{assist_bw:.2f} bw [{'#' * full}{'-' * (width - full)}] of {cap_bw:.2f}"


def overlay_texts(info: FrameInfo, command: dict, frame_ms: float, robot: str, trained: bool,
                  assist_cap_bw: float = 0.0, view: dict | None = None) -> list[tuple]:
    """The overlay: status top-left, key map top-right (``Handle.set_texts`` tuples)."""
    v_cmd, v_sim = info.commanded_velocity, info.measured_velocity
    styles = ", ".join(f"{k} {w:.2f}" for k, w in info.styles.items()) or "(playback: none)"
    status = [
        ("source", "generator" if trained else "mocap playback / untrained model"),
        ("robot", robot),
        ("command", f"{math.hypot(v_cmd[0], v_cmd[1]):.2f} m/s, heading {command['heading_deg']:.0f} deg"),
        ("measured", f"{math.hypot(v_sim[0], v_sim[1]):.2f} m/s"),
        ("gait", info.gait + (" (run on)" if command["run"] else "")),
        *([("speed cap", ("none" if info.speed_cap is None else f"{info.speed_cap:.2f} m/s") + ", "
            + ("runs" if info.run_allowed else "walk only") + (" (limiting)" if info.capped else ""))]
          if info.speed_cap is not None or not info.run_allowed else []),
        ("styles", styles),
        ("assist", assist_bar(info.assist_bw, assist_cap_bw)),
        ("look-ahead", f"{info.lookahead_frames} frames (+{info.lookahead_ms:.0f} ms to respond)"),
        ("fall", ("FALLEN" if info.fallen else "upright") + (f" ({info.resets} resets)" if info.resets else "")),
        ("recording", info.recording),
        ("frame", f"{frame_ms:.1f} ms of 33.3"),
    ]
    if view is not None:
        cam, ghost = "follows the heading" if view["follow"] else "free", "on" if view["ghost"] else "off"
        status.append(("view", f"camera {cam}, ghost {ghost}"))
    keys = [(b.key, b.short) for b in KEYMAP]
    font = mujoco.mjtFontScale.mjFONTSCALE_100
    return [
        (font, mujoco.mjtGridPos.mjGRID_TOPLEFT, "\n".join(k for k, _ in status), "\n".join(v for _, v in status)),
        (font, mujoco.mjtGridPos.mjGRID_TOPRIGHT, "\n".join(k for k, _ in keys), "\n".join(v for _, v in keys)),
    ]


class PlayApp:
    """The passive viewer driving a live loop.

    Args:
        loop: the live loop.
        state: the command (its ``on_key`` is the viewer's key callback).
        telemetry: a JSONL file written one line per frame (None: none).
        ghost: the reference ghost.
        launch: the viewer factory (``mujoco.viewer.launch_passive``; replaceable in tests).
        fast_render: turn shadows and reflections off (software OpenGL renders several times faster).
        clock, sleep: the frame pacing's clock and sleep, s (injectable for tests; work timings stay on
            ``time.perf_counter``).
    """

    # the hand-over to the display thread, set up by run()
    _cond: threading.Condition
    _shot: dict[str, Any] | None
    _stop: bool
    sync_ms: float
    syncs: int

    def __init__(self, loop: LiveLoop, state: CommandState, telemetry: str | Path | None = None,
                 ghost: GhostConfig = GhostConfig(), launch: Callable | None = None, fast_render: bool = True,
                 clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep, extras: ExtraCharacters | None = None) -> None:
        self.loop, self.state, self.ghost_config, self.fast_render = loop, state, ghost, fast_render
        self.extras = extras
        self.clock, self.sleep = clock, sleep
        # the OP3 is about a third of a human: a closer camera and a nearer ghost
        self.scale = 0.35 if loop.config.robot == "op3" else 1.0
        if loop.config.robot == "op3" and ghost == GhostConfig():
            self.ghost_config = GhostConfig(offset=(0.4, 0.0, 0.0))
        self.telemetry = None if telemetry is None else Path(telemetry)
        self.model = loop.model
        self.view_data = mujoco.MjData(self.model)
        self.ghost = mujoco.MjData(self.model)
        self._launch = launch
        self.frame_times: list[dict] = []
        self.follow, self.show_ghost = False, True  # F10, F8
        self.azimuth = 135.0  # the camera's, deg (MuJoCo: the direction it looks along, from +x)

    def view(self) -> dict:
        """The view toggles and the camera's azimuth, for the overlay and the telemetry."""
        return {"follow": self.follow, "ghost": self.show_ghost, "camera_azimuth_deg": round(self.azimuth, 2)}

    def _follow_camera(self, viewer, heading_deg: float) -> None:
        """Turn the camera toward looking along the heading (behind the character), 15 % per sync.

        The heading's 0 is the library's +z, which is the simulation's -y: an azimuth of -90 deg."""
        if self.follow:
            target = heading_deg - 90.0
            self.azimuth += 0.15 * math.remainder(target - self.azimuth, 360.0)
            viewer.cam.azimuth = self.azimuth
        else:
            self.azimuth = float(viewer.cam.azimuth)  # the user's own (mouse) camera

    def _open(self):
        if self._launch is None:
            check_display()
            from mujoco import viewer as passive

            self._launch = passive.launch_passive
        head = self.model.vis.headlight  # a brighter headlight: the side view is otherwise dark
        head.ambient[:], head.diffuse[:] = (0.35, 0.35, 0.35), (0.6, 0.6, 0.6)
        d, v = self.loop.data, self.view_data
        v.qpos[:], v.qvel[:] = d.qpos, d.qvel
        mujoco.mj_forward(self.model, v)
        try:
            viewer = self._launch(self.model, self.view_data, key_callback=self.state.on_key,
                                  show_left_ui=False, show_right_ui=False)
        except Exception as exc:
            raise ViewerUnavailable(
                f"MuJoCo's viewer could not open ({type(exc).__name__}: {exc}); {NO_VIEWER_HINT}"
            ) from exc
        viewer.cam.distance, viewer.cam.elevation, viewer.cam.azimuth = 4.0 * self.scale + 0.3, -15.0, 135.0
        if self.fast_render:
            # shadows and reflections cost most of a software-rendered (llvmpipe) frame; the viewer
            # copies the user scene's render flags into its own
            with viewer.lock():
                viewer.user_scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
                viewer.user_scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        return viewer

    def _sync(self, viewer, shot: dict) -> None:
        """Draw one handed-over frame: state, camera, ghost (under the viewer's lock), texts, sync."""
        v = self.view_data
        with viewer.lock():
            v.qpos[:], v.qvel[:], v.time = shot["qpos"], shot["qvel"], shot["time"]
            mujoco.mj_forward(self.model, v)
            root = v.qpos[0:3]
            off = self.ghost_config.offset
            shift = 0.5 if self.show_ghost else 0.0
            viewer.cam.lookat[:] = (root[0] + shift * off[0], root[1] + shift * off[1], 0.9 * root[2])
            self._follow_camera(viewer, shot["command"]["heading_deg"])
            n = draw_ghost(viewer.user_scn, self.model, self.ghost, shot["reference"], self.ghost_config) \
                if self.show_ghost else 0
            viewer.user_scn.ngeom = n
            if self.extras is not None:
                look = GhostConfig(rgba=self.extras.config.rgba)
                for q, off in zip(shot["extras"], self.extras.offsets, strict=True):
                    n += draw_ghost(viewer.user_scn, self.model, self.ghost, q,
                                    dataclasses.replace(look, offset=off), start=n)
        # set_texts and sync take the viewer's lock themselves (inside lock() they would deadlock)
        viewer.set_texts(overlay_texts(shot["info"], shot["command"], shot["frame_ms"], self.loop.config.robot,
                                       self.loop.source.trained, self.loop.tracker.assist_cap_bw, self.view()))
        viewer.sync()

    def _sync_loop(self, viewer) -> None:
        """The display thread: syncs the newest handed-over frame (older ones are skipped)."""
        while True:
            with self._cond:
                while self._shot is None and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                shot, self._shot = self._shot, None
            if shot is None:  # not reached: the wait ends on a frame or a stop
                continue
            t0 = time.perf_counter()
            try:
                self._sync(viewer, shot)
            except Exception as exc:  # noqa: BLE001 (a closing viewer raises from its bindings)
                log.debug("viewer sync stopped: %s", exc)
                return
            self.sync_ms = 1e3 * (time.perf_counter() - t0)
            self.syncs += 1

    def _hand_over(self, info: FrameInfo, frame_ms: float) -> None:
        d = self.loop.data
        shot = {"qpos": d.qpos.copy(), "qvel": d.qvel.copy(), "time": float(d.time),
                "reference": self.loop.reference_qpos.copy(), "info": info, "command": self.state.snapshot(),
                "frame_ms": frame_ms,
                "extras": [] if self.extras is None else [q.copy() for q in self.extras.qpos]}
        with self._cond:
            self._shot = shot
            self._cond.notify()

    def _handle_requests(self) -> None:
        """The keys that act on the app rather than the command: reset, record, camera follow, ghost."""
        for req in self.state.take_requests():
            if req == "reset":
                self.loop.reset()
                if self.extras is not None:
                    self.extras.reset()
            elif req == "toggle_record":
                self.loop.toggle_recording()
            elif req == "toggle_follow":
                self.follow = not self.follow
            elif req == "toggle_ghost":
                self.show_ghost = not self.show_ghost

    def run(self, max_seconds: float | None = None, on_frame: Callable[[FrameInfo], None] | None = None,
            max_frames: int | None = None) -> int:
        """Open the viewer and run until it is closed (or ``max_seconds`` pass on the pacing clock, or
        ``max_frames`` frames have run); returns the frames run.

        The live loop runs on this thread at the source's rate; a display thread syncs the newest
        frame to the viewer, so slow rendering (software OpenGL) lowers the display rate, not the
        physics rate. ``timings_ms["sync"]`` is the last completed sync, ``["frame"]`` this thread's
        work on the frame (command, generator, retarget, physics, hand-over).
        """
        viewer = self._open()
        period = 1.0 / self.loop.source.fps
        self._cond, self._shot, self._stop = threading.Condition(), None, False
        self.sync_ms, self.syncs = 0.0, 0
        display = threading.Thread(target=self._sync_loop, args=(viewer,), name="artimo-viewer-sync", daemon=True)
        out = None if self.telemetry is None else self.telemetry.open("w", encoding="utf-8")
        clock = self.clock
        start = clock()
        frames, frame_ms = 0, 0.0
        self._hand_over(self.loop.step(self.state.control()), 0.0)
        display.start()
        try:
            next_t = start
            while viewer.is_running():
                t0, w0 = clock(), time.perf_counter()
                if max_seconds is not None and t0 - start >= max_seconds:
                    break
                if max_frames is not None and frames >= max_frames:
                    break
                self._handle_requests()
                info = self.loop.step(self.state.control())
                if self.extras is not None:
                    t_x = time.perf_counter()
                    self.extras.step()
                    info.timings_ms["extras"] = 1e3 * (time.perf_counter() - t_x)
                self._hand_over(info, frame_ms)
                frame_ms = 1e3 * (time.perf_counter() - w0)
                info.timings_ms["sync"] = self.sync_ms
                info.timings_ms["frame"] = frame_ms
                self.frame_times.append(dict(info.timings_ms))
                if out is not None:
                    row = info.to_json()
                    row.update(t=round(t0 - start, 4), command=self.state.snapshot(), display_frames=self.syncs,
                               view=self.view(),
                               extras=[] if self.extras is None else self.extras.roots())
                    out.write(json.dumps(row) + "\n")
                    out.flush()
                if on_frame is not None:
                    on_frame(info)
                frames += 1
                next_t += period
                delay = next_t - clock()
                if delay > 0:
                    self.sleep(delay)
                else:
                    next_t = clock()  # late: do not make the frames up
        finally:
            with self._cond:
                self._stop = True
                self._cond.notify()
            display.join(timeout=5.0)
            if out is not None:
                out.close()
            if self.loop.recording.startswith("on"):
                self.loop.toggle_recording()  # keep what was being recorded
            self.loop.wait_for_recording()
            viewer.close()
            time.sleep(0.5)  # let the viewer thread tear GLFW down before the interpreter exits
        return frames

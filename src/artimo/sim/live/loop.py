"""The live pipeline of ``artimo play``, independent of any viewer: control -> pose -> (retarget) -> physics.

Each 30 fps frame :meth:`LiveLoop.step` takes a :class:`~artimo.control.command.Control`, asks the
pose source for the next kinematic pose (the run-time generator, :class:`ControllerSource`, or a
mocap clip played back and steered by the command, :class:`PlaybackSource`; both in their own
modules, :mod:`artimo.sim.live.pose_sources` and :mod:`artimo.sim.live.playback`), maps it onto the
body (skeleton humanoid: joint angles one to one; ``robot="op3"``: the CasADi retargeter), and runs
16 physics steps of streaming PD tracking (:mod:`artimo.sim.live.tracking`). It times each stage
(generator, retarget, physics) and returns a :class:`FrameInfo` with the commanded, reference and
measured root velocities, the assist and the fall state, which the viewer shows and ``--telemetry``
writes. Recording keeps the kinematic poses; when it stops they go through
:func:`artimo.sim.recording.recorder.record_clip` in a background thread, which writes the same clip folder
as ``artimo record`` (plus ``op3.npz`` with ``robot="op3"``).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

from artimo.control.command import Control, resolve_control
from artimo.errors import SimulationError
from artimo.motion import Motion, forward_kinematics
from artimo.retarget.op3_config import Op3RetargetConfig
from artimo.sim.constants import ROOT_QUAT
from artimo.sim.humanoid.model import Y_UP_TO_MJ, HumanoidConfig, build_humanoid
from artimo.sim.humanoid.reference import body_summary
from artimo.sim.live.playback import OP3_MIN_RATE, PlaybackSource
from artimo.sim.live.pose_sources import ControllerSource, PoseSource
from artimo.sim.live.tracking import FrameResult, HumanoidTracker, Op3Tracker, pose_to_qpos
from artimo.sim.op3.speed_cap import Op3ControlLimiter, Op3SpeedCap
from artimo.sim.op3.tracking import LIVE_OP3, Op3PDConfig
from artimo.sim.recording.recorder import RecordConfig, record_clip
from artimo.sim.tracking.config import TrackConfig
from artimo.sim.tracking.presets import LIVE_TRACK

__all__ = ["ControllerSource", "FrameInfo", "LiveConfig", "LiveLoop", "PlaybackSource", "PoseSource"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LiveConfig:
    """The live loop.

    Attributes:
        robot: ``humanoid`` (the skeleton humanoid) or ``op3`` (retargeted onto the servo humanoid).
        humanoid: the skeleton humanoid's model.
        track: tracking and assist of the skeleton humanoid (default :data:`~artimo.sim.tracking.presets.LIVE_TRACK`,
            the root through the floor; ``strict``: no assist, for either robot).
        op3: the OP3's tracking (gains, its root assist) with ``robot="op3"`` (default
            :data:`~artimo.sim.op3.tracking.LIVE_OP3`: the swinging hip's own gain).
        op3_retarget: the OP3's retargeting with ``robot="op3"``.
        op3_speed: with ``robot="op3"``, the source's limit (no run, a top speed; applied to every control
            before the source sees it, shown in the overlay and the telemetry). Measured in
            ``docs/tuning.md#op3-speed-cap``.
        fall_ratio: fallen while the simulated root is below this share of the reference root height
            (or tilted more than 60 degrees from the reference root's orientation).
        reset_after_fall_s: reset (as :meth:`LiveLoop.reset`: the source back to its standing start, the
            body settled on it) after this long fallen (0: never). A diverged frame resets at once.
        settle_s: after every reset the body holds the starting pose this long (s of physics, before
            the source runs on), so it starts at rest with its contacts settled, not in flight.
        lookahead: frames the source runs ahead of the skeleton humanoid's body: the tracker sees that much
            of the reference's future (the hinges' target lead, the smoothed root acceleration, central
            velocities), and the body follows a command ``lookahead / fps`` s later (shown in the overlay and
            the telemetry; the OP3 tracks the newest frame). Measured in ``docs/tuning.md#live-lookahead``.
        ground_start: the skeleton humanoid's reference is shifted, up or down, so that the source's standing
            start touches the floor with its lowest point (as a recorded clip is grounded); off: only lifted
            out of the floor if it starts in it.
        clips_dir: where recordings go (one ``play-YYYYmmdd-HHMMSS`` clip folder each).
        record_video: render ``video.mp4`` for recordings (offscreen; off by default in the viewer).
    """

    robot: Literal["humanoid", "op3"] = "humanoid"
    humanoid: HumanoidConfig = field(default_factory=HumanoidConfig)
    track: TrackConfig = LIVE_TRACK
    op3: Op3PDConfig = LIVE_OP3
    op3_retarget: Op3RetargetConfig = field(default_factory=Op3RetargetConfig)
    op3_speed: Op3SpeedCap = field(default_factory=Op3SpeedCap)
    fall_ratio: float = 0.6
    reset_after_fall_s: float = 3.0
    settle_s: float = 0.5
    lookahead: int = 0
    ground_start: bool = True
    clips_dir: str = "clips"
    record_video: bool = False


@dataclass
class FrameInfo:
    """One live frame, as the viewer shows it and ``--telemetry`` writes it (velocities z-up world, m/s).

    Attributes:
        frame: index since start. commanded_velocity: (3,) what the control asks (with ``op3``:
        times the retargeting scale, so it compares with the robot's velocities).
        reference_velocity: (3,) the kinematic reference's root. measured_velocity: (3,) the simulated root.
        gait: ``stand``, ``walk`` or ``run``. styles: the style weights. assist_bw: the root assist force
        in body weights. fallen: the body is down. recording: ``off``, ``on (N frames)``, ``writing``,
        ``saved DIR`` or ``failed: ...``. timings_ms: generator, retarget, physics (sync is the viewer's).
        diverged: the physics blew up in this frame. reset: why the loop reset after this frame
        (``fall``, ``diverged``; empty: it did not); ``resets`` counts them since start.
        lookahead_frames: frames the source runs ahead of the body; lookahead_ms: the latency that adds
        between a command and the body's response, ms.
    """

    frame: int
    commanded_velocity: np.ndarray
    reference_velocity: np.ndarray
    measured_velocity: np.ndarray
    gait: str
    styles: dict
    assist_bw: float
    fallen: bool
    recording: str
    timings_ms: dict
    diverged: bool = False
    reset: str = ""
    resets: int = 0
    lookahead_frames: int = 0
    lookahead_ms: float = 0.0
    speed_cap: float | None = None
    run_allowed: bool = True
    capped: bool = False

    def to_json(self) -> dict:
        out = dataclasses.asdict(self)
        for k in ("commanded_velocity", "reference_velocity", "measured_velocity"):
            out[k] = [round(float(v), 4) for v in getattr(self, k)]
        out["timings_ms"] = {k: round(v, 3) for k, v in self.timings_ms.items()}
        out["assist_bw"] = round(self.assist_bw, 4)
        if self.speed_cap is not None:
            out["speed_cap"] = round(self.speed_cap, 4)
        return out


class LiveLoop:
    """Source, retargeting and tracking, stepped one frame at a time (see the module docstring).

    Args:
        source: the pose source (its fps is the loop's: 30 fps gives 16 physics steps per frame).
        config: the loop's settings.
    """

    def __init__(self, source: PoseSource, config: LiveConfig = LiveConfig()) -> None:
        self.source, self.config = source, config
        rot, tr = source.reset()
        R, p = forward_kinematics(source.skeleton, rot[None], tr[None])
        pr = source.profile
        self.humanoid = build_humanoid(source.skeleton, config.humanoid, root=pr.root, feet=pr.contact_joints,
                                       stand_pose=(R[0], p[0]), hinge_order=pr.hinge_order, profile=pr)
        self.retargeter = None
        if config.robot == "op3":
            from artimo.retarget.op3_retarget import Op3Retargeter
            from artimo.sim.op3.model import Op3Indices, build_op3_model, state_to_qpos

            self.op3_model = build_op3_model()
            self._state_to_qpos = state_to_qpos
            self.retargeter = Op3Retargeter(source.skeleton, pr, config.op3_retarget, fps=source.fps)
            self._limit = Op3ControlLimiter(config.op3_speed, source.styles, source.control_config, source.fps)
            if isinstance(source, PlaybackSource):  # the servo robot cannot balance a slow-motion gait
                source.min_rate = max(source.min_rate, OP3_MIN_RATE)
            # the OP3's own gains and assist (not the skeleton humanoid's); strict as the loop
            op3 = dataclasses.replace(config.op3, strict=config.op3.strict or config.track.strict)
            idx = Op3Indices.of(self.op3_model)
            self.tracker: HumanoidTracker | Op3Tracker = Op3Tracker(self.op3_model, idx.qpos, idx.dof, op3,
                                                                    source.fps)
        else:
            self.tracker = HumanoidTracker(self.humanoid, config.track, source.fps, lookahead=config.lookahead)
        self.model = self.tracker.model
        self._record: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]] | None = None
        self._record_state = "off"
        self._writer: threading.Thread | None = None
        self.last_clip: Path | None = None
        self.frame = 0
        self.resets = {"fall": 0, "diverged": 0}
        self._begin(rot, tr)

    # -- state ---------------------------------------------------------------------------------
    def _target(self, rot: np.ndarray, tr: np.ndarray, previous: np.ndarray | None) -> tuple[np.ndarray, float]:
        """The tracker's target qpos for a pose, and the retargeting time (s)."""
        if self.retargeter is None:
            q = pose_to_qpos(self.humanoid, rot, tr, previous)
            q[2] += self._lift
            return q, 0.0
        t0 = time.perf_counter()
        R, p = forward_kinematics(self.source.skeleton, rot[None], tr[None])
        frame = self.retargeter.step(p[0], R[0], self.source.contacts)
        q = self._state_to_qpos(frame.state, self.op3_model)
        if previous is not None and q[ROOT_QUAT] @ previous[ROOT_QUAT] < 0:
            q[ROOT_QUAT] = -q[ROOT_QUAT]
        return q, time.perf_counter() - t0

    def _begin(self, rot: np.ndarray, tr: np.ndarray) -> None:
        self.start_pose = (rot, tr)
        self._lift = 0.0
        if self.retargeter is not None:
            self.retargeter.reset()
            self._limit.reset()
        q, _ = self._target(rot, tr, None)
        if self.retargeter is None and self.config.ground_start:
            # the source's floor is where its standing start's lowest point is (the generator's stands
            # about 1 cm above it): the reference is shifted onto the simulated floor, up or down
            _, _, lowest = body_summary(self.humanoid, q[None])
            self._lift = -float(lowest[0])
            q[2] += self._lift
        lift = self.tracker.reset(q)
        self._lift += lift
        q[2] += lift  # the start pose standing on the floor, as the body was put
        for _ in range(round(self.config.settle_s * self.source.fps)):  # standing still on the start pose
            if self.tracker.step(q).diverged:
                raise SimulationError("the body does not stand still on the source's starting pose: the "
                                      "physics diverged while it settled (check the skeleton and the model)")
        self.reference_height = float(self.tracker.data.qpos[2])
        # the source's poses the body has not reached yet: the oldest is the one it tracks now
        self._pending = deque([(rot, tr)] * (self.tracker.lookahead + 1), maxlen=self.tracker.lookahead + 1)
        self._fallen_frames = 0

    def reset(self) -> None:
        """Back to the source's starting pose, the body at rest on it."""
        rot, tr = self.source.reset()
        self._begin(rot, tr)
        log.info("live loop reset")

    @property
    def lift(self) -> float:
        """Metres the reference is raised so that the start pose stands on the floor (the clip's floor shift)."""
        return self._lift

    @property
    def tracked_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The source pose (rotations, translations) the body is at now: ``lookahead`` frames behind
        :attr:`last_pose`, the newest."""
        return self._pending[0]

    @property
    def speed_cap(self) -> float | None:
        """The OP3's top speed in the robot's m/s (``LiveConfig.op3_speed`` times the retargeting scale);
        None: no cap (the skeleton humanoid, or no ``max_speed``)."""
        cap = self.config.op3_speed.max_speed
        if self.retargeter is None or cap is None:
            return None
        return cap * float(self.retargeter.scale)

    @property
    def data(self):
        """The simulated state (MjData of :attr:`model`)."""
        return self.tracker.data

    @property
    def reference_qpos(self) -> np.ndarray:
        """(nq,) the current kinematic reference in the tracked model's coordinates."""
        return self.tracker.reference

    # -- recording -------------------------------------------------------------------------------
    @property
    def recording(self) -> str:
        if self._record is not None:
            return f"on ({len(self._record)} frames)"
        return self._record_state

    def toggle_recording(self) -> None:
        """Start recording poses, or stop and write the clip folder in a background thread."""
        if self._record is None:
            if self._writer is not None and self._writer.is_alive():
                log.warning("the previous recording is still being written; try again in a moment")
                return
            self._record = []
            log.info("recording started")
            return
        poses, self._record = self._record, None
        if len(poses) < 2:
            self._record_state = "off (too short)"
            return
        src = self.source
        motion = Motion(src.skeleton, np.stack([p[0] for p in poses]), np.stack([p[1] for p in poses]), src.fps,
                        scale=src.scale, source="artimo play")
        # the source's own foot contacts (the generator's), which the OP3 retargeting uses as live
        own = [p[2] for p in poses if p[2] is not None]
        contacts = np.stack(own) if len(own) == len(poses) else None
        out = Path(self.config.clips_dir) / time.strftime("play-%Y%m%d-%H%M%S", time.gmtime())
        self._record_state = "writing"
        self._writer = threading.Thread(target=self._write_clip, args=(motion, out, contacts), name="artimo-record",
                                        daemon=True)
        self._writer.start()

    def _write_clip(self, motion: Motion, out: Path, contacts: np.ndarray | None = None) -> None:
        cfg = self.config
        # the tracking `artimo record` uses (its own assist gains), strict as the live loop
        track = dataclasses.replace(RecordConfig().track, strict=cfg.track.strict)
        # mocap playback plants its feet (fitted soles); the generator's slide (the builder's soles)
        rc = RecordConfig(video=cfg.record_video, profile=self.source.profile.name, humanoid=cfg.humanoid,
                          track=track, fit_soles=isinstance(self.source, PlaybackSource))
        extras = []
        try:
            if cfg.robot == "op3":
                from artimo.sim.op3.clip import Op3TrackConfig, track_op3, write_op3

                # the live loop's own OP3 settings (strict as the loop) and the source's contacts
                op3 = dataclasses.replace(cfg.op3, strict=cfg.op3.strict or cfg.track.strict)
                result = track_op3(motion, self.source.profile, Op3TrackConfig(retarget=cfg.op3_retarget, track=op3),
                                   contacts=contacts)

                def add_op3(stage: Path) -> dict:
                    write_op3(stage, result)
                    return {"op3": result.metrics}

                extras.append(add_op3)
            metrics = record_clip(motion, out, rc, extras=extras)
            self.last_clip = out
            from artimo.sim.op3.fall import fall_summary, fallen_bodies

            falls = fall_summary(metrics)
            self._record_state = f"saved {out} ({metrics['frames']} frames; {falls})"
            (log.warning if fallen_bodies(metrics) else log.info)("recording written to %s; %s", out, falls)
        except Exception as exc:  # noqa: BLE001 (a failed write must not stop the live loop)
            self._record_state = f"failed: {exc}"
            log.error("writing the recording to %s failed: %s", out, exc)

    def wait_for_recording(self, timeout: float = 60.0) -> None:
        """Block until a clip being written is on disk (tests, shutdown)."""
        if self._writer is not None:
            self._writer.join(timeout)

    # -- one frame -------------------------------------------------------------------------------
    def _fallen(self, qpos: np.ndarray, target: np.ndarray) -> bool:
        """Down: the root below ``fall_ratio`` of the reference's height, or tilted over 60 degrees from it."""
        if float(qpos[2]) < self.config.fall_ratio * max(float(target[2]), 1e-3):
            return True
        R, Rr = np.empty(9), np.empty(9)
        mujoco.mju_quat2Mat(R, qpos[ROOT_QUAT])
        mujoco.mju_quat2Mat(Rr, target[ROOT_QUAT])
        up = Rr.reshape(3, 3)[2]  # world up in the reference root's frame
        return float(R.reshape(3, 3)[2] @ up) < 0.5

    def step(self, control: Control) -> FrameInfo:
        """Advance one frame under ``control``."""
        src = self.source
        capped = False
        if self.retargeter is not None:  # the OP3 walks, no faster than its cap
            control, capped = self._limit(control)
        t0 = time.perf_counter()
        rot, tr = src.step(control)
        t1 = time.perf_counter()
        target, t_retarget = self._target(rot, tr, self.tracker.newest)
        t2 = time.perf_counter()
        result: FrameResult = self.tracker.step(target)
        t3 = time.perf_counter()
        self.last_pose, self.last_result = (rot, tr), result
        self._pending.append((rot, tr))
        if self._record is not None:
            self._record.append((rot, tr, src.contacts))
        d = self.data
        styles = dict(control.styles) or ({src.default_style: 1.0} if src.default_style else {})
        cmd = resolve_control(dataclasses.replace(control, styles=styles if src.styles else {}), src.styles,
                              src.control_config)  # the speed of the styles asked for
        fallen = self._fallen(d.qpos, self.tracker.reference)  # against the frame the body is at
        self._fallen_frames = self._fallen_frames + 1 if fallen else 0
        reset = ""
        if result.diverged:
            reset = "diverged"
        elif self.config.reset_after_fall_s > 0 and self._fallen_frames > self.config.reset_after_fall_s * src.fps:
            reset = "fall"
        v_cmd = Y_UP_TO_MJ @ cmd.velocity
        if self.retargeter is not None:
            v_cmd = v_cmd * float(self.retargeter.scale)  # the OP3 walks the human's path scaled down
        styles = {k: float(v) for k, v in control.styles.items()} if src.styles else {}
        gait = "stand" if cmd.speed < 0.05 else ("run" if control.run else "walk")
        info = FrameInfo(
            frame=self.frame, commanded_velocity=v_cmd,
            reference_velocity=self.tracker.reference_velocity[0:3].copy(), measured_velocity=d.qvel[0:3].copy(),
            gait=gait, styles=styles, assist_bw=result.assist_bw, fallen=fallen, recording=self.recording,
            timings_ms={"generator": 1e3 * (t1 - t0), "retarget": 1e3 * (t_retarget if self.retargeter else t2 - t1),
                        "physics": 1e3 * (t3 - t2)},
            diverged=result.diverged, reset=reset, resets=sum(self.resets.values()) + bool(reset),
            lookahead_frames=self.tracker.lookahead, lookahead_ms=round(1e3 * self.tracker.lookahead / src.fps, 1),
            speed_cap=self.speed_cap, run_allowed=self.retargeter is None or self.config.op3_speed.allow_run,
            capped=capped,
        )
        self.frame += 1
        if reset:  # standing at rest on the source's start, never on a pose in flight (issue 20)
            self.resets[reset] += 1
            log.warning("live loop: %s at frame %d (%d falls, %d divergences so far): reset to the standing start",
                        "the physics diverged" if reset == "diverged" else "the body stayed down",
                        info.frame, self.resets["fall"], self.resets["diverged"])
            self.reset()
        return info

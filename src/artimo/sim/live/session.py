"""A headless live session: the live loop of ``artimo play`` driven by a control script, no viewer.

``artimo play --headless --control SCRIPT.json --out DIR`` runs :class:`~artimo.sim.live.loop.LiveLoop`
itself, frame by frame, exactly as the viewer does (the same source, retargeting, streaming tracker,
falls and resets), with each frame's :class:`~artimo.control.command.Control` taken from a control
script (the format of ``artimo generate``, ``docs/control-scripts.md``) instead of the keyboard. It
writes, into ``DIR``:

- ``telemetry.jsonl``: one line per frame, as ``artimo play --telemetry`` writes it (command,
  commanded / reference / measured root velocity, assist, fallen, diverged, reset, stage timings)
  plus ``t`` (s of the session), ``control`` (the script's frame) and ``lookahead_frames`` (how many
  frames of the reference the tracker sees ahead of the body, ``LiveConfig.lookahead``).
- for the skeleton humanoid, the clip folder of ``artimo record`` computed from what the live body did
  (not re-tracked by the recorder): ``reference.bvh`` (the source's poses the body tracked), ``filtered.bvh`` (the
  simulated body), ``states.npz``, ``metrics.json`` (the clip metrics plus a ``live`` section) and
  ``config.json``; for the OP3, ``reference.bvh``, ``states.npz`` (the OP3's qpos) and the ``live``
  metrics.

The humanoid's folder appears at once when the session ends (staged, then moved into place, as
``artimo record``'s); the OP3's files are each written atomically.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from artimo.atomic import atomic_path, atomic_write_json, atomic_write_text
from artimo.config import save_config
from artimo.control.command import Control
from artimo.control.script import ControlScript
from artimo.errors import ControlError
from artimo.motion import Motion, write_bvh
from artimo.sim.humanoid.reference import Reference
from artimo.sim.live.loop import FrameInfo, LiveLoop
from artimo.sim.live.tracking import Op3Tracker
from artimo.sim.recording.clip_metrics import clip_metrics, file_skating
from artimo.sim.recording.recorder import Clip, RecordConfig, clip_series, filtered_motion, write_clip
from artimo.sim.tracking.frame_log import FrameLog

__all__ = ["SessionResult", "control_row", "run_session"]

log = logging.getLogger(__name__)


@dataclass
class SessionResult:
    """What a headless session did.

    Attributes:
        out_dir: the folder written. frames: frames run (the script's steps).
        summary: the ``live`` section of ``metrics.json`` (falls, resets, assist, frame times).
    """

    out_dir: Path
    frames: int
    summary: dict


def control_row(control: Control) -> dict:
    """A control as a JSON-ready dict (heading and facing in degrees)."""
    return {"stick": [round(float(v), 4) for v in control.stick],
            "heading_deg": round(float(np.degrees(control.heading)), 3),
            "velocity": None if control.velocity is None else [round(float(v), 4) for v in control.velocity],
            "facing_deg": None if control.facing is None else round(float(np.degrees(control.facing)), 3),
            "run": bool(control.run), "styles": {k: round(float(w), 4) for k, w in control.styles.items()}}


def _check_script(loop: LiveLoop, script: ControlScript) -> None:
    known = set(loop.source.styles)
    for i, seg in enumerate(script.segments):
        unknown = sorted(set(seg.styles or {}) - known)
        if unknown and known:
            raise ControlError(f"{script.source}: segments[{i}].styles: {unknown} unknown to the source; "
                               f"known: {sorted(known)}")
        if unknown:
            log.warning("%s: segments[%d] names styles %s; mocap playback has no styles: ignored",
                        script.source, i, unknown)


def _summary(infos: list[FrameInfo], fps: float) -> dict:
    frame_ms = np.array([sum(i.timings_ms.get(k, 0.0) for k in ("generator", "retarget", "physics")) for i in infos])
    assist = np.array([i.assist_bw for i in infos])
    falls = [i.frame for i in infos if i.fallen and (i.frame == 0 or not infos[i.frame - 1].fallen)]
    return {
        "frames": len(infos),
        "seconds": len(infos) / fps,
        "falls": len(falls),
        "fall_times_s": [round(f / fps, 3) for f in falls],
        "fallen_frames": int(sum(i.fallen for i in infos)),
        "diverged_frames": int(sum(i.diverged for i in infos)),
        "resets": [{"frame": i.frame, "why": i.reset} for i in infos if i.reset],
        "assist_bw_mean": float(assist.mean()) if assist.size else 0.0,
        "lookahead_frames": infos[-1].lookahead_frames if infos else 0,
        "frame_ms": {"p50": float(np.percentile(frame_ms, 50)), "p95": float(np.percentile(frame_ms, 95)),
                     "max": float(frame_ms.max())} if frame_ms.size else {},
    }


def _reference(loop: LiveLoop, targets: np.ndarray, motion: Motion) -> Reference:
    """The session's reference as the recorder's :class:`Reference` (velocities by finite differences)."""
    model, fps = loop.tracker.model, loop.source.fps
    qvel = np.zeros((len(targets), model.nv))
    for f in range(1, len(targets)):
        mujoco.mj_differentiatePos(model, qvel[f], 1.0 / fps, targets[f - 1], targets[f])
    qvel[0] = qvel[1] if len(targets) > 1 else 0.0
    qacc = np.gradient(qvel, 1.0 / fps, axis=0) if len(targets) > 1 else np.zeros_like(qvel)
    return Reference(fps=fps, qpos=targets, qvel=qvel, qacc=qacc, ground_shift=loop.lift, motion=motion)


def run_session(loop: LiveLoop, script: ControlScript, out_dir: str | Path, *,
                on_frame: Callable[[FrameInfo], None] | None = None) -> SessionResult:
    """Run ``script`` through ``loop`` from its (reset) start and write ``out_dir`` (see the module doc).

    Raises:
        ControlError: a script naming a style the source does not know.
    """
    _check_script(loop, script)
    loop.reset()
    fps, n = loop.source.fps, script.num_steps(loop.source.fps)
    tracker = loop.tracker
    frames = None if isinstance(tracker, Op3Tracker) else FrameLog(tracker.humanoid, n + 1, tracker.physics_step)
    qpos = np.zeros((n + 1, tracker.model.nq))
    targets = np.zeros_like(qpos)
    poses = [loop.start_pose]
    infos: list[FrameInfo] = []
    rows: list[str] = []
    if frames is not None:
        frames.record(tracker.data, 0)
    qpos[0], targets[0] = tracker.data.qpos, tracker.reference
    t0 = time.perf_counter()
    for f, control in enumerate(script.controls(fps), start=1):
        info = loop.step(control)
        infos.append(info)
        poses.append(loop.tracked_pose)  # the frame the body is at (lookahead behind the source)
        qpos[f], targets[f] = tracker.data.qpos, tracker.reference
        if frames is not None:
            frames.assist[f] = loop.last_result.assist
            frames.record(tracker.data, f)
        row = info.to_json()
        row.update(t=round(f / fps, 4), control=control_row(control))
        rows.append(json.dumps(row))
        if on_frame is not None:
            on_frame(info)
    wall = time.perf_counter() - t0
    summary = _summary(infos, fps)
    src = loop.source
    motion = Motion(src.skeleton, np.stack([p[0] for p in poses]), np.stack([p[1] for p in poses]), fps,
                    scale=src.scale, source=f"artimo play --headless --control {script.source}")
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    record = RecordConfig(video=False, profile=src.profile.name, humanoid=loop.config.humanoid, track=loop.config.track,
                          fit_soles=False)

    def add_session_files(folder: Path) -> None:
        atomic_write_text(folder / "telemetry.jsonl", "\n".join(rows) + "\n")
        save_config(folder / "live_config.json", loop.config)

    if frames is not None:
        _write_humanoid(loop, out_dir, motion, targets, frames, record, summary, wall, n, add_session_files)
    else:
        _write_op3(out_dir, motion, qpos, targets, summary, record, fps)
        add_session_files(out_dir)
    return SessionResult(out_dir=out_dir, frames=n, summary=summary)


def _write_humanoid(loop: LiveLoop, out_dir: Path, motion: Motion, targets: np.ndarray, frames: FrameLog,
                    record: RecordConfig, summary: dict, wall: float, n: int,
                    add_files: Callable[[Path], None]) -> None:
    tracker = loop.tracker
    dt = float(tracker.model.opt.timestep)
    result = frames.result(sim_time=n * tracker.substeps * dt, wall_time=wall, physics_steps=n * tracker.substeps,
                           diverged_frame=None)
    body, profile = loop.humanoid, loop.source.profile
    ref = _reference(loop, targets, motion)
    metrics = clip_metrics(clip_series(motion, body, ref, result, profile, record), record.metrics)
    filtered = filtered_motion(motion, body, ref, result)
    metrics.update(file_skating(motion, filtered, profile.contact_joints, record.metrics.skating))
    metrics.update({"source": motion.source, "strict": record.track.strict, "body_mass_kg": body.mass,
                    "body_height_m": body.height, "ground_shift_mm": 1e3 * ref.ground_shift, "live": summary})
    clip = Clip(motion=motion, filtered=filtered, humanoid=body, reference=ref,
                result=result, metrics=metrics, profile=profile, notes=[])
    write_clip(out_dir, clip, record, extras=[lambda stage: add_files(stage)])


def _write_op3(out_dir: Path, motion: Motion, qpos: np.ndarray, targets: np.ndarray, summary: dict,
               record: RecordConfig, fps: float) -> None:
    from artimo.motion import BVHConfig

    out_dir.mkdir(exist_ok=True)
    write_bvh(out_dir / "reference.bvh", motion, BVHConfig(scale=record.bvh_scale))
    with atomic_path(out_dir / "states.npz") as tmp:
        np.savez_compressed(tmp, fps=np.float64(fps), qpos=qpos, reference_qpos=targets)
    atomic_write_json(out_dir / "metrics.json", {"robot": "op3", "frames": len(qpos), "live": summary})
    save_config(out_dir / "config.json", record)

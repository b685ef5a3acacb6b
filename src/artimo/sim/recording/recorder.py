"""Record a physically filtered clip: track a reference motion and write the clip folder.

The folder holds ``reference.bvh`` (the kinematic input, at the recording rate), ``filtered.bvh``
(the simulated motion mapped back into the same skeleton: hinge angles to the BVH Euler channels),
``states.npz`` (qpos, qvel, assist, contacts per frame), ``metrics.json``, ``config.json`` (the
resolved :class:`RecordConfig`), ``video.mp4`` (rendered afterwards, optional) and ``filmstrip.png``
(six frames of the same render side by side, with ``filmstrip``). Everything is
first written into a hidden staging folder beside the target and moved into place at the end, each
file atomically: a crash leaves no half-written file and no partial clip. A fall is not an error: it
is reported in the metrics and the clip is kept.

:func:`record_clip` takes a :class:`~artimo.motion.Motion`, whatever produced it (a mocap file, or
the run-time controller through :func:`artimo.sim.recording.generated.motion_from_control_script`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from artimo.atomic import atomic_path, atomic_write_json, umask_mode
from artimo.config import save_config
from artimo.errors import ProfileError, SimulationError
from artimo.motion import BVHConfig, Motion, SkeletonProfile, detect_profile, get_profile, write_bvh
from artimo.sim.constants import REFERENCE_HEIGHT, body_scale
from artimo.sim.humanoid.model import Humanoid, HumanoidConfig, build_humanoid
from artimo.sim.humanoid.presets import MOCAP_HUMANOID, RECORD_HUMANOID
from artimo.sim.humanoid.reference import (
    Reference,
    ReferenceConfig,
    body_summary,
    build_reference,
    qpos_to_local,
    resample_motion,
)
from artimo.sim.humanoid.skeleton_layout import still_joints
from artimo.sim.humanoid.soles import SoleFitConfig, fit_soles
from artimo.sim.recording.clip_metrics import ClipSeries, MetricsConfig, clip_metrics, file_skating
from artimo.sim.recording.render import RenderConfig, write_video
from artimo.sim.tracking.config import TrackConfig
from artimo.sim.tracking.presets import MOCAP_TRACK, RECORD_TRACK
from artimo.sim.tracking.result import TrackResult
from artimo.sim.tracking.tracker import track

__all__ = ["GENERATED_RECORD", "MOCAP_HUMANOID", "RECORD_HUMANOID", "Clip", "RecordConfig", "clip_series",
           "filtered_motion", "overlay_lines", "prepare_motion", "record_clip", "simulate_clip", "write_clip"]

log = logging.getLogger(__name__)

#: Files of an earlier recording that a new one without them removes.
_OPTIONAL_FILES = ("video.mp4", "filmstrip.png")


@dataclass(frozen=True)
class RecordConfig:
    """Everything a recording depends on (saved as ``config.json`` beside the clip).

    Attributes:
        fps: the recording rate; clips at another rate are resampled to it (noted in the metrics).
        video: render ``video.mp4`` afterwards.
        filmstrip: also write ``filmstrip.png`` (needs ``video``): frames of the same render side by side.
        fit_soles: lay each sole box on the floor plane of the clip's planted feet
            (:func:`artimo.sim.humanoid.soles.fit_soles`, tuned by ``sole_fit``) instead of the first frame's
            foot orientation; generated motion slides its feet and fits worse, so :data:`GENERATED_RECORD`
            does not fit (docs/tuning.md#fitted-soles).
        profile: skeleton profile name (``"bandai"``...); None = detect (the feet come from it).
        still_joint_tolerance: zero-offset joints the clip never turns by more than this, rad, get no hinges
            (:func:`artimo.sim.humanoid.skeleton_layout.still_joints`: CMU's hip bones, collars, hands); None: all.
        bvh_scale: metres per unit of the written reference.bvh and filtered.bvh (``--units``:
            1.0 for metres, 0.01 for centimetres); None = the source's units.
        bvh_rotation_order: Euler channel order of those files (``--rotation-order``, see
            :class:`~artimo.motion.bvh_read.BVHConfig`): ``"auto"`` keeps the skeleton's order except on
            joints near gimbal lock.
        humanoid, reference, track, metrics, render: the components' configs.
    """

    fps: float = 30.0
    video: bool = True
    filmstrip: bool = False
    fit_soles: bool = True
    sole_fit: SoleFitConfig = field(default_factory=SoleFitConfig)
    profile: str | None = None
    still_joint_tolerance: float | None = 1e-3
    bvh_scale: float | None = None
    bvh_rotation_order: Literal["source", "auto"] = "auto"
    humanoid: HumanoidConfig = MOCAP_HUMANOID
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    track: TrackConfig = MOCAP_TRACK
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    render: RenderConfig = field(default_factory=RenderConfig)


#: The recording of generated motion (``artimo record`` without ``--bvh``): its feet slide, so the builder's
#: soles (few planted frames to fit), RECORD_HUMANOID and RECORD_TRACK (docs/tuning.md#the-main-job).
GENERATED_RECORD = RecordConfig(fit_soles=False, humanoid=RECORD_HUMANOID, track=RECORD_TRACK)


@dataclass
class Clip:
    """A simulated clip, before it is written."""

    motion: Motion
    filtered: Motion
    humanoid: Humanoid
    reference: Reference
    result: TrackResult
    metrics: dict
    profile: SkeletonProfile | None
    notes: list[str]


def prepare_motion(motion: Motion, fps: float) -> tuple[Motion, list[str]]:
    """``motion`` at ``fps`` (resampled if its rate differs by more than 0.01 %), and notes saying so."""
    notes: list[str] = []
    if abs(motion.fps - fps) <= 1e-4 * fps:
        if motion.fps != fps:
            motion = dataclasses.replace(motion, fps=float(fps))
        return motion, notes
    src = motion.fps
    motion = resample_motion(motion, fps)
    note = f"resampled from {src:g} fps to {fps:g} fps ({motion.num_frames} frames)"
    log.warning("%s: %s", motion.source or "clip", note)
    notes.append(note)
    return motion, notes


def _profile(motion: Motion, name: str | None) -> SkeletonProfile | None:
    try:
        prof = get_profile(name) if name else detect_profile(motion.skeleton)
        prof.check(motion.skeleton)
        return prof
    except ProfileError as exc:
        if name:
            raise SimulationError(f"profile {name!r} does not fit the skeleton: {exc}") from exc
        log.info("no skeleton profile matches; finding the feet from the skeleton's structure")
        return None


def _build_body(motion: Motion, config: RecordConfig, profile: SkeletonProfile | None) -> Humanoid:
    """The humanoid of ``motion``'s skeleton standing in its first pose; with ``fit_soles``, its sole boxes
    laid on the floor plane of the clip's planted feet."""
    R, p = motion.global_transforms()
    root, feet = (profile.root, profile.contact_joints) if profile else (None, None)
    hinges = profile.hinge_order if profile else None
    tol = config.still_joint_tolerance
    rigid = () if tol is None else still_joints(motion.skeleton, motion.rotations, tol, root)
    humanoid = build_humanoid(motion.skeleton, config.humanoid, root=root, feet=feet, stand_pose=(R[0], p[0]),
                              hinge_order=hinges, profile=profile, rigid=rigid)
    if config.fit_soles:
        soles = fit_soles(R, p, motion.fps, humanoid.feet, config=config.sole_fit,
                          scale=humanoid.height / REFERENCE_HEIGHT)
        if soles:
            humanoid = build_humanoid(motion.skeleton, config.humanoid, root=root, feet=feet,
                                      stand_pose=(R[0], p[0]), soles=soles, hinge_order=hinges, profile=profile,
                                      rigid=rigid)
    return humanoid


def clip_series(motion: Motion, humanoid: Humanoid, ref: Reference, result: TrackResult,
            profile: SkeletonProfile | None, config: RecordConfig) -> ClipSeries:
    """What the clip metrics compare: the simulated and the reference body, the assist and its caps."""
    sim_j, sim_feet, sim_low = body_summary(humanoid, result.qpos)
    ref_j, ref_feet, _ = body_summary(humanoid, ref.qpos)
    names = [motion.skeleton.names[j] for j in humanoid.simulated]
    head = profile.head if profile and profile.head in names else _highest(names, ref_j)
    ac = config.track.assist
    strict = config.track.strict
    scale = body_scale(humanoid.mass, humanoid.height)
    return ClipSeries(
        fps=ref.fps,
        sim_joints=sim_j,
        ref_joints=ref_j,
        root_index=names.index(motion.skeleton.names[humanoid.root]),
        head_index=names.index(head) if isinstance(head, str) else head,
        sim_feet=sim_feet.reshape(len(sim_feet), -1, 3),
        ref_feet=ref_feet.reshape(len(ref_feet), -1, 3),
        sim_lowest=sim_low,
        sim_qpos=result.qpos,
        assist=result.assist,
        weight=humanoid.weight,
        max_force=0.0 if strict else ac.max_force * humanoid.weight,
        max_torque=0.0 if strict else ac.max_torque * scale,
        saturated=result.saturated,
        wall_time=result.wall_time,
        sim_time=result.sim_time,
        diverged_frame=result.diverged_frame,
        overdriven=result.overdriven,
    )


def filtered_motion(motion: Motion, humanoid: Humanoid, ref: Reference, result: TrackResult) -> Motion:
    """The simulated body as a motion on ``motion``'s skeleton, at the file's floor level."""
    q = result.qpos.copy()
    q[:, 2] -= ref.ground_shift  # back to the file's floor level
    rot, tr = qpos_to_local(humanoid, q, motion.rotations, motion.translations)
    return dataclasses.replace(
        motion, rotations=rot, translations=tr, source=None if motion.source is None else f"filtered:{motion.source}"
    )


def simulate_clip(motion: Motion, config: RecordConfig = RecordConfig(), *,
                  on_frame: Callable[[int], None] | None = None) -> Clip:
    """Build the humanoid of ``motion``'s skeleton, track it, and compute the metrics (writes nothing).

    Raises:
        SimulationError: a skeleton the builder cannot use. A diverged simulation does not raise: it
            counts as a fall and the metrics say ``diverged``.
    """
    motion, notes = prepare_motion(motion, config.fps)
    profile = _profile(motion, config.profile)
    humanoid = _build_body(motion, config, profile)
    ref = build_reference(humanoid, motion, config.reference)
    result = track(humanoid, ref, config.track, on_frame=on_frame)
    metrics = clip_metrics(clip_series(motion, humanoid, ref, result, profile, config), config.metrics)
    filtered = filtered_motion(motion, humanoid, ref, result)
    metrics.update(file_skating(motion, filtered, profile.contact_joints if profile else _foot_names(humanoid),
                                config.metrics.skating))
    metrics.update({
        "source": motion.source, "strict": config.track.strict, "notes": notes,
        "ground_shift_mm": 1e3 * ref.ground_shift, "body_mass_kg": humanoid.mass, "body_height_m": humanoid.height,
        "body_stature_m": humanoid.stature, "hinges": int(humanoid.model.nu),
        "physics_hz": 1.0 / float(humanoid.model.opt.timestep),
        "body_contact_share": float(np.mean(result.body_contact)),
        "diverged": result.diverged_frame is not None, "diverged_frame": result.diverged_frame,
    })  # fmt: skip
    if metrics["fall"]:
        log.warning("%s: the humanoid fell at %.2f s (frame %d); the clip is kept", motion.source or "clip",
                    metrics["fall_time_s"], metrics["fall_frame"])
    return Clip(motion=motion, filtered=filtered, humanoid=humanoid, reference=ref, result=result, metrics=metrics,
                profile=profile, notes=notes)


def _foot_names(h: Humanoid) -> tuple[str, ...]:  # (ankle, toe) per leg, a profile's contact_joints order
    n, par = h.skeleton.names, h.skeleton.parents
    return tuple(x for t in h.toes for x in (n[par[t]], n[t])) or tuple(n[j] for j in h.feet)


def _highest(names: list[str], joints: np.ndarray) -> int:
    return int(np.argmax(joints[0, :, 2]))


def _write_states(path: Path, clip: Clip) -> None:
    r = clip.result
    h = clip.humanoid
    import mujoco

    geoms = [mujoco.mj_id2name(h.model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in h.foot_geoms]
    with atomic_path(path) as tmp:
        np.savez_compressed(
            tmp,
            fps=np.float64(clip.reference.fps),
            qpos=r.qpos,
            qvel=r.qvel,
            assist=r.assist,
            contacts=r.contacts,
            contact_force=r.contact_force,
            body_contact=r.body_contact,
            actuator_force=r.actuator_force,
            reference_qpos=clip.reference.qpos,
            foot_geoms=np.array(geoms),
            joint_names=np.array([h.skeleton.names[j] for j in h.simulated]),
        )


def write_clip(
    out_dir: str | Path,
    clip: Clip,
    config: RecordConfig = RecordConfig(),
    *,
    extras: Sequence[Callable[[Path], dict | None]] = (),
    on_video_frame: Callable[[int], None] | None = None,
) -> Path:
    """Write the clip folder ``out_dir`` (see the module doc); returns it.

    ``extras`` are called with the staging folder to add their own files (``op3.npz``) and may
    return metrics to merge under their own keys. The folder appears complete or not at all; an
    existing folder gets its files replaced one by one (each atomically).
    """
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.partial-", dir=out_dir.parent))
    try:
        os.chmod(stage, umask_mode(folder=True))  # mkdtemp makes it 0700; it becomes the clip folder
        bvh = BVHConfig(scale=config.bvh_scale, rotation_order=config.bvh_rotation_order)
        write_bvh(stage / "reference.bvh", clip.motion, bvh)
        write_bvh(stage / "filtered.bvh", clip.filtered, bvh)
        _write_states(stage / "states.npz", clip)
        save_config(stage / "config.json", config)
        metrics = dict(clip.metrics)
        for extra in extras:
            more = extra(stage)
            if more:
                metrics.update(more)
        metrics["video"] = False
        if config.video:
            write_video(
                stage / "video.mp4",
                clip.humanoid.model,
                clip.result.qpos,
                clip.reference.fps,
                config.render,
                on_video_frame,
                ghost_qpos=clip.reference.qpos,
                texts=overlay_lines(clip),
                filmstrip_path=stage / "filmstrip.png" if config.filmstrip else None,
            )
            metrics["video"] = True
        atomic_write_json(stage / "metrics.json", _jsonable(metrics))
        _commit(stage, out_dir)
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)
    return out_dir


def _commit(stage: Path, out_dir: Path) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        raise SimulationError(f"{out_dir} exists and is not a folder")
    if out_dir.exists():
        with contextlib.suppress(OSError):
            out_dir.rmdir()  # empty: replace it whole
    if not out_dir.exists():
        os.replace(stage, out_dir)
        return
    for f in sorted(stage.iterdir()):
        os.replace(f, out_dir / f.name)
    for name in _OPTIONAL_FILES:
        if not (stage / name).exists():
            with contextlib.suppress(FileNotFoundError):
                (out_dir / name).unlink()  # a stale video or filmstrip of an earlier recording


def overlay_lines(clip: Clip) -> list[list[str]]:
    """The video's text per frame: time and frame, root assist (body weights), the clip's metrics.

    Frame ``f`` of ``N`` is shown at ``f / fps`` s; the clip lasts ``(N - 1) / fps`` s (frames are
    instants, the first at 0 s), as ``metrics.json``'s ``duration_s``.
    """
    m, r = clip.metrics, clip.result
    fps, n = clip.reference.fps, r.qpos.shape[0]
    assist = np.linalg.norm(r.assist[:, :3], axis=1) / clip.humanoid.weight  # (F,) body weights
    summary = (
        f"MPJPE {m['mpjpe_global_mm']:.0f} mm, skating {m.get('skating_reference_mm', float('nan')):.1f} -> "
        f"{m.get('skating_filtered_mm', float('nan')):.1f} mm/frame"
    )
    fall = None if not m["fall"] else m["fall_time_s"]
    return [
        [
            f"{f / fps:5.2f} / {(n - 1) / fps:.2f} s   frame {f + 1}/{n}",
            f"root assist {assist[f]:.2f} body weight",
            summary,
            "no fall" if fall is None else (f"FELL at {fall:.2f} s" if f / fps >= fall else f"falls at {fall:.2f} s"),
        ]
        for f in range(n)
    ]


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def record_clip(
    motion: Motion,
    out_dir: str | Path,
    config: RecordConfig = RecordConfig(),
    *,
    extras: Sequence[Callable[[Path], dict | None]] = (),
    on_frame: Callable[[int], None] | None = None,
    on_video_frame: Callable[[int], None] | None = None,
) -> dict:
    """Track ``motion`` and write its clip folder; returns the metrics (also in ``metrics.json``).

    This is the hook every source of motion goes through: a mocap clip, or generated motion.
    """
    clip = simulate_clip(motion, config, on_frame=on_frame)
    write_clip(out_dir, clip, config, extras=extras, on_video_frame=on_video_frame)
    import json

    return json.loads((Path(out_dir) / "metrics.json").read_text())

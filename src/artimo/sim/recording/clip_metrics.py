"""Metrics of a recorded clip (PHC, MoCapAct, UHC/PhysDiff conventions: docs/references.md#clip-metrics).

All inputs are arrays in the z-up simulation world, metres, one row per frame at ``fps``; the output
is a flat JSON-ready dict with lengths in millimetres (``*_mm``), as in the papers.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from artimo.motion.foot_skating import SkatingConfig, motion_foot_skating
from artimo.motion.motion import Motion
from artimo.sim.constants import FREE_QPOS

__all__ = ["ClipSeries", "MetricsConfig", "clip_metrics", "fall_frame", "file_skating", "sole_corner_skating",
           "standing_frames"]


@dataclass(frozen=True)
class MetricsConfig:
    """Thresholds.

    Attributes:
        contact_height: a sole corner counts as in contact below this height, m (5 mm; the diagnostic
            :func:`sole_corner_skating`).
        skate_threshold: corner displacement above which a contact pair counts as sliding, m/frame.
        fall_head_ratio: a fall when the head is below this fraction of the reference head height.
        fall_error: or when the mean body error exceeds this, m.
        skating: the foot skating of the two written files (:func:`file_skating`).
        still_speed: the reference stands still where its root moves slower than this horizontally, m/s
            (speed over one frame, averaged over ``still_window`` frames)...
        still_min_s: ...for at least this long, s (the ``standing_*`` metrics).
        still_window: frames of that average.
    """

    contact_height: float = 0.005
    skate_threshold: float = 0.0025
    fall_head_ratio: float = 0.5
    fall_error: float = 0.5
    skating: SkatingConfig = dataclasses.field(default_factory=SkatingConfig)
    still_speed: float = 0.05
    still_min_s: float = 1.0
    still_window: int = 5


def sole_corner_skating(points: np.ndarray, contact_height: float = 0.005, threshold: float = 0.0025) -> dict:
    """A diagnostic: the slide of the sole boxes' corners (F, P, 3), z-up metres.

    Not the clip's foot skating (that is :func:`artimo.motion.foot_skating.motion_foot_skating` on the two
    written BVH files): the corners are the simulated body's, which a user of the files never sees.

    For each point within ``contact_height`` of the ground in frames t and t+1, the horizontal
    displacement between them. Returns ``skating_mm`` (mean, mm/frame; 0 without contacts),
    ``skating_share`` (share of those contact pairs moving more than ``threshold``) and
    ``contact_pairs`` (their number).
    """
    z = points[..., 2]
    both = (z[:-1] < contact_height) & (z[1:] < contact_height)  # (F-1, P)
    disp = np.linalg.norm(points[1:, :, :2] - points[:-1, :, :2], axis=-1)
    d = disp[both]
    n = int(d.size)
    return {
        "skating_mm": float(1e3 * d.mean()) if n else 0.0,
        "skating_share": float(np.mean(d > threshold)) if n else 0.0,
        "contact_pairs": n,
    }


def _ratio(a: float, b: float) -> float | None:
    return a / b if b > 0 else None


def file_skating(reference: Motion, filtered: Motion, joints: tuple[str, ...],
                 config: SkatingConfig = SkatingConfig()) -> dict:
    """The clip's foot skating as a user measures it: :func:`~artimo.motion.foot_skating.motion_foot_skating`
    on the motions written to ``reference.bvh`` and ``filtered.bvh``, whole clips (after a fall too).

    Args:
        reference, filtered: the two motions (same skeleton, y-up metres, same fps).
        joints: the profile's ``contact_joints``; with four, in the profile order (left ankle, left toe,
            right ankle, right toe), the ankles (1st, 3rd) and toes (2nd, 4th) are also averaged.

    Returns:
        ``skating_reference_mm``, ``skating_filtered_mm`` (mean of the joints, mm/frame),
        ``skating_ratio_filtered_over_reference`` (None when the reference does not skate),
        ``skating_joints`` ({joint: {reference_mm, filtered_mm, ratio}}), with four joints
        ``skating_{ankles,toes}_{reference,filtered}_mm`` and ``skating_{ankles,toes}_ratio``, and
        ``skating_contact_height_m`` (H).
    """
    ref = motion_foot_skating(reference, joints, config)
    sim = motion_foot_skating(filtered, joints, config)
    out: dict = {
        "skating_reference_mm": ref["overall"],
        "skating_filtered_mm": sim["overall"],
        "skating_ratio_filtered_over_reference": _ratio(sim["overall"], ref["overall"]),
        "skating_joints": {j: {"reference_mm": ref[j], "filtered_mm": sim[j], "ratio": _ratio(sim[j], ref[j])}
                           for j in joints},
        "skating_contact_height_m": config.contact_height,
    }
    if len(joints) == 4:
        for role, pair in (("ankles", (joints[0], joints[2])), ("toes", (joints[1], joints[3]))):
            r = 0.5 * (ref[pair[0]] + ref[pair[1]])
            f = 0.5 * (sim[pair[0]] + sim[pair[1]])
            out.update({f"skating_{role}_reference_mm": r, f"skating_{role}_filtered_mm": f,
                        f"skating_{role}_ratio": _ratio(f, r)})
    return out


def fall_frame(sim_head_z: np.ndarray, ref_head_z: np.ndarray, body_error: np.ndarray,
               config: MetricsConfig = MetricsConfig()) -> int | None:
    """First frame of a fall (head below ``fall_head_ratio`` x the reference's, or mean body error
    above ``fall_error``), or None."""
    bad = (sim_head_z < config.fall_head_ratio * ref_head_z) | (body_error > config.fall_error)
    idx = np.flatnonzero(bad)
    return int(idx[0]) if idx.size else None


@dataclass(frozen=True)
class ClipSeries:
    """What a recorded clip's metrics are computed from: its simulated and reference series, F frames.

    Attributes:
        fps: frames per second.
        sim_joints, ref_joints: (F, J, 3) joint positions, simulated and reference, m.
        root_index, head_index: joint indices into the J axis.
        sim_feet, ref_feet: (F, P, 3) sole corner points, m.
        sim_lowest: (F,) height of the lowest point of the simulated body (geoms), m.
        sim_qpos: (F, nq) simulated coordinates (jitter on the hinges, after the free joint's).
        assist: (F, 6) root wrench, force N then torque N m.
        weight: body weight m g, N.
        max_force, max_torque: the assist caps (N, N m); 0 in strict mode.
        saturated: (F,) share of actuators at their force limit.
        wall_time, sim_time: s, of the physics loop.
        diverged_frame: where the simulation blew up, if it did (counted as a fall).
        overdriven: (F,) share of hinges whose actuator force plus the tracker's feed-forward exceeds the
            actuator's limit (``actuator_overdrive_share``; None when the tracker does not say).
    """

    fps: float
    sim_joints: np.ndarray
    ref_joints: np.ndarray
    root_index: int
    head_index: int
    sim_feet: np.ndarray
    ref_feet: np.ndarray
    sim_lowest: np.ndarray
    sim_qpos: np.ndarray
    assist: np.ndarray
    weight: float
    max_force: float
    max_torque: float
    saturated: np.ndarray
    wall_time: float
    sim_time: float
    diverged_frame: int | None = None
    overdriven: np.ndarray | None = None

    @property
    def num_frames(self) -> int:
        """F."""
        return int(self.sim_joints.shape[0])

    def first(self, n: int) -> ClipSeries:
        """The series cut to their first ``n`` frames (the scalars unchanged)."""
        cut = {f: getattr(self, f)[:n] for f in ("sim_joints", "ref_joints", "sim_feet", "ref_feet", "sim_lowest",
                                                 "sim_qpos", "assist", "saturated")}
        over = None if self.overdriven is None else self.overdriven[:n]
        return dataclasses.replace(self, **cut, overdriven=over)


def clip_metrics(series: ClipSeries, config: MetricsConfig = MetricsConfig()) -> dict:
    """Every clip metric; after a fall, each covers the frames before it (``metric_frames``).

    The keys: ``frames``, ``metric_frames``, ``fps``, ``duration_s``, the tracking errors
    (:func:`_tracking_errors`), the fall (``fall``, ``fall_frame``, ``fall_time_s``, ``survival``), the
    contact measures (:func:`_contact_metrics`), standing still (:func:`_standing_metrics`: ``standing_frames``,
    ``standing_assist_mean_bw``, ``standing_root_speed_m_s``), the assist and actuators (:func:`_effort_metrics`),
    ``physics_wall_s`` and ``real_time_factor``.
    """
    F_all = series.num_frames
    fall = _fall(series, config)
    # after a fall the numbers describe a body on the floor: every metric covers the frames before it
    F = F_all if fall is None else max(fall, 2)
    s = series.first(F)
    return {
        "frames": int(F_all),
        "metric_frames": int(F),
        "fps": float(s.fps),
        "duration_s": float((F_all - 1) / s.fps),
        **_tracking_errors(s),
        "fall": fall is not None,
        "fall_frame": fall,
        "fall_time_s": None if fall is None else float(fall / s.fps),
        "survival": float((F_all if fall is None else fall) / F_all),
        **_contact_metrics(s, config),
        **_standing_metrics(s, config),
        **_effort_metrics(s),
        "physics_wall_s": float(s.wall_time),
        "real_time_factor": float(s.sim_time / max(s.wall_time, 1e-9)),
    }


def _body_error(s: ClipSeries) -> np.ndarray:
    """(F, J) distance of each simulated joint from the reference's, m."""
    return np.linalg.norm(s.sim_joints - s.ref_joints, axis=-1)


def _fall(s: ClipSeries, config: MetricsConfig) -> int | None:
    """The fall's frame (:func:`fall_frame`; a numerical blow-up counts where it happened), or None."""
    body_err = _body_error(s).mean(axis=1)
    fall = fall_frame(s.sim_joints[:, s.head_index, 2], s.ref_joints[:, s.head_index, 2], body_err, config)
    if s.diverged_frame is not None:  # a numerical blow-up counts as a fall where it happened
        fall = s.diverged_frame if fall is None else min(fall, s.diverged_frame)
    return fall


def _tracking_errors(s: ClipSeries) -> dict:
    """MPJPE (global, root-relative), velocity and acceleration errors, root drift; mm."""
    sim, ref, r = s.sim_joints, s.ref_joints, s.root_index
    err = _body_error(s)
    rel_s = sim - sim[:, r : r + 1]
    rel_r = ref - ref[:, r : r + 1]
    local = np.linalg.norm(rel_s - rel_r, axis=-1)
    vel_err = np.linalg.norm(np.diff(sim, axis=0) - np.diff(ref, axis=0), axis=-1)
    acc_err = np.linalg.norm(np.diff(sim, 2, axis=0) - np.diff(ref, 2, axis=0), axis=-1)
    drift = np.linalg.norm(sim[:, r, :2] - ref[:, r, :2], axis=-1)
    return {
        "mpjpe_global_mm": float(1e3 * err.mean()),
        "mpjpe_local_mm": float(1e3 * local.mean()),
        "velocity_error_mm": float(1e3 * vel_err.mean()) if vel_err.size else 0.0,
        "acceleration_error_mm": float(1e3 * acc_err.mean()) if acc_err.size else 0.0,
        "root_drift_final_mm": float(1e3 * drift[-1]),
        "root_drift_mean_mm": float(1e3 * drift.mean()),
    }


def _contact_metrics(s: ClipSeries, config: MetricsConfig) -> dict:
    """The sole corners' slide (simulated and reference, a diagnostic), penetration and floating, mm."""
    skate_ref = sole_corner_skating(s.ref_feet, config.contact_height, config.skate_threshold)
    skate_sim = sole_corner_skating(s.sim_feet, config.contact_height, config.skate_threshold)
    pen = np.clip(-s.sim_lowest, 0.0, None)
    floating = np.clip(s.sim_lowest, 0.0, None)
    ratio = skate_sim["skating_mm"] / skate_ref["skating_mm"] if skate_ref["skating_mm"] > 0 else None
    return {
        "sole_corner_skating_reference_mm": skate_ref["skating_mm"],
        "sole_corner_skating_simulation_mm": skate_sim["skating_mm"],
        "sole_corner_skating_share_reference": skate_ref["skating_share"],
        "sole_corner_skating_share_simulation": skate_sim["skating_share"],
        "sole_corner_skating_ratio_sim_over_ref": ratio,
        "penetration_mean_mm": float(1e3 * pen.mean()),
        "penetration_max_mm": float(1e3 * pen.max()),
        "floating_mean_mm": float(1e3 * floating.mean()),
    }


def standing_frames(root: np.ndarray, fps: float, config: MetricsConfig = MetricsConfig()) -> np.ndarray:
    """(F,) bool: the frames where a root path ``(F, 3)`` (z up, m) stands still: its horizontal speed
    (averaged over ``still_window`` frames) below ``still_speed`` for at least ``still_min_s``."""
    F = len(root)
    if F < 2:
        return np.zeros(F, bool)
    v = np.r_[0.0, np.linalg.norm(np.diff(root[:, :2], axis=0), axis=1) * fps]
    v[0] = v[1]
    k = max(1, int(config.still_window))
    v = np.convolve(v, np.ones(k) / k, mode="same")
    still = v < config.still_speed
    out = np.zeros(F, bool)
    need = config.still_min_s * fps
    start = None
    for i, flag in enumerate(np.r_[still, False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            if i - start >= need:
                out[start:i] = True
            start = None
    return out


def _standing_metrics(s: ClipSeries, config: MetricsConfig) -> dict:
    """Where the reference stands still (:func:`standing_frames`): the assist and the simulated root's speed."""
    still = standing_frames(s.ref_joints[:, s.root_index], s.fps, config)
    if not still.any():
        return {"standing_frames": 0, "standing_assist_mean_bw": None, "standing_root_speed_m_s": None}
    f_bw = np.linalg.norm(s.assist[:, :3], axis=1) / s.weight
    root = s.sim_joints[:, s.root_index, :2]
    v = np.r_[0.0, np.linalg.norm(np.diff(root, axis=0), axis=1) * s.fps]
    v[0] = v[1] if len(v) > 1 else 0.0
    return {
        "standing_frames": int(still.sum()),
        "standing_assist_mean_bw": float(f_bw[still].mean()),
        "standing_root_speed_m_s": float(v[still].mean()),
    }


def _effort_metrics(s: ClipSeries) -> dict:
    """Hinge jitter (jerk), the assist's size and time at its caps, actuator saturation and overdrive."""
    F = s.num_frames
    hinge = s.sim_qpos[:, FREE_QPOS:]
    jerk = np.linalg.norm(np.diff(hinge, 3, axis=0), axis=-1) * s.fps**3 if F > 3 else np.zeros(1)
    f_bw = np.linalg.norm(s.assist[:, :3], axis=1) / s.weight
    tq = np.linalg.norm(s.assist[:, 3:], axis=1)
    at_cap = np.zeros(F, bool)
    if s.max_force > 0:
        at_cap |= np.linalg.norm(s.assist[:, :3], axis=1) >= 0.99 * s.max_force
    if s.max_torque > 0:
        at_cap |= tq >= 0.99 * s.max_torque
    return {
        "jitter_jerk_rad_s3": float(jerk.mean()),
        "assist_force_mean_bw": float(f_bw.mean()),
        "assist_force_p95_bw": float(np.percentile(f_bw, 95)),
        "assist_torque_mean_nm": float(tq.mean()),
        "assist_torque_p95_nm": float(np.percentile(tq, 95)),
        "assist_at_cap_share": float(at_cap.mean()),
        "actuator_saturation_share": float(np.mean(s.saturated)),
        "actuator_overdrive_share": None if s.overdriven is None else float(np.mean(s.overdriven)),
    }

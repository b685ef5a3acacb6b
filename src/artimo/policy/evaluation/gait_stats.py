"""Gait statistics of a clip: speed, cadence, stride, arm swing and trunk lean (issue 22's style measure).

A style classifier that scores 100 % on every set cannot tell a wrong-speed elderly walk from a real
one. These five numbers can, and a generated clip's can be compared with the real takes' of the same
style as z-scores (:func:`z_scores`). All from world joint positions ``(F, J, 3)``, y up, metres:

- **speed** (m/s): the root's horizontal path length over the clip's duration;
- **cadence** (steps/min): foot contacts begun per minute, both feet (a foot is in contact within
  ``contact_height`` of its lowest height and slower than ``contact_speed``): the contacts begun by
  either foot, pooled, over the time between the first and the last of them (so that a short clip in
  which one foot begins a single contact is not counted at half the rate);
- **stride** (m): the distance covered per two steps, ``2 speed / (cadence / 60)``;
- **arm swing** (m): the hands' fore-aft range relative to the root, along the body's facing (from hips
  and shoulders), 5th to 95th percentile, averaged over both hands;
- **trunk lean** (deg): the mean angle of root -> head from the vertical, forward positive.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from artimo.policy.data.root import facing_directions
from artimo.policy.evaluation.motion_quality import QualityError

__all__ = ["GAIT_STATS", "GaitJoints", "GaitStats", "gait_stats", "z_scores"]

#: the statistics, in the order of :class:`GaitStats`
GAIT_STATS = ("speed_m_s", "cadence_steps_min", "stride_m", "arm_swing_m", "trunk_lean_deg")


@dataclass(frozen=True)
class GaitJoints:
    """Indices into the joint axis of the positions (a profile's roles: :meth:`from_names`)."""

    root: int
    head: int
    left_hand: int
    right_hand: int
    left_foot: int
    right_foot: int
    left_hip: int
    right_hip: int
    left_shoulder: int
    right_shoulder: int

    @classmethod
    def from_names(cls, names: Sequence[str], profile) -> GaitJoints:
        """From joint ``names`` and a :class:`~artimo.motion.profiles.SkeletonProfile` (its first and third
        contact joints are the left and right ankles)."""
        idx = list(names).index
        feet = profile.contact_joints
        return cls(idx(profile.root), idx(profile.head), idx(profile.left_hand), idx(profile.right_hand),
                   idx(feet[0]), idx(feet[2] if len(feet) > 2 else feet[1]), idx(profile.left_hip),
                   idx(profile.right_hip), idx(profile.left_shoulder), idx(profile.right_shoulder))


@dataclass(frozen=True)
class GaitStats:
    """The five statistics of one clip (see the module doc for their definitions and units)."""

    speed_m_s: float
    cadence_steps_min: float
    stride_m: float
    arm_swing_m: float
    trunk_lean_deg: float

    def as_dict(self) -> dict[str, float]:
        return {k: round(float(v), 4) for k, v in dataclasses.asdict(self).items()}


def _onsets(foot: np.ndarray, fps: float, height: float, speed: float) -> np.ndarray:
    """Frames at which one foot ``(F, 3)`` begins a contact (low and slow)."""
    y = foot[:, 1]
    v = np.zeros(len(foot))
    v[1:] = np.linalg.norm(np.diff(foot[:, [0, 2]], axis=0), axis=1) * fps
    v[0] = v[1]
    down = (y - y.min() < height) & (v < speed)
    return np.flatnonzero(down[1:] & ~down[:-1]) + 1


def _step_rate(feet: list[np.ndarray], fps: float, height: float, speed: float) -> float:
    """Steps per second of both feet (each ``(F, 3)``): contacts begun by either foot, pooled, over the time
    between the first and the last one (the clip's ends cut no step in half); 0 with fewer than two."""
    onsets = np.sort(np.concatenate([_onsets(f, fps, height, speed) for f in feet]))
    if len(onsets) < 2 or onsets[-1] == onsets[0]:
        return 0.0
    return float((len(onsets) - 1) * fps / (onsets[-1] - onsets[0]))


def gait_stats(positions: np.ndarray, joints: GaitJoints, fps: float, contact_height: float = 0.03,
               contact_speed: float = 0.5) -> GaitStats:
    """The gait statistics of ``positions`` ``(F, J, 3)`` (y up, m) at ``fps``.

    Raises:
        QualityError: fewer than two frames, or non-finite positions.
    """
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 3 or p.shape[0] < 2 or p.shape[2] != 3:
        raise QualityError(f"gait stats: expected positions (F >= 2, J, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise QualityError("gait stats: positions hold NaN or infinity")
    j = joints
    duration = (len(p) - 1) / fps
    root = p[:, j.root]
    speed = float(np.linalg.norm(np.diff(root[:, [0, 2]], axis=0), axis=1).sum() / duration)
    cadence = 60.0 * _step_rate([p[:, j.left_foot], p[:, j.right_foot]], fps, contact_height, contact_speed)
    stride = 2.0 * speed / (cadence / 60.0) if cadence > 0 else 0.0
    facing = facing_directions(p[:, j.left_hip], p[:, j.right_hip], p[:, j.left_shoulder], p[:, j.right_shoulder])
    swing = []
    for hand in (j.left_hand, j.right_hand):
        fore = np.einsum("fi,fi->f", p[:, hand] - root, facing)
        lo, hi = np.percentile(fore, [5, 95])
        swing.append(hi - lo)
    trunk = p[:, j.head] - root
    lean = np.degrees(np.arctan2(np.einsum("fi,fi->f", trunk, facing), trunk[:, 1]))
    return GaitStats(speed, cadence, stride, float(np.mean(swing)), float(np.mean(lean)))


def z_scores(value: GaitStats, reference: Sequence[GaitStats]) -> dict[str, float | None]:
    """Each statistic of ``value`` as a z-score against the ``reference`` clips' (None: their spread is 0, up
    to rounding: at most 1e-9 of the mean's magnitude).

    Raises:
        QualityError: fewer than two reference clips.
    """
    if len(reference) < 2:
        raise QualityError(f"z-scores need at least two reference clips, got {len(reference)}")
    out: dict[str, float | None] = {}
    for name in GAIT_STATS:
        ref = np.array([getattr(r, name) for r in reference])
        sd, mean = float(ref.std(ddof=1)), float(ref.mean())
        flat = not math.isfinite(sd) or sd <= 1e-9 * max(1.0, abs(mean))  # no spread but rounding's
        out[name] = None if flat else round((getattr(value, name) - mean) / sd, 3)
    return out

"""Measures of transitions (issue 22 item 4): pops, response time, heading lag and standing sway.

All from world joint positions ``(F, J, 3)`` (metres, y up) at a clip's ``fps``, the same functions
for generated clips and for the motion capture (``benchmarks/transitions.py``):

- **per-frame mean joint jerk** (:func:`joint_jerk`, m/s³): the third forward difference of every
  joint's world position, ``p[f+3] - 3 p[f+2] + 3 p[f+1] - p[f]``, times ``fps³``, its length, averaged
  over the joints. Value ``f`` (of ``F - 3``) spans frames ``f .. f+3``; at 30 fps a constant jerk
  ``j`` gives exactly ``j`` (a cubic's third difference is exact).
- **horizontal speed** (:func:`horizontal_speed`, m/s): ``np.gradient`` (central differences) of a
  joint's (x, z), its length, then a centred moving average over ``window_s`` (edges padded with the
  end values), which removes the step-to-step sway of the hips.
- **time to a fraction of a command** (:func:`time_to_fraction`, s): from the frame of the command
  to the first frame whose speed reaches ``fraction * target``.
  :func:`time_below` times a stop the same way, to the first frame at or under a speed.
- **heading lag** (:func:`heading_lag_deg`, degrees): ``wrap(commanded yaw - actual yaw)`` turned
  into the direction of the turn (positive: behind the command), for the facing from hips and
  shoulders (:func:`facing_yaw`) or the travel direction (:func:`travel_yaw`).
- **sway** (:func:`sway`): over a standing window, the hips' horizontal distance from their mean
  position (RMS of both axes together, mm) and the mean joint speed (mm/s).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from artimo.policy.data.root import facing_directions, wrap_angle, yaw_from_direction
from artimo.policy.evaluation.motion_quality import QualityError

__all__ = ["Sway", "facing_yaw", "heading_lag_deg", "horizontal_speed", "joint_jerk", "sway", "time_below",
           "time_to_fraction", "travel_yaw"]


def _positions(positions: np.ndarray, min_frames: int) -> np.ndarray:
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 3 or p.shape[-1] != 3 or p.shape[0] < min_frames:
        raise QualityError(f"transitions: need positions (F >= {min_frames}, J, 3), got shape {p.shape}")
    return p


def joint_jerk(positions: np.ndarray, fps: float) -> np.ndarray:
    """Per-frame mean joint jerk ``(F - 3,)`` m/s³ of positions ``(F, J, 3)`` m (see the module docstring)."""
    p = _positions(positions, 4)
    return np.linalg.norm(np.diff(p, 3, axis=0), axis=-1).mean(axis=1) * float(fps) ** 3


def horizontal_speed(points: np.ndarray, fps: float, window_s: float = 0.5) -> np.ndarray:
    """Smoothed horizontal speed ``(F,)`` m/s of one joint's world path ``(F, 3)`` (x, z; y is up).

    ``window_s``: the centred moving average's length (rounded to an odd number of frames; below
    1.5 frames: no smoothing).
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise QualityError(f"transitions: need a path (F >= 2, 3), got shape {p.shape}")
    speed = np.linalg.norm(np.gradient(p[:, [0, 2]], axis=0), axis=1) * float(fps)
    n = int(round(window_s * fps)) // 2
    if n < 1:
        return speed
    padded = np.pad(speed, (n, n), mode="edge")
    return np.convolve(padded, np.ones(2 * n + 1) / (2 * n + 1), mode="valid")


def time_to_fraction(speed: np.ndarray, fps: float, start: int, target: float, fraction: float = 0.9) -> float:
    """Seconds from frame ``start`` to the first frame at or after it with ``speed >= fraction * target``
    (NaN if none)."""
    hit = np.flatnonzero(np.asarray(speed)[start:] >= fraction * target)
    return float(hit[0] / fps) if hit.size else float("nan")


def time_below(speed: np.ndarray, fps: float, start: int, level: float) -> float:
    """Seconds from frame ``start`` to the first frame at or after it with ``speed <= level`` (NaN if none)."""
    hit = np.flatnonzero(np.asarray(speed)[start:] <= level)
    return float(hit[0] / fps) if hit.size else float("nan")


def facing_yaw(positions: np.ndarray, left_hip: int, right_hip: int, left_shoulder: int,
               right_shoulder: int) -> np.ndarray:
    """Yaw ``(F,)`` rad of the body's facing, from hips and shoulders (the data's root facing)."""
    p = _positions(positions, 1)
    d = facing_directions(p[:, left_hip], p[:, right_hip], p[:, left_shoulder], p[:, right_shoulder])
    return np.asarray(yaw_from_direction(d), dtype=np.float64)


def travel_yaw(points: np.ndarray, fps: float, window_s: float = 0.5) -> np.ndarray:
    """Yaw ``(F,)`` rad of the direction of travel of a path ``(F, 3)``: the velocity (central
    differences), smoothed as in :func:`horizontal_speed`, per component."""
    p = np.asarray(points, dtype=np.float64)
    v = np.gradient(p, axis=0) * float(fps)
    n = int(round(window_s * fps)) // 2
    if n >= 1:
        k = np.ones(2 * n + 1) / (2 * n + 1)
        v = np.stack([np.convolve(np.pad(v[:, i], (n, n), mode="edge"), k, mode="valid") for i in range(3)], -1)
    v[:, 1] = 0.0
    return np.asarray(yaw_from_direction(v), dtype=np.float64)


def heading_lag_deg(commanded: np.ndarray, actual: np.ndarray, turn_sign: float) -> np.ndarray:
    """``(F,)`` degrees by which ``actual`` yaw trails ``commanded`` (rad, ``(F,)`` each) in a turn of
    ``turn_sign`` (+1: counter-clockwise seen from above, -1: clockwise); negative: ahead."""
    d = wrap_angle(np.asarray(commanded, np.float64) - np.asarray(actual, np.float64))
    return np.degrees(np.sign(turn_sign) * d)


@dataclasses.dataclass(frozen=True)
class Sway:
    """How much a standing body moves.

    Attributes:
        hips_mm: RMS horizontal distance of the hips from their mean position (mm).
        joint_speed_mm_s: mean speed of all joints over all frames (mm/s).
        frames: frames measured.
    """

    hips_mm: float
    joint_speed_mm_s: float
    frames: int


def sway(positions: np.ndarray, fps: float, hips: int) -> Sway:
    """:class:`Sway` of a standing window ``(F >= 2, J, 3)`` m; ``hips``: the hips' joint index."""
    p = _positions(positions, 2)
    h = p[:, hips][:, [0, 2]]
    rms = float(np.sqrt(((h - h.mean(0)) ** 2).sum(1).mean()))
    speed = float(np.linalg.norm(np.diff(p, axis=0), axis=-1).mean() * fps)
    return Sway(1000.0 * rms, 1000.0 * speed, len(p))

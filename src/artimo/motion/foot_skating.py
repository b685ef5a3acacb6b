"""Foot skating of a motion's contact joints, the measure of the motion-generation papers.

Per foot joint and frame pair, the horizontal displacement weighted by how close the joint is to the
clip's floor (Zhang et al. 2018, docs/references.md#foot-skating):

    s = |Δp_xz| (2 - 2^(h/H))   where h < H, else 0,

with ``h`` the joint's height above its floor (the mean of the pair's two frames, negative values
counted as 0, so the weight lies in [0, 1]), ``H`` = 2.5 cm, and the result averaged over all frame
pairs (a joint in the air adds 0), in millimetres per frame. The weight is 1 on the floor, 1 - (√2 - 1)
≈ 0.586 at H/2 and 0 from H up.

The clip's floor is per joint: a low percentile (default the 5th) of that joint's heights in that clip.
An ankle rests several centimetres above the toes, so one floor for all foot joints would leave the
ankles always "in the air"; a percentile rather than the minimum keeps one deep frame (a penetration,
a capture glitch) from lifting every other frame. The same function measures a reference and the
clip filtered from it, each on its own frames: this is what a user computes from the two BVH files.

Positions are y-up world metres, as :meth:`Motion.positions` gives them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from artimo.errors import ArtimoError
from artimo.motion.motion import Motion

__all__ = ["SkatingConfig", "foot_skating_mm", "motion_foot_skating", "skating_weight"]


@dataclass(frozen=True)
class SkatingConfig:
    """The measure's constants.

    Attributes:
        contact_height: H, m: the weight falls from 1 at the floor to 0 at this height (2.5 cm).
        floor_percentile: the percentile (0-100) of a joint's heights taken as its floor.
    """

    contact_height: float = 0.025
    floor_percentile: float = 5.0


def skating_weight(h: np.ndarray, contact_height: float = 0.025) -> np.ndarray:
    """The weight ``2 - 2^(h/H)`` of heights ``h`` (m, any shape) above the floor, 0 from H up.

    Heights below the floor count as 0 (weight 1).
    """
    h = np.clip(np.asarray(h, dtype=np.float64), 0.0, None)
    return np.where(h < contact_height, 2.0 - np.power(2.0, h / contact_height), 0.0)


def foot_skating_mm(positions: np.ndarray, config: SkatingConfig = SkatingConfig()) -> np.ndarray:
    """Weighted foot skating of each joint, mm per frame.

    Args:
        positions: ``(F, K, 3)`` y-up world positions of K foot joints, m, F >= 2.
        config: the measure's constants.

    Returns:
        ``(K,)`` mean over the F - 1 frame pairs of ``|Δp_xz| (2 - 2^(h/H))``, mm/frame.
    """
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[0] < 2:
        raise ArtimoError(f"foot skating: expected positions of shape (F >= 2, K, 3), got {p.shape}")
    floor = np.percentile(p[..., 1], config.floor_percentile, axis=0)  # (K,)
    h = 0.5 * (p[1:, :, 1] + p[:-1, :, 1]) - floor  # (F-1, K)
    step = np.linalg.norm(p[1:][..., [0, 2]] - p[:-1][..., [0, 2]], axis=-1)
    return 1e3 * (step * skating_weight(h, config.contact_height)).mean(axis=0)


def motion_foot_skating(
    motion: Motion, joints: Sequence[str], config: SkatingConfig = SkatingConfig()
) -> dict[str, float]:
    """Weighted foot skating of ``motion``'s named joints (e.g. a profile's ``contact_joints``).

    Returns:
        ``{joint name: mm/frame, ..., "overall": mean of the joints}``.

    Raises:
        ArtimoError: a joint the skeleton lacks, or fewer than 2 frames.
    """
    names = list(motion.skeleton.names)
    missing = [j for j in joints if j not in names]
    if missing or not joints:
        raise ArtimoError(f"foot skating: joints {missing or list(joints)} not in the skeleton ({', '.join(names)})")
    idx = [names.index(j) for j in joints]
    per = foot_skating_mm(motion.positions()[:, idx], config)
    out = {j: float(v) for j, v in zip(joints, per, strict=True)}
    out["overall"] = float(per.mean())
    return out

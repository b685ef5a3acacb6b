"""Pose MMD between styles: which real style a set of poses is nearest to (issue 22's style measure).

A style classifier that scores 100 % on every set cannot rank a generated style against the real
ones. The maximum mean discrepancy between the pose distributions can: it is 0 for identical sets and
grows as they part, without a ceiling that every set reaches.

- **Representation** (:func:`pose_features`): each frame's joint positions relative to the root joint,
  turned about the vertical so that the body's facing (from hips and shoulders,
  :func:`artimo.policy.data.root.facing_directions`) points along +Z, in metres; the root itself
  (always 0) left out: ``3 (J - 1)`` numbers per frame, every ``every``-th frame. The same function is
  applied to real and generated clips; where the character walks and which way it faces drop out, the
  posture and its swing stay.
- **Kernel**: Gaussian ``k(a, b) = exp(-gamma ||a - b||²)``, the biased MMD² of
  :func:`artimo.policy.evaluation.metrics.mmd2` (the paper's equation A4).
- **Bandwidth** (:func:`pooled_gamma`): the median heuristic ``gamma = 1 / median ||a - b||²`` over
  pairs of the real poses of all styles pooled (at most 2,000, drawn with a seed), fixed once for
  every comparison, so that the numbers of different sets are on one scale.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from artimo.policy.data.root import facing_directions
from artimo.policy.evaluation import metrics as M
from artimo.policy.evaluation.gait_stats import GaitJoints
from artimo.policy.evaluation.motion_quality import QualityError

__all__ = ["nearest_style", "pooled_gamma", "pose_features", "style_mmd"]


def pose_features(positions: np.ndarray, joints: GaitJoints, every: int = 1) -> np.ndarray:
    """Facing-aligned, root-relative joint positions ``(ceil(F / every), 3 (J - 1))`` (m).

    Args:
        positions: ``(F, J, 3)`` world joint positions, y up (m).
        joints: the roles of the joints (root, hips, shoulders; the others are kept as they are).
        every: keep every n-th frame (neighbouring frames are nearly the same sample).

    Raises:
        QualityError: a wrong shape, non-finite positions, or ``every < 1``.
    """
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 3 or p.shape[0] < 1 or p.shape[2] != 3 or p.shape[1] < 2:
        raise QualityError(f"pose features: expected positions (F >= 1, J >= 2, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise QualityError("pose features: positions hold NaN or infinity")
    if every < 1:
        raise QualityError(f"pose features: every must be >= 1, got {every}")
    p = p[::every]
    j = joints
    facing = facing_directions(p[:, j.left_hip], p[:, j.right_hip], p[:, j.left_shoulder], p[:, j.right_shoulder])
    yaw = np.arctan2(facing[:, 0], facing[:, 2])  # (F,) forward = (sin yaw, 0, cos yaw)
    rel = p - p[:, j.root : j.root + 1]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x, z = rel[..., 0], rel[..., 2]
    local = np.stack([c * x - s * z, rel[..., 1], s * x + c * z], axis=-1)  # facing -> +Z
    keep = [k for k in range(p.shape[1]) if k != j.root]
    return local[:, keep].reshape(len(p), -1)


def pooled_gamma(real: Mapping[str, np.ndarray], seed: int = 0, max_samples: int = 2000) -> float:
    """The median-heuristic kernel parameter (1/m²) over the real poses of every style pooled."""
    if not real:
        raise QualityError("pose MMD: no real styles to fix the kernel bandwidth from")
    return M.median_gamma(np.concatenate(list(real.values())), max_samples=max_samples, seed=seed)


def style_mmd(
    generated: Mapping[str, np.ndarray], real: Mapping[str, np.ndarray], gamma: float
) -> dict[str, dict[str, float]]:
    """MMD² from every generated style's poses to every real style's, ``{generated: {real: MMD²}}``.

    Args:
        generated, real: style name -> pose features ``(n, d)`` (:func:`pose_features`).
        gamma: the kernel parameter (:func:`pooled_gamma`).
    """
    yy = {r: M.kernel_sum(y, y, gamma) for r, y in real.items()}
    return {g: {r: float(M.mmd2(x, y, gamma, yy_sum=yy[r])) for r, y in real.items()} for g, x in generated.items()}


def nearest_style(row: Mapping[str, float]) -> str:
    """The real style with the smallest MMD² in one row of :func:`style_mmd`."""
    if not row:
        raise QualityError("pose MMD: no real styles to compare with")
    return min(row, key=lambda k: row[k])

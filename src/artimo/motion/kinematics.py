"""Forward kinematics over all frames at once."""

from __future__ import annotations

import numpy as np

from artimo.errors import ArtimoError
from artimo.motion.rotations import matrix_from_quat
from artimo.motion.skeleton import Skeleton

__all__ = ["end_site_positions", "forward_kinematics", "forward_kinematics_matrices"]


def forward_kinematics(
    skeleton: Skeleton, rotations: np.ndarray, translations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Global joint rotations and positions from local ones, vectorized over frames.

    Args:
        skeleton: J joints, parents before children.
        rotations: ``(F, J, 4)`` local unit quaternions ``(w, x, y, z)``, or ``(F, J, 3, 3)`` matrices.
        translations: ``(F, J, 3)`` metres, local translations (joint origin in the parent frame).

    Returns:
        ``(global_rotations (F, J, 3, 3), global_positions (F, J, 3) metres)``:
        ``G_j = G_p R_j`` and ``P_j = P_p + G_p t_j`` (root: ``G_0 = R_0``, ``P_0 = t_0``).
        Both are frames-first views of joints-first buffers (computed per joint over all frames),
        so they are not C-contiguous; ``np.ascontiguousarray`` them if a consumer needs that.
    """
    rotations = np.asarray(rotations, dtype=np.float64)
    if rotations.shape[-1] == 4 and rotations.ndim == 3:
        # joints first, so that every joint's (F, 3, 3) block is contiguous
        local_jf = matrix_from_quat(np.swapaxes(rotations, 0, 1))
        return _fk_joints_first(skeleton, local_jf, translations)
    elif rotations.ndim == 4 and rotations.shape[-2:] == (3, 3):
        local = rotations
    else:
        raise ArtimoError(
            f"forward_kinematics: rotations must be (F, J, 4) or (F, J, 3, 3), got {rotations.shape}"
        )
    return forward_kinematics_matrices(skeleton, local, translations)


def forward_kinematics_matrices(
    skeleton: Skeleton, local: np.ndarray, translations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`forward_kinematics` with local rotation matrices ``(F, J, 3, 3)``."""
    local = np.asarray(local, dtype=np.float64)
    if local.ndim != 4 or local.shape[-2:] != (3, 3):
        raise ArtimoError(f"forward_kinematics: local rotations must be (F, J, 3, 3), got {local.shape}")
    return _fk_joints_first(skeleton, np.array(np.swapaxes(local, 0, 1), order="C"), translations)  # a copy


def _fk_joints_first(
    skeleton: Skeleton, local: np.ndarray, translations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """FK on joints-first local matrices ``(J, F, 3, 3)``, which it overwrites with the global ones
    (callers pass a buffer of their own); returns frames-first views."""
    translations = np.asarray(translations, dtype=np.float64)
    j, f = local.shape[:2]
    if j != skeleton.num_joints or translations.shape != (f, j, 3):
        raise ArtimoError(
            f"forward_kinematics: expected rotations for (F, {skeleton.num_joints}) joints and translations "
            f"(F, {skeleton.num_joints}, 3), got {(f, j)} and {translations.shape}"
        )
    t = np.swapaxes(translations, 0, 1)  # (J, F, 3) view
    glob_r = local  # overwritten joint by joint, parents first: G_j = G_p R_j
    glob_p = np.empty((j, f, 3))
    glob_p[0] = t[0]
    parents = skeleton.parents
    for i in range(1, j):
        gp = glob_r[parents[i]]
        np.add(glob_p[parents[i]], np.einsum("fab,fb->fa", gp, t[i]), out=glob_p[i])  # P_j = P_p + G_p t_j
        np.matmul(gp, local[i], out=glob_r[i])
    return np.swapaxes(glob_r, 0, 1), np.swapaxes(glob_p, 0, 1)


def end_site_positions(
    skeleton: Skeleton, global_rotations: np.ndarray, global_positions: np.ndarray
) -> np.ndarray:
    """World positions ``(F, E, 3)`` metres of the skeleton's E end sites."""
    if not skeleton.end_sites:
        return np.zeros((global_positions.shape[0], 0, 3))
    idx = np.array([j for j, _ in skeleton.end_sites])
    off = np.array([o for _, o in skeleton.end_sites])  # (E, 3)
    return global_positions[:, idx] + np.einsum("feab,eb->fea", global_rotations[:, idx], off)

"""Forward kinematics over all frames at once.

The joints are processed one tree depth at a time (all joints of a depth in one array operation),
on component-major arrays: entry ``(a, b)`` of every joint's rotation in every frame is one
contiguous row ``(J, F)``. Each depth is then two ``einsum`` calls and one add, whatever its number
of joints, instead of one ``matmul`` (a BLAS call per 3x3 product) and one ``einsum`` per joint:
~1.6x faster on the shared takes (docs/tuning-bvh.md). The products are summed in plain IEEE
arithmetic, so results differ from the per-joint BLAS products by at most a few ulp.
"""

from __future__ import annotations

import functools

import numpy as np

from artimo.errors import ArtimoError
from artimo.motion.rotations import matrix_components
from artimo.motion.skeleton import Skeleton

__all__ = ["end_site_positions", "forward_kinematics", "forward_kinematics_matrices"]

Levels = tuple[np.ndarray, tuple[tuple[int, int, np.ndarray], ...]]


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
        Both are frames-first views of joints-first buffers, so they are not C-contiguous;
        ``np.ascontiguousarray`` them if a consumer needs that.
    """
    rotations = np.asarray(rotations, dtype=np.float64)
    if rotations.shape[-1] == 4 and rotations.ndim == 3:
        order, _ = _levels(skeleton.parents)
        _check(skeleton, rotations.shape[:2], translations)
        f, j = rotations.shape[:2]
        q = np.take(np.transpose(rotations, (2, 1, 0)), order, axis=1)  # (4, J, F) in depth order
        local = matrix_components(q.reshape(4, j * f)).reshape(3, 3, j, f)
        return _fk_levels(skeleton, local, translations)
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
    order, _ = _levels(skeleton.parents)
    _check(skeleton, local.shape[:2], translations)
    components = np.take(np.transpose(local, (2, 3, 1, 0)), order, axis=2)  # (3, 3, J, F), a copy
    return _fk_levels(skeleton, components, translations)


def _check(skeleton: Skeleton, frames_joints: tuple[int, ...], translations: np.ndarray) -> None:
    f, j = frames_joints
    if j != skeleton.num_joints or np.shape(translations) != (f, j, 3):
        raise ArtimoError(
            f"forward_kinematics: expected rotations for (F, {skeleton.num_joints}) joints and translations "
            f"(F, {skeleton.num_joints}, 3), got {(f, j)} and {np.shape(translations)}"
        )


@functools.lru_cache(maxsize=128)
def _levels(parents: tuple[int, ...]) -> Levels:
    """The joints in order of tree depth (``order (J,)``: the root, then depth 1, ...), and per depth
    >= 1 the slice ``[start, stop)`` of its joints in that order with their parents' places in it
    ``(stop - start,)``. Memoized; read-only."""
    depth = [0] * len(parents)
    for i in range(1, len(parents)):
        depth[i] = depth[parents[i]] + 1
    order = sorted(range(len(parents)), key=lambda i: (depth[i], i))
    place = {joint: n for n, joint in enumerate(order)}
    levels = []
    start = 1
    for d in range(1, max(depth, default=0) + 1):
        members = [i for i in order if depth[i] == d]
        levels.append((start, start + len(members), np.array([place[parents[i]] for i in members], np.intp)))
        start += len(members)
    order_a = np.array(order, dtype=np.intp)
    for a in (order_a, *(lv[2] for lv in levels)):
        a.setflags(write=False)
    return order_a, tuple(levels)


def _fk_levels(
    skeleton: Skeleton, local: np.ndarray, translations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """FK on component-major local matrices ``(3, 3, J, F)`` (joints in depth order; a buffer of the
    caller's, overwritten) and translations ``(F, J, 3)`` in file order;
    returns frames-first views of joints-first ``(J, F, 3, 3)`` and ``(J, F, 3)`` buffers in file order."""
    order, levels = _levels(skeleton.parents)
    j, f = local.shape[2:]
    t = np.take(np.transpose(np.asarray(translations, dtype=np.float64), (2, 1, 0)), order, axis=1)  # (3, J, F)
    glob_r = local  # overwritten one depth at a time, parents first: G_j = G_p R_j
    glob_p = np.empty((3, j, f))
    glob_p[:, 0] = t[:, 0]
    product = np.empty((3, 3, max((b - a for a, b, _ in levels), default=0), f))  # one depth's G_j
    for start, stop, parent in levels:
        gp = glob_r[:, :, parent]  # (3, 3, n, F), a gather
        np.einsum("abnf,bnf->anf", gp, t[:, start:stop], out=glob_p[:, start:stop])
        glob_p[:, start:stop] += glob_p[:, parent]  # P_j = P_p + G_p t_j
        out = product[:, :, : stop - start]
        np.einsum("abnf,bcnf->acnf", gp, local[:, :, start:stop], out=out)
        glob_r[:, :, start:stop] = out  # (einsum may not write over its own input)
    rotations = np.empty((j, f, 3, 3))  # joints-first buffers in file order, as callers expect
    rotations[order] = np.transpose(glob_r, (2, 3, 0, 1))
    positions = np.empty((j, f, 3))
    positions[order] = np.transpose(glob_p, (1, 2, 0))
    return np.swapaxes(rotations, 0, 1), np.swapaxes(positions, 0, 1)


def end_site_positions(
    skeleton: Skeleton, global_rotations: np.ndarray, global_positions: np.ndarray
) -> np.ndarray:
    """World positions ``(F, E, 3)`` metres of the skeleton's E end sites."""
    if not skeleton.end_sites:
        return np.zeros((global_positions.shape[0], 0, 3))
    idx = np.array([j for j, _ in skeleton.end_sites])
    off = np.array([o for _, o in skeleton.end_sites])  # (E, 3)
    return global_positions[:, idx] + np.einsum("feab,eb->fea", global_rotations[:, idx], off)

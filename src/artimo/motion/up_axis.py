"""The up axis of a BVH file: telling it from the figure (the head above the feet), and the change
between a Z-up file and artimo's Y up.

A Z-up file is taken to be artimo's Y-up motion seen through the rotation ``C = Z_UP_TO_Y_UP.T``
(+90 degrees about X), as Blender writes it: Blender's BVH importer turns Y up into Z up and bakes that
into the armature, so its exporter writes every offset, end site and position channel as ``C @ v`` and
every local rotation as ``C R C^T``. :func:`z_up_to_y_up` undoes exactly that, so such a file reads back
to the original skeleton and local rotations (not only the same world positions).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Literal

import numpy as np

from artimo.motion.profiles import SkeletonProfile

__all__ = ["Z_UP_QUAT", "Z_UP_TO_Y_UP", "detect_up_axis", "head_and_feet", "y_up_to_z_up", "z_up_to_y_up"]

Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""Rotation (-90 degrees about X) taking a Z-up file frame to artimo's Y-up frame."""
Z_UP_QUAT = np.array([math.sqrt(0.5), -math.sqrt(0.5), 0.0, 0.0])
"""The quaternion of :data:`Z_UP_TO_Y_UP`."""

_CLEAR = 0.8  # the head-above-feet direction is "along" an axis when that component is >= 0.8 of it
_HEAD_RE = re.compile(r"head", re.IGNORECASE)
_FOOT_RE = re.compile(r"foot|ankle|toe", re.IGNORECASE)


def head_and_feet(names: Sequence[str], profile: SkeletonProfile | None) -> tuple[int, list[int]] | None:
    """The head joint and the foot joints: the profile's head and contact joints, else the first joint
    named like a head and those named like a foot, ankle or toe; None when there are none."""
    index = {n: i for i, n in enumerate(names)}
    if profile is not None:
        return index[profile.head], [index[n] for n in profile.contact_joints]
    head = next((i for i, n in enumerate(names) if _HEAD_RE.search(n)), None)
    feet = [i for i, n in enumerate(names) if _FOOT_RE.search(n)]
    return None if head is None or not feet else (head, feet)


def _up_of(head: tuple[float, ...], feet: list[tuple[float, ...]]) -> Literal["y", "z"] | None:
    """``"y"`` or ``"z"`` when the ``head`` (x, y, z) stands clearly above the mean of the K ``feet``
    along +Y or +Z; None when the figure lies down, stands along X or upside down, or has no height."""
    k_feet = len(feet)
    v = [head[a] - sum(f[a] for f in feet) / k_feet for a in range(3)]
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if not (math.isfinite(n) and n > 0.0):
        return None
    mags = [abs(c) for c in v]
    k = mags.index(max(mags))
    if k == 0 or v[k] < _CLEAR * n:
        return None
    return "y" if k == 1 else "z"


def _chains(parents: Sequence[int], joints: list[int]) -> list[int]:
    """``joints`` and all their ancestors, parents first."""
    need: set[int] = set()
    for j in joints:
        while j >= 0 and j not in need:
            need.add(j)
            j = parents[j]
    return sorted(need)


def _positions(
    parents: Sequence[int], chain: list[int], rotations: np.ndarray | None, translations: np.ndarray
) -> dict[int, tuple[float, ...]]:
    """Global positions of the ``chain`` joints (parents first) for local quaternions ``(J, 4)``
    (None: the rest pose) and translations ``(J, 3)``. A dozen joints: plain floats (numpy's per-call
    cost is ~20x the arithmetic here), global rotations kept as unnormalized quaternion products."""
    ts = translations[chain].tolist()
    qs = None if rotations is None else rotations[chain].tolist()
    glob: dict[int, tuple[float, float, float, float]] = {}
    pos: dict[int, tuple[float, ...]] = {}
    for n, j in enumerate(chain):
        p = parents[j]
        t = ts[n]
        if p < 0:
            pos[j] = tuple(t)
        elif qs is None:
            pp = pos[p]
            pos[j] = (pp[0] + t[0], pp[1] + t[1], pp[2] + t[2])
        else:
            w, x, y, z = glob[p]
            pp = pos[p]
            # v' = v + w c + u x c (c = 2 u x v) over the squared norm: the rotation of t by q
            s = 1.0 / (w * w + x * x + y * y + z * z)
            cx, cy, cz = 2.0 * (y * t[2] - z * t[1]), 2.0 * (z * t[0] - x * t[2]), 2.0 * (x * t[1] - y * t[0])
            pos[j] = (
                pp[0] + t[0] + s * (w * cx + y * cz - z * cy),
                pp[1] + t[1] + s * (w * cy + z * cx - x * cz),
                pp[2] + t[2] + s * (w * cz + x * cy - y * cx),
            )
        if qs is not None:
            b = qs[n]
            if p < 0:
                glob[j] = (b[0], b[1], b[2], b[3])
            else:
                w, x, y, z = glob[p]
                glob[j] = (
                    w * b[0] - x * b[1] - y * b[2] - z * b[3],
                    w * b[1] + x * b[0] + y * b[3] - z * b[2],
                    w * b[2] - x * b[3] + y * b[0] + z * b[1],
                    w * b[3] + x * b[2] - y * b[1] + z * b[0],
                )
    return pos


def detect_up_axis(
    names: Sequence[str],
    parents: Sequence[int],
    offsets: np.ndarray,
    rotations: np.ndarray,
    translations: np.ndarray,
    profile: SkeletonProfile | None,
) -> tuple[Literal["y", "z"], str]:
    """The file's up axis, told by the head standing above the feet.

    The rest pose decides when the head stands clearly above the feet in it (a T pose); otherwise
    (a rig whose bones lie along X at rest, as Bandai's do) the first frame decides; when neither
    tells, Y.

    Args:
        names, parents: ``(J,)`` the joints.
        offsets: ``(J, 3)`` rest offsets, file units.
        rotations: ``(J, 4)`` the first frame's local quaternions (file frame).
        translations: ``(J, 3)`` the first frame's local translations, file units.
        profile: the skeleton's profile (its head and contact joints), or None (joints found by name).

    Returns:
        ``(axis, evidence)``: ``"y"`` or ``"z"``, and what told it (``"rest pose"``, ``"first frame"``,
        or why neither did).
    """
    joints = head_and_feet(names, profile)
    if joints is None:
        return "y", "no head and foot joints to tell it by"
    head, feet = joints
    chain = _chains(parents, [head, *feet])
    for frame, evidence in ((None, "rest pose"), (rotations, "first frame")):
        pos = _positions(parents, chain, frame, np.asarray(offsets if frame is None else translations))
        up = _up_of(pos[head], [pos[f] for f in feet])
        if up is not None:
            return up, evidence
    return "y", "the head is not clearly above the feet along Y or Z"


def _turn(v: np.ndarray, inverse: bool) -> np.ndarray:
    """Vectors ``(..., 3)`` turned by :data:`Z_UP_TO_Y_UP` (``inverse``: by its transpose). The matrix
    only permutes and negates components, so this is exact (and -0.0 comes out as 0.0)."""
    v = np.asarray(v, dtype=np.float64)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out = np.stack([x, -z, y] if inverse else [x, z, -y], axis=-1)
    return out + 0.0


def z_up_to_y_up(
    rotations: np.ndarray, translations: np.ndarray, offsets: np.ndarray, end_offsets: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A Z-up motion in artimo's Y up: every local rotation ``(F, J, 4)`` conjugated by
    :data:`Z_UP_TO_Y_UP` (``M R M^T``: the quaternion's vector part turned by ``M``) and every
    translation ``(F, J, 3)``, offset ``(J, 3)`` and end site offset ``(E, 3)`` turned by it, exactly.
    World positions turn by ``M``; new arrays are returned."""
    q = np.concatenate([rotations[..., :1] + 0.0, _turn(rotations[..., 1:], False)], axis=-1)
    return q, _turn(translations, False), _turn(offsets, False), _turn(end_offsets, False)


def y_up_to_z_up(
    rotations: np.ndarray, translations: np.ndarray, offsets: np.ndarray, end_offsets: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The inverse of :func:`z_up_to_y_up` (the change Blender applies on import): Y up to Z up."""
    q = np.concatenate([rotations[..., :1] + 0.0, _turn(rotations[..., 1:], True)], axis=-1)
    return q, _turn(translations, True), _turn(offsets, True), _turn(end_offsets, True)

"""How the humanoid builder reads a skeleton: which joint carries the free joint, each joint's rotation
axes in channel order, the rest or stand pose in world coordinates, and whether the skeleton is usable.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from artimo.errors import SimulationError

__all__ = ["AXES", "check_skeleton", "global_rest", "rigid_indices", "rotation_order", "still_joints", "structure"]

_ZERO_OFFSET = 1e-6  # m: a joint this close to its parent sits at its parent's position

#: The hinge axis of each rotation channel letter, in the joint's frame.
AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def rotation_order(channels: Sequence[str], name: str, is_root: bool = False) -> str:
    """The rotation axes of a joint's channels in their order, e.g. ``"ZXY"`` (0 or 3 of them; the root
    may have any number). Raises :class:`SimulationError` naming the joint otherwise."""
    order = ""
    for ch in channels:
        if ch.endswith("rotation"):
            axis = ch[0].upper()
            if axis not in AXES:
                raise SimulationError(f"joint {name!r}: unknown rotation channel {ch!r}")
            order += axis
    if len(set(order)) != len(order):
        raise SimulationError(f"joint {name!r}: repeated rotation axes in channels {tuple(channels)}")
    if len(order) not in (0, 3) and not is_root:
        raise SimulationError(
            f"joint {name!r}: has {len(order)} rotation channels {tuple(channels)}; the humanoid maps "
            "BVH Euler angles one to one and needs 0 or 3 rotation channels per joint"
        )
    return order


def structure(skeleton, root: str | None = None) -> int:
    """Index of the joint that carries the free joint.

    ``root`` by name if given; otherwise the skeleton root, descending past a zero-offset joint with
    a single child that has position channels (the Bandai ``joint_Root`` above ``Hips``).
    """
    names = list(skeleton.names)
    if root is not None:
        if root not in names:
            raise SimulationError(f"root joint {root!r} is not in the skeleton; joints: {names}")
        return names.index(root)
    r = 0
    while True:
        kids = [j for j, p in enumerate(skeleton.parents) if p == r]
        if len(kids) == 1 and np.allclose(skeleton.offsets[r], 0.0) and any(
            c.endswith("position") for c in skeleton.channels[kids[0]]
        ):
            r = kids[0]
            continue
        return r


def check_skeleton(skeleton) -> None:
    """Raise :class:`SimulationError` with what was expected if the builder cannot use ``skeleton``
    (fewer than 4 joints, repeated names, bad offsets or parents, offsets not in metres)."""
    J = len(skeleton.names)
    if J < 4:
        raise SimulationError(f"skeleton has {J} joints; the humanoid builder needs a root, two legs and a body")
    if len(set(skeleton.names)) != J:
        dup = sorted({n for n in skeleton.names if list(skeleton.names).count(n) > 1})
        raise SimulationError(f"skeleton joint names must be unique, repeated: {dup}")
    off = np.asarray(skeleton.offsets, dtype=float)
    if off.shape != (J, 3) or not np.all(np.isfinite(off)):
        raise SimulationError(f"skeleton offsets must be finite with shape ({J}, 3), got {off.shape}")
    for j, p in enumerate(skeleton.parents):
        if j == 0 and p != -1 or j > 0 and not 0 <= p < j:
            raise SimulationError(f"joint {skeleton.names[j]!r}: parent index {p} must precede it (file order)")
    bone = np.linalg.norm(off[1:], axis=1)
    if np.max(bone, initial=0.0) > 5.0:
        raise SimulationError(
            f"skeleton offsets look like they are not in metres (longest bone {bone.max():.1f}); "
            "read the BVH with the right scale"
        )


def global_rest(skeleton, stand_pose) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations (J, 3, 3) and positions (J, 3), y-up, of the stand pose or the rest pose."""
    J = len(skeleton.names)
    if stand_pose is not None:
        R, p = stand_pose
        return np.asarray(R, float).reshape(J, 3, 3), np.asarray(p, float).reshape(J, 3)
    R = np.tile(np.eye(3), (J, 1, 1))
    p = np.zeros((J, 3))
    for j, par in enumerate(skeleton.parents):
        if par >= 0:
            p[j] = p[par] + np.asarray(skeleton.offsets[j])
    return R, p


def still_joints(skeleton, rotations: np.ndarray, tolerance: float = 1e-3, root: str | None = None
                 ) -> tuple[str, ...]:
    """The joints below the free joint's (:func:`structure`) that sit at their parent's position (zero
    offset) and whose local rotation never leaves its first frame's by more than ``tolerance`` rad over a
    clip's ``rotations`` (F, J, 4) unit quaternions (w, x, y, z).

    A rig can carry rotation channels on joints it never turns: the CMU database's skeleton gives its hip
    bones (``LHipJoint``, ``RHipJoint``) no degree of freedom, and its 3ds Max BVH release leaves the
    zero-offset collars and hands at constant angles. Built with hinges, each such joint is three more PD
    springs about the same point as its parent's, between bodies the capture holds rigid
    (``docs/tuning.md#cmu-rigid-joints``). A joint with a bone of its own is kept whatever the clip does
    with it (a clip that stands still is still a body with joints).

    Raises:
        SimulationError: rotations not of shape (F >= 1, J, 4) for the skeleton's J joints.
    """
    q = np.asarray(rotations, dtype=float)
    J = len(skeleton.names)
    if q.ndim != 3 or q.shape[1:] != (J, 4) or q.shape[0] == 0:
        raise SimulationError(f"still_joints: expected rotations of shape (F >= 1, {J}, 4), got {q.shape}")
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    angle = 2.0 * np.arccos(np.clip(np.abs(np.sum(q * q[:1], axis=-1)).min(axis=0), 0.0, 1.0))  # (J,)
    zero = np.linalg.norm(np.asarray(skeleton.offsets, dtype=float), axis=1) < _ZERO_OFFSET
    r = structure(skeleton, root)
    below = np.zeros(J, bool)
    for j, p in enumerate(skeleton.parents):
        below[j] = p >= 0 and (p == r or below[p])
    return tuple(skeleton.names[j] for j in range(J) if below[j] and zero[j] and angle[j] <= tolerance)


def rigid_indices(names: Sequence[str], root: int, rigid: Sequence[str]) -> frozenset[int]:
    """Indices in ``names`` of the ``rigid`` joints.

    Raises:
        SimulationError: a name not in the skeleton, or the root (it carries the free joint).
    """
    names = list(names)
    bad = [n for n in rigid if n not in names]
    if bad:
        raise SimulationError(f"rigid joints {bad} are not in the skeleton; joints: {names}")
    if names[root] in rigid:
        raise SimulationError(f"the root joint {names[root]!r} carries the free joint and cannot be rigid")
    return frozenset(names.index(n) for n in rigid)

"""Synthetic takes for the feature and prepare tests: a Bandai-named skeleton whose root walks a known path."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from artimo.motion import Motion, Skeleton, write_bvh
from artimo.motion.rotations import quat_from_axis_angle

CH6 = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")

# name, parent, offset (m); the character faces +Z in the rest pose, its left side at +X
_JOINTS = [
    ("joint_Root", -1, (0.0, 0.0, 0.0)),
    ("Hips", 0, (0.0, 0.9, 0.0)),
    ("Spine", 1, (0.0, 0.1, 0.0)),
    ("Chest", 2, (0.0, 0.15, 0.0)),
    ("Neck", 3, (0.0, 0.15, 0.0)),
    ("Head", 4, (0.0, 0.1, 0.0)),
    ("Shoulder_L", 3, (0.08, 0.12, 0.0)),
    ("UpperArm_L", 6, (0.1, 0.0, 0.0)),
    ("LowerArm_L", 7, (0.0, -0.25, 0.0)),
    ("Hand_L", 8, (0.0, -0.25, 0.0)),
    ("Shoulder_R", 3, (-0.08, 0.12, 0.0)),
    ("UpperArm_R", 10, (-0.1, 0.0, 0.0)),
    ("LowerArm_R", 11, (0.0, -0.25, 0.0)),
    ("Hand_R", 12, (0.0, -0.25, 0.0)),
    ("UpperLeg_L", 1, (0.1, -0.05, 0.0)),
    ("LowerLeg_L", 14, (0.0, -0.4, 0.0)),
    ("Foot_L", 15, (0.0, -0.4, 0.0)),
    ("Toes_L", 16, (0.0, -0.05, 0.12)),
    ("UpperLeg_R", 1, (-0.1, -0.05, 0.0)),
    ("LowerLeg_R", 18, (0.0, -0.4, 0.0)),
    ("Foot_R", 19, (0.0, -0.4, 0.0)),
    ("Toes_R", 20, (0.0, -0.05, 0.12)),
]

FPS = 30.0
SPEED = 1.2  # m/s
RADIUS = 2.0  # m
STRAIGHT_S = 2.0


def skeleton() -> Skeleton:
    names = tuple(j[0] for j in _JOINTS)
    parents = tuple(j[1] for j in _JOINTS)
    offsets = np.array([j[2] for j in _JOINTS])
    ends = ((5, (0.0, 0.1, 0.0)), (9, (0.0, -0.1, 0.0)), (13, (0.0, -0.1, 0.0)), (17, (0.0, 0.0, 0.05)),
            (21, (0.0, 0.0, 0.05)))
    return Skeleton(names, parents, offsets, tuple(CH6 for _ in names), ends)


def path(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The root's known path: +Z at SPEED for STRAIGHT_S, then a left-hand circle of RADIUS at SPEED.

    Returns ground positions ``(F, 3)`` and yaw ``(F,)`` (facing = direction of travel).
    """
    t = np.asarray(t, dtype=np.float64)
    p = np.zeros(t.shape + (3,))
    yaw = np.zeros(t.shape)
    s = t <= STRAIGHT_S
    p[s, 2] = SPEED * t[s]
    w = SPEED / RADIUS  # rad/s, turning left (toward +X when facing +Z)
    a = w * (t[~s] - STRAIGHT_S)
    z0 = SPEED * STRAIGHT_S
    p[~s, 0] = RADIUS * (1 - np.cos(a))
    p[~s, 2] = z0 + RADIUS * np.sin(a)
    yaw[~s] = a
    return p, yaw


def walking_motion(seconds: float = 6.0, gait_hz: float = 1.0, swing_deg: float = 25.0, phase: float = 0.0) -> Motion:
    """A take whose root follows :func:`path` and whose legs swing at ``gait_hz`` (opposite phase)."""
    sk = skeleton()
    f = round(seconds * FPS)
    t = np.arange(f) / FPS
    p, yaw = path(t)
    j = sk.num_joints
    rot = np.zeros((f, j, 4))
    rot[..., 0] = 1.0
    trans = np.broadcast_to(sk.offsets, (f, j, 3)).copy()
    trans[:, 1] = p + np.array([0.0, 0.9, 0.0])
    rot[:, 1] = quat_from_axis_angle(np.stack([np.zeros(f), yaw, np.zeros(f)], axis=1))
    ang = np.deg2rad(swing_deg) * np.sin(2 * np.pi * (gait_hz * t + phase))
    for name, sign in (("UpperLeg_L", 1.0), ("UpperLeg_R", -1.0)):
        aa = np.stack([sign * ang, np.zeros(f), np.zeros(f)], axis=1)
        rot[:, sk.index(name)] = quat_from_axis_angle(aa)
    return Motion(sk, rot, trans, FPS, scale=0.01)


def write_take(path_: Path, **kwargs) -> Path:
    """Write :func:`walking_motion` as a BVH file (centimetres)."""
    return write_bvh(path_, walking_motion(**kwargs))

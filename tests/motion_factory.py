"""Small synthetic skeletons, motions and BVH text for tests (no real data needed).

- :func:`bandai_skeleton`: the Bandai joint names and hierarchy, 6 channels ``ZXY`` on every joint,
  bones along local X like the real rig, exactly left/right symmetric (metres).
- :func:`cmu_skeleton`: the CMU 3ds Max release's names and layout (the shared take's), 6 channels on the
  root and 3 ``ZYX`` elsewhere, T-pose offsets; :func:`cmu_mb_skeleton`: the MotionBuilder release's.
- :func:`random_motion`: smooth random local rotations and a walking root on any skeleton.
- :func:`bvh_text`: BVH text of a motion; :data:`TINY_BVH`: a hand-written 3-joint file.
"""

from __future__ import annotations

import numpy as np

from artimo.motion import Motion, Skeleton, detect_profile, format_bvh
from artimo.motion.rotations import quat_from_euler

__all__ = [
    "BANDAI_NAMES",
    "TINY_BVH",
    "bandai_skeleton",
    "bvh_text",
    "cmu_mb_skeleton",
    "cmu_skeleton",
    "random_motion",
    "style100_skeleton",
]

P6 = ("Xposition", "Yposition", "Zposition")
ZXY = ("Zrotation", "Xrotation", "Yrotation")
ZYX = ("Zrotation", "Yrotation", "Xrotation")

BANDAI_NAMES = (
    "joint_Root",
    "Hips",
    "Spine",
    "Chest",
    "Neck",
    "Head",
    "Shoulder_L",
    "UpperArm_L",
    "LowerArm_L",
    "Hand_L",
    "Shoulder_R",
    "UpperArm_R",
    "LowerArm_R",
    "Hand_R",
    "UpperLeg_L",
    "LowerLeg_L",
    "Foot_L",
    "Toes_L",
    "UpperLeg_R",
    "LowerLeg_R",
    "Foot_R",
    "Toes_R",
)


def bandai_skeleton(position_channels: bool = True) -> Skeleton:
    """A Bandai-like skeleton (metres): 22 joints, bones along local +X (left) / -X (right)."""
    cm = {
        "joint_Root": (None, (0, 0, 0)),
        "Hips": ("joint_Root", (0, 90, 0)),
        "Spine": ("Hips", (15.7, 0, 0)),
        "Chest": ("Spine", (9.0, -0.4, 0)),
        "Neck": ("Chest", (16.4, 0, 0)),
        "Head": ("Neck", (6.5, 0, 0)),
        "Shoulder_L": ("Chest", (13.0, -0.24, 5.0)),
        "UpperArm_L": ("Shoulder_L", (5.35, 0, 0)),
        "LowerArm_L": ("UpperArm_L", (24.3, 0, 0)),
        "Hand_L": ("LowerArm_L", (22.3, 0, 0)),
        "Shoulder_R": ("Chest", (13.0, -0.24, -5.0)),
        "UpperArm_R": ("Shoulder_R", (-5.35, 0, 0)),
        "LowerArm_R": ("UpperArm_R", (-24.3, 0, 0)),
        "Hand_R": ("LowerArm_R", (-22.3, 0, 0)),
        "UpperLeg_L": ("Hips", (-2.2, -6.5, 0)),
        "LowerLeg_L": ("UpperLeg_L", (39.1, 0, 0)),
        "Foot_L": ("LowerLeg_L", (41.0, 0, 0)),
        "Toes_L": ("Foot_L", (11.75, 0, 0)),
        "UpperLeg_R": ("Hips", (-2.2, 6.5, 0)),
        "LowerLeg_R": ("UpperLeg_R", (-39.1, 0, 0)),
        "Foot_R": ("LowerLeg_R", (-41.0, 0, 0)),
        "Toes_R": ("Foot_R", (-11.75, 0, 0)),
    }
    names = BANDAI_NAMES
    parents = tuple(-1 if cm[n][0] is None else names.index(cm[n][0]) for n in names)
    offsets = np.array([cm[n][1] for n in names], dtype=float) * 0.01
    chans = (P6 + ZXY) if position_channels else ZXY
    channels = tuple(P6 + ZXY if i == 0 else chans for i in range(len(names)))
    ends = tuple((names.index(n), (0.0, 0.0, 0.0)) for n in ("Head", "Hand_L", "Hand_R", "Toes_L", "Toes_R"))
    return Skeleton(names, parents, offsets, channels, ends)


def cmu_skeleton() -> Skeleton:
    """A CMU skeleton in cgspeed's 3ds Max friendly layout (metres, T-pose, exactly symmetric): the 31
    joints of ``../shared/data/cmu/131_02.bvh`` (zero-offset hip joints, lower back, lower neck and
    hands; fingers, thumbs), the take's bone lengths; root 6 channels, others 3 ``ZYX``."""
    spec = [("Hips", None, (0, 0.95, 0))]
    for side, sx, short in (("Left", 1.0, "L"), ("Right", -1.0, "R")):
        spec += [
            (f"{short}HipJoint", "Hips", (0, 0, 0)),
            (f"{side}Hip", f"{short}HipJoint", (sx * 0.07, -0.093, 0.04)),
            (f"{side}Knee", f"{side}Hip", (0, -0.41, 0)),
            (f"{side}Ankle", f"{side}Knee", (0, -0.39, 0)),
            (f"{side}Toe", f"{side}Ankle", (0, -0.023, 0.125)),
        ]
    spec += [
        ("lowerback", "Hips", (0, 0, 0)),
        ("Chest", "lowerback", (0, 0.112, 0)),
        ("Chest2", "Chest", (0, 0.112, 0)),
        ("lowerneck", "Chest2", (0, 0, 0)),
        ("Neck", "lowerneck", (0, 0.091, 0.006)),
        ("Head", "Neck", (0, 0.091, 0)),
    ]
    for side, sx, short in (("Left", 1.0, "l"), ("Right", -1.0, "r")):
        spec += [
            (f"{side}Collar", "Chest2", (0, 0, 0)),
            (f"{side}Shoulder", f"{side}Collar", (sx * 0.172, 0.083, 0)),
            (f"{side}Elbow", f"{side}Shoulder", (sx * 0.24, 0, 0)),
            (f"{side}Wrist", f"{side}Elbow", (sx * 0.185, 0, 0)),
            (f"{short}hand", f"{side}Wrist", (0, 0, 0)),
            (f"{short.upper()}Fingers", f"{short}hand", (sx * 0.037, 0, 0)),
            (f"{short.upper()}Thumb", f"{side}Wrist", (0, 0, 0)),
        ]
    names = tuple(s[0] for s in spec)
    parents = tuple(-1 if s[1] is None else names.index(s[1]) for s in spec)
    offsets = np.array([s[2] for s in spec], dtype=float)
    channels = tuple(P6 + ZYX if i == 0 else ZYX for i in range(len(names)))
    ends = (
        (names.index("Head"), (0.0, 0.092, 0.0)),
        (names.index("LFingers"), (0.03, 0.0, 0.0)),
        (names.index("RFingers"), (-0.03, 0.0, 0.0)),
        (names.index("LThumb"), (0.03, 0.0, 0.03)),
        (names.index("RThumb"), (-0.03, 0.0, 0.03)),
        (names.index("LeftToe"), (0.0, 0.0, 0.064)),
        (names.index("RightToe"), (0.0, 0.0, 0.064)),
    )
    return Skeleton(names, parents, offsets, channels, tuple(sorted(ends)))


def cmu_mb_skeleton() -> Skeleton:
    """A CMU skeleton in cgspeed's MotionBuilder friendly layout (metres, T-pose, exactly symmetric): the
    31 joints (zero-offset hip joints, fingers, thumbs); root 6 channels, others 3 ``ZYX``."""
    spec = [("Hips", None, (0, 0.95, 0))]
    for side, sx, short in (("Left", 1.0, "L"), ("Right", -1.0, "R")):
        spec += [
            (f"{short}HipJoint", "Hips", (0, 0, 0)),
            (f"{side}UpLeg", f"{short}HipJoint", (sx * 0.1, -0.09, 0.04)),
            (f"{side}Leg", f"{side}UpLeg", (sx * 0.13, -0.37, 0)),
            (f"{side}Foot", f"{side}Leg", (0, -0.40, 0)),
            (f"{side}ToeBase", f"{side}Foot", (0, -0.05, 0.12)),
        ]
    spec += [
        ("LowerBack", "Hips", (0, 0.1, 0)),
        ("Spine", "LowerBack", (0, 0.12, 0)),
        ("Spine1", "Spine", (0, 0.12, 0)),
        ("Neck", "Spine1", (0, 0.1, 0)),
        ("Neck1", "Neck", (0, 0.05, 0)),
        ("Head", "Neck1", (0, 0.08, 0)),
    ]
    for side, sx, short in (("Left", 1.0, "L"), ("Right", -1.0, "R")):
        spec += [
            (f"{side}Shoulder", "Spine1", (sx * 0.04, 0.08, 0)),
            (f"{side}Arm", f"{side}Shoulder", (sx * 0.15, 0, 0)),
            (f"{side}ForeArm", f"{side}Arm", (sx * 0.28, 0, 0)),
            (f"{side}Hand", f"{side}ForeArm", (sx * 0.25, 0, 0)),
            (f"{side}FingerBase", f"{side}Hand", (sx * 0.04, 0, 0)),
            (f"{side}HandIndex1", f"{side}FingerBase", (sx * 0.03, 0, 0)),
            (f"{short}Thumb", f"{side}Hand", (sx * 0.02, 0, 0.02)),
        ]
    names = tuple(s[0] for s in spec)
    parents = tuple(-1 if s[1] is None else names.index(s[1]) for s in spec)
    offsets = np.array([s[2] for s in spec], dtype=float)
    channels = tuple(P6 + ZYX if i == 0 else ZYX for i in range(len(names)))
    ends = (
        (names.index("Head"), (0.0, 0.1, 0.0)),
        (names.index("LeftHandIndex1"), (0.02, 0.0, 0.0)),
        (names.index("RightHandIndex1"), (-0.02, 0.0, 0.0)),
        (names.index("LThumb"), (0.02, 0.0, 0.0)),
        (names.index("RThumb"), (-0.02, 0.0, 0.0)),
        (names.index("LeftToeBase"), (0.0, 0.0, 0.05)),
        (names.index("RightToeBase"), (0.0, 0.0, 0.05)),
    )
    return Skeleton(names, parents, offsets, channels, ends)


def style100_skeleton() -> Skeleton:
    """A 100STYLE-like (Xsens, 23 joints) skeleton in metres: root 6 channels, all rotations ``YXZ``."""
    spec = [
        ("Hips", None, (0, 0.92, 0)),
        ("Chest", "Hips", (0, 0.098, -0.011)),
        ("Chest2", "Chest", (0, 0.109, 0)),
        ("Chest3", "Chest2", (0, 0.099, 0)),
        ("Chest4", "Chest3", (0, 0.099, 0)),
        ("Neck", "Chest4", (0, 0.139, 0)),
        ("Head", "Neck", (0, 0.092, 0)),
    ]
    for side, sx in (("Right", -1.0), ("Left", 1.0)):
        spec += [
            (f"{side}Collar", "Chest4", (sx * 0.03, 0.078, 0)),
            (f"{side}Shoulder", f"{side}Collar", (sx * 0.142, 0, 0)),
            (f"{side}Elbow", f"{side}Shoulder", (sx * 0.304, 0, 0)),
            (f"{side}Wrist", f"{side}Elbow", (sx * 0.248, 0, 0)),
        ]
    for side, sx in (("Right", -1.0), ("Left", 1.0)):
        spec += [
            (f"{side}Hip", "Hips", (sx * 0.081, 0, 0)),
            (f"{side}Knee", f"{side}Hip", (0, -0.419, 0)),
            (f"{side}Ankle", f"{side}Knee", (0, -0.409, 0)),
            (f"{side}Toe", f"{side}Ankle", (0, -0.071, 0.162)),
        ]
    names = tuple(s[0] for s in spec)
    parents = tuple(-1 if s[1] is None else names.index(s[1]) for s in spec)
    offsets = np.array([s[2] for s in spec], dtype=float)
    yxz = ("Yrotation", "Xrotation", "Zrotation")
    channels = tuple(P6 + yxz if i == 0 else yxz for i in range(len(names)))
    ends = tuple(
        (names.index(n), off)
        for n, off in (
            ("Head", (0, 0.17, 0)),
            ("RightWrist", (-0.185, 0, 0)),
            ("LeftWrist", (0.185, 0, 0)),
            ("RightToe", (0, -0.016, 0.068)),
            ("LeftToe", (0, -0.016, 0.068)),
        )
    )
    return Skeleton(names, parents, offsets, channels, ends)


def random_motion(
    skeleton: Skeleton,
    frames: int = 20,
    seed: int = 0,
    fps: float = 30.0,
    max_angle_deg: float = 60.0,
    scale: float | None = None,
) -> Motion:
    """Smooth random local rotations (within ``max_angle_deg`` per Euler angle) and a walking root.

    Joints with position channels get their offset plus small noise (and the root a path) so that
    the position channels carry information; joints without keep their offsets. ``scale`` (metres
    per file unit) defaults to the matching profile's unit scale (Bandai 0.01, CMU 0.056444).
    """
    if scale is None:
        scale = detect_profile(skeleton).unit_scale
    rng = np.random.default_rng(seed)
    j = skeleton.num_joints
    t = np.arange(frames) / fps
    phase = rng.uniform(0, 2 * np.pi, size=(1, j, 3))
    freq = rng.uniform(0.3, 2.0, size=(1, j, 3))
    amp = np.radians(rng.uniform(5, max_angle_deg, size=(1, j, 3)))
    angles = amp * np.sin(2 * np.pi * freq * t[:, None, None] + phase)  # (F, J, 3)
    rotations = np.empty((frames, j, 4))
    for i in range(j):
        order = skeleton.rotation_order(i) or "ZXY"
        rotations[:, i] = (
            quat_from_euler(angles[:, i, : len(order)], order)
            if skeleton.rotation_order(i)
            else np.array([1.0, 0, 0, 0])
        )
    translations = np.broadcast_to(skeleton.offsets, (frames, j, 3)).copy()
    for i in range(j):
        if skeleton.has_position(i) and i != 0:
            translations[:, i] += rng.normal(0, 0.002, size=(frames, 3))
    root = 0 if skeleton.has_position(0) and not skeleton.has_position(1) else 1
    if skeleton.has_position(root):
        translations[:, root, 0] += 1.2 * t
        translations[:, root, 2] += 0.3 * np.sin(t)
        translations[:, root, 1] += 0.02 * np.sin(4 * np.pi * t)
    return Motion(skeleton, rotations, translations, fps, scale, None)


def bvh_text(motion: Motion) -> str:
    """BVH text of ``motion`` in its recorded units."""
    return format_bvh(motion)


TINY_BVH = """HIERARCHY
ROOT Hips
{
\tOFFSET 0.0 90.0 0.0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0.0 10.0 0.0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0.0 20.0 0.0
\t\t}
\t}
\tJOINT Leg
\t{
\t\tOFFSET 10.0 -5.0 0.0
\t\tCHANNELS 3 Xrotation Yrotation Zrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0.0 -40.0 0.0
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: 0.0333333
0.0 90.0 0.0 10.0 20.0 30.0 5.0 -5.0 15.0 1.0 2.0 3.0
1.0 91.0 0.5 11.0 21.0 31.0 6.0 -6.0 16.0 4.0 5.0 6.0
2.0 92.0 1.0 12.0 22.0 32.0 7.0 -7.0 17.0 7.0 8.0 9.0
"""

"""Skeleton profiles: which joints are the hips, feet, hands, shoulders, head; symmetry; units.

A profile is data, not code: a new skeleton gets a new :class:`SkeletonProfile` value. Built-ins:
:data:`BANDAI` (Bandai-Namco Research Motion), :data:`STYLE100` (100STYLE, Xsens 23 joints), :data:`CMU`
(the cgspeed 3ds Max friendly BVH conversion of the CMU database) and :data:`CMU_MB` (its MotionBuilder
friendly conversion).

Detection (:func:`detect_profile`) goes by joint names and layout: a profile fits a skeleton that has
all its role, contact and ``signature`` joints, whose legs, arms and head hang where the roles say
(:meth:`SkeletonProfile.layout_problems`); of several that fit, the one naming most of the skeleton's
joints wins. CMU's 3ds Max release shares ``LeftHip``, ``LeftShoulder``, ``LeftWrist``... with 100STYLE;
its ``LHipJoint``, ``lowerback`` and ``lowerneck`` (and 100STYLE's ``Chest3``, ``Chest4``) tell them apart.
"""

from __future__ import annotations

from dataclasses import dataclass

from artimo.errors import ProfileError
from artimo.motion.skeleton import Skeleton

__all__ = [
    "BANDAI",
    "BUILTIN_PROFILES",
    "CMU",
    "CMU_MB",
    "STYLE100",
    "SkeletonProfile",
    "detect_profile",
    "get_profile",
    "profile_for_names",
]


@dataclass(frozen=True)
class SkeletonProfile:
    """Named roles of a skeleton's joints.

    Attributes:
        name: profile name (``"bandai"``, ``"100style"``, ``"cmu"``...).
        root: the hips joint (the character's root for features).
        left_hip, right_hip, left_shoulder, right_shoulder: joints used for the facing direction.
        left_hand, right_hand, head: end effectors.
        contact_joints: foot contact sensors, e.g. (left ankle, left toe, right ankle, right toe).
        symmetry: (left, right) joint name pairs; joints not listed map to themselves. A pair whose
            two joints are both absent is skipped (a variant of the rig without fingers still
            matches); one side without the other is a mismatch.
        unit_scale: metres per file unit (0.01 for centimetres).
        hinge_order: the Euler order of every three-axis joint in the rig's own files; the simulated
            humanoid builds those joints' hinges in it whatever order a file lists (artimo writes
            joints near gimbal lock in another, ``BVHConfig.rotation_order``), so a clip tracks the
            same from any written order. None: each joint's channel order.
        signature: joints that tell this layout from the other profiles' (required too, e.g. CMU's
            ``LHipJoint``), beyond the roles.
    """

    name: str
    root: str
    left_hip: str
    right_hip: str
    left_shoulder: str
    right_shoulder: str
    left_hand: str
    right_hand: str
    head: str
    contact_joints: tuple[str, ...]
    symmetry: tuple[tuple[str, str], ...]
    unit_scale: float = 1.0
    hinge_order: str | None = None
    signature: tuple[str, ...] = ()

    @property
    def required_joints(self) -> tuple[str, ...]:
        """The joints a skeleton must have: the roles, the contact sensors and the signature joints."""
        names = [
            self.root,
            self.left_hip,
            self.right_hip,
            self.left_shoulder,
            self.right_shoulder,
            self.left_hand,
            self.right_hand,
            self.head,
            *self.contact_joints,
            *self.signature,
        ]
        return tuple(dict.fromkeys(names))

    @property
    def named_joints(self) -> tuple[str, ...]:
        """Every joint the profile names: the required ones and both sides of the symmetry pairs."""
        return tuple(dict.fromkeys([*self.required_joints, *(n for pair in self.symmetry for n in pair)]))

    def layout_problems(self, skeleton: Skeleton) -> tuple[str, ...]:
        """How ``skeleton``'s hierarchy contradicts the roles (empty when it fits, or when joints are
        missing: :meth:`missing` says so): each hip, shoulder and head below the root, each hand below
        its shoulder, each contact joint below a hip (its ankle before its toe), the head below neither
        a hip nor a shoulder."""
        if self.missing(skeleton):
            return ()
        idx = {n: skeleton.index(n) for n in self.required_joints}

        def below(j: str, a: str) -> bool:
            p = skeleton.parents[idx[j]]
            while p >= 0:
                if p == idx[a]:
                    return True
                p = skeleton.parents[p]
            return False

        out = [f"{j} is not below {self.root}" for j in (self.left_hip, self.right_hip, self.left_shoulder,
                                                         self.right_shoulder, self.head) if not below(j, self.root)]
        out += [f"{h} is not below {s}" for h, s in ((self.left_hand, self.left_shoulder),
                                                     (self.right_hand, self.right_shoulder)) if not below(h, s)]
        out += [f"{c} is below neither hip" for c in self.contact_joints
                if not (below(c, self.left_hip) or below(c, self.right_hip))]
        out += [f"{self.head} is below {a}" for a in (self.left_hip, self.right_hip, self.left_shoulder,
                                                      self.right_shoulder) if below(self.head, a)]
        return tuple(out)

    def missing(self, skeleton: Skeleton | tuple[str, ...] | list[str]) -> tuple[str, ...]:
        """The profile's joints that ``skeleton`` (or a list of joint names) lacks: the required
        joints, and the missing side of every half-present symmetry pair. Empty when it matches."""
        have = set(skeleton.names if isinstance(skeleton, Skeleton) else skeleton)
        out = [n for n in self.required_joints if n not in have]
        for a, b in self.symmetry:
            if (a in have) != (b in have):
                out.append(b if a in have else a)
        return tuple(out)

    def matches(self, skeleton: Skeleton) -> bool:
        """Whether ``skeleton`` has every joint the profile requires, laid out as its roles say."""
        return not self.missing(skeleton) and not self.layout_problems(skeleton)

    def check(self, skeleton: Skeleton) -> None:
        """Raise :class:`ProfileError` (listing the missing joints and the joints found) on a mismatch."""
        missing = self.missing(skeleton)
        if missing:
            raise ProfileError(
                f"skeleton does not match profile {self.name!r}: missing joints {list(missing)}; "
                f"joints found ({skeleton.num_joints}): {', '.join(skeleton.names)}"
            )
        layout = self.layout_problems(skeleton)
        if layout:
            raise ProfileError(
                f"skeleton does not match profile {self.name!r}: {'; '.join(layout)}; "
                f"joints found ({skeleton.num_joints}): {', '.join(skeleton.names)}"
            )

    def symmetry_map(self, skeleton: Skeleton) -> tuple[int, ...]:
        """``(J,)`` index of each joint's mirror partner in ``skeleton`` (itself when unpaired)."""
        self.check(skeleton)
        perm = list(range(skeleton.num_joints))
        have = set(skeleton.names)
        for a, b in self.symmetry:
            if a not in have:
                continue  # both absent (check() refused one without the other)
            ia, ib = skeleton.index(a), skeleton.index(b)
            perm[ia], perm[ib] = ib, ia
        return tuple(perm)


def _pairs(stems: list[str], left: str, right: str) -> tuple[tuple[str, str], ...]:
    return tuple((left.format(s), right.format(s)) for s in stems)


BANDAI = SkeletonProfile(
    name="bandai",
    root="Hips",
    left_hip="UpperLeg_L",
    right_hip="UpperLeg_R",
    left_shoulder="UpperArm_L",
    right_shoulder="UpperArm_R",
    left_hand="Hand_L",
    right_hand="Hand_R",
    head="Head",
    contact_joints=("Foot_L", "Toes_L", "Foot_R", "Toes_R"),
    symmetry=_pairs(
        ["Shoulder", "UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot", "Toes"], "{}_L", "{}_R"
    ),
    unit_scale=0.01,
    hinge_order="ZXY",
)
"""Bandai-Namco Research Motion dataset 2 (centimetres, 6 channels ZXY on every joint)."""

STYLE100 = SkeletonProfile(
    name="100style",
    root="Hips",
    left_hip="LeftHip",
    right_hip="RightHip",
    left_shoulder="LeftShoulder",
    right_shoulder="RightShoulder",
    left_hand="LeftWrist",
    right_hand="RightWrist",
    head="Head",
    contact_joints=("LeftAnkle", "LeftToe", "RightAnkle", "RightToe"),
    symmetry=_pairs(
        ["Collar", "Shoulder", "Elbow", "Wrist", "Hip", "Knee", "Ankle", "Toe"], "Left{}", "Right{}"
    ),
    unit_scale=0.01,
    signature=("Chest", "Chest2", "Chest3", "Chest4"),
)
"""100STYLE (Mason et al. 2022): Xsens 23-joint skeleton, centimetres, 60 fps."""

CMU = SkeletonProfile(
    name="cmu",
    root="Hips",
    left_hip="LeftHip",
    right_hip="RightHip",
    left_shoulder="LeftShoulder",
    right_shoulder="RightShoulder",
    left_hand="LeftWrist",
    right_hand="RightWrist",
    head="Head",
    contact_joints=("LeftAnkle", "LeftToe", "RightAnkle", "RightToe"),
    symmetry=(("LHipJoint", "RHipJoint"), ("lhand", "rhand"), ("LFingers", "RFingers"), ("LThumb", "RThumb"))
    + _pairs(["Hip", "Knee", "Ankle", "Toe", "Collar", "Shoulder", "Elbow", "Wrist"], "Left{}", "Right{}"),
    unit_scale=0.056444,
    signature=("LHipJoint", "RHipJoint", "lowerback", "lowerneck"),
)
"""CMU motion capture database, cgspeed's 3ds Max friendly BVH conversion (31 joints, units of 1/0.45 inch =
5.644 cm, 120 fps; ``LHipJoint``/``RHipJoint``, ``lowerback``, ``lowerneck``, ``lhand``/``rhand`` sit at
their parents with zero offsets; legs and spine ``ZYX``, arms ``ZXY``, so each joint keeps its file's order).
The joint names overlap 100STYLE's: its signature joints tell them apart."""

CMU_MB = SkeletonProfile(
    name="cmu-mb",
    root="Hips",
    left_hip="LeftUpLeg",
    right_hip="RightUpLeg",
    left_shoulder="LeftArm",
    right_shoulder="RightArm",
    left_hand="LeftHand",
    right_hand="RightHand",
    head="Head",
    contact_joints=("LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase"),
    symmetry=(("LHipJoint", "RHipJoint"), ("LThumb", "RThumb"))
    + _pairs(
        ["UpLeg", "Leg", "Foot", "ToeBase", "Shoulder", "Arm", "ForeArm", "Hand", "FingerBase", "HandIndex1"],
        "Left{}",
        "Right{}",
    ),
    unit_scale=0.056444,
    hinge_order="ZYX",
    signature=("LHipJoint", "RHipJoint"),
)
"""CMU database, cgspeed's MotionBuilder friendly BVH conversion (31 joints, same units and rate; every
joint ``ZYX``; ``LHipJoint``/``RHipJoint`` at the hips with zero offsets)."""

BUILTIN_PROFILES: tuple[SkeletonProfile, ...] = (BANDAI, STYLE100, CMU, CMU_MB)


def get_profile(name: str) -> SkeletonProfile:
    """The built-in profile called ``name`` (``"bandai"``, ``"100style"``, ``"cmu"``, ``"cmu-mb"``)."""
    for p in BUILTIN_PROFILES:
        if p.name == name.lower():
            return p
    raise ProfileError(f"unknown profile {name!r}; built-in profiles: {[p.name for p in BUILTIN_PROFILES]}")


def _fitting(have: set[str], profiles: tuple[SkeletonProfile, ...]) -> SkeletonProfile | None:
    """Of the ``profiles`` that miss none of the joint names ``have``, the one naming most of them
    (the first on a tie); None when none fits."""
    fits = [p for p in profiles if not p.missing(tuple(have))]
    return max(fits, key=lambda p: len(have.intersection(p.named_joints)), default=None)


def profile_for_names(
    names: tuple[str, ...] | list[str], profiles: tuple[SkeletonProfile, ...] = BUILTIN_PROFILES
) -> SkeletonProfile | None:
    """Of ``profiles`` whose joints are all among ``names``, the one naming most of ``names``; or None."""
    return _fitting(set(names), profiles)


def detect_profile(
    skeleton: Skeleton, profiles: tuple[SkeletonProfile, ...] = BUILTIN_PROFILES
) -> SkeletonProfile:
    """The profile of ``skeleton``: of ``profiles`` whose joints it has, laid out as their roles say
    (:meth:`SkeletonProfile.matches`), the one naming most of its joints (the first on a tie).

    Raises:
        ProfileError: none fits; the message lists what each profile misses (or how the layout
            differs) and every joint found.
    """
    best = _fitting(set(skeleton.names), tuple(p for p in profiles if p.matches(skeleton)))
    if best is not None:
        return best
    details = "; ".join(
        f"{p.name}: missing {list(p.missing(skeleton))[:6]}" if p.missing(skeleton)
        else f"{p.name}: {'; '.join(p.layout_problems(skeleton))}"
        for p in profiles
    )
    raise ProfileError(
        f"no skeleton profile matches ({details}); joints found ({skeleton.num_joints}): "
        f"{', '.join(skeleton.names)}"
    )

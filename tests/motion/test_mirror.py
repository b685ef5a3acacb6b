"""Left/right mirroring: positions reflect and swap, twice is the identity, real takes stay natural."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from artimo.errors import ProfileError
from artimo.motion import (
    BANDAI,
    CMU,
    MIRROR_X,
    Motion,
    Skeleton,
    SkeletonProfile,
    detect_profile,
    mirror_corrections,
    mirror_motion,
    mirror_positions,
    read_bvh,
)
from artimo.motion.rotations import matrix_from_quat, orthonormalize, quat_angle
from motion_factory import bandai_skeleton, cmu_skeleton, random_motion, style100_skeleton

SKELETONS = {
    "bandai": bandai_skeleton,
    "bandai-rot-only": lambda: bandai_skeleton(False),
    "cmu": cmu_skeleton,
    "100style": style100_skeleton,
}


def _assert_same(a: Motion, b: Motion, deg: float = 1e-7, metres: float = 1e-9) -> None:
    assert np.degrees(quat_angle(a.rotations, b.rotations)).max() < deg
    np.testing.assert_allclose(a.translations, b.translations, atol=metres, rtol=0)


@pytest.mark.parametrize("name", list(SKELETONS))
def test_mirror_reflects_positions_and_is_an_involution(name: str) -> None:
    sk = SKELETONS[name]()
    profile = detect_profile(sk)
    m = random_motion(sk, frames=15, seed=7, max_angle_deg=90)
    mm = mirror_motion(m, profile)
    expected = mirror_positions(m.positions(), sk, profile)
    np.testing.assert_allclose(mm.positions(), expected, atol=1e-9)
    # independent check of the reflection on one pair: the mirrored left hand is the right hand, x negated
    p = m.positions()
    left, right = sk.index(profile.left_hand), sk.index(profile.right_hand)
    np.testing.assert_allclose(mm.positions()[:, left], p[:, right] * [-1, 1, 1], atol=1e-9)
    _assert_same(mirror_motion(mm, profile), m)
    # joints without position channels keep their rest offsets, so the mirror is writable as BVH
    for j in range(sk.num_joints):
        if not sk.has_position(j):
            np.testing.assert_allclose(
                mm.translations[:, j], np.broadcast_to(sk.offsets[j], (15, 3)), atol=1e-12
            )


@pytest.mark.parametrize("name", list(SKELETONS))
def test_corrections_map_bones_and_pair_up(name: str) -> None:
    sk = SKELETONS[name]()
    profile = detect_profile(sk)
    s = profile.symmetry_map(sk)
    for ref in (None, random_motion(sk, frames=5, seed=1)):
        k = mirror_corrections(sk, profile, ref)
        np.testing.assert_allclose(
            k @ np.swapaxes(k, -1, -2), np.broadcast_to(np.eye(3), k.shape), atol=1e-12
        )
        np.testing.assert_allclose(np.linalg.det(k), 1.0, atol=1e-12)
        for j in range(sk.num_joints):
            np.testing.assert_allclose(k[s[j]], MIRROR_X @ k[j].T @ MIRROR_X, atol=1e-12)
            for c in sk.children(j):
                if j == 0 and sk.has_position(c):
                    continue
                np.testing.assert_allclose(k[j] @ sk.offsets[s[c]], MIRROR_X @ sk.offsets[c], atol=1e-12)


def test_default_corrections_follow_the_rig_convention() -> None:
    # CMU-like T-pose rig, frames world-aligned: left and right frames mirror as orientations, K = I
    sk = cmu_skeleton()
    np.testing.assert_allclose(
        mirror_corrections(sk, CMU), np.broadcast_to(np.eye(3), (sk.num_joints, 3, 3)), atol=1e-12
    )
    # Bandai-like rig, right bones the negated left ones: limb corrections are -M, equal local rotations
    sk = bandai_skeleton()
    k = mirror_corrections(sk, BANDAI)
    for name in ("Shoulder_L", "UpperArm_R", "Hand_L", "UpperLeg_L", "Toes_R"):
        np.testing.assert_allclose(k[sk.index(name)], -MIRROR_X, atol=1e-12)
    m = random_motion(sk, frames=4, seed=2)
    mm = mirror_motion(m, BANDAI, k)
    left, right = sk.index("LowerArm_L"), sk.index("LowerArm_R")
    assert np.degrees(quat_angle(mm.rotations[:, right], m.rotations[:, left])).max() < 1e-9


def test_asymmetric_skeleton_error_is_bounded_by_the_asymmetry() -> None:
    base = bandai_skeleton(False)
    rng = np.random.default_rng(3)
    offsets = (
        base.offsets
        + rng.normal(0, 1e-4, size=base.offsets.shape) * (np.arange(base.num_joints) > 1)[:, None]
    )
    sk = Skeleton(base.names, base.parents, offsets, base.channels, base.end_sites)
    m = random_motion(sk, frames=10, seed=4)
    mm = mirror_motion(m, BANDAI)
    err = np.abs(mm.positions() - mirror_positions(m.positions(), sk, BANDAI)).max()
    assert 1e-6 < err < 2e-3  # grows along chains of ~8 bones with 1e-4 m noise each
    _assert_same(mirror_motion(mm, BANDAI, mirror_corrections(sk, BANDAI, mm)), m, deg=1e-6)


def test_mirroring_a_symmetric_pose_gives_the_same_positions() -> None:
    sk = cmu_skeleton()  # T-pose rest frames: the zero pose is its own mirror image
    m = Motion(
        sk,
        np.tile([1.0, 0, 0, 0], (2, sk.num_joints, 1)),
        np.broadcast_to(sk.offsets, (2, sk.num_joints, 3)),
        30.0,
    )
    np.testing.assert_allclose(mirror_motion(m, CMU).positions(), m.positions(), atol=1e-12)


def test_profile_errors() -> None:
    sk = cmu_skeleton()
    with pytest.raises(ProfileError, match="joints found"):
        mirror_motion(random_motion(sk, frames=2), BANDAI)
    broken = SkeletonProfile(**{**CMU.__dict__, "name": "broken", "symmetry": (("LeftHip", "RightShoulder"),)})
    with pytest.raises(ProfileError, match="preserve the hierarchy"):
        mirror_corrections(sk, broken)


@pytest.mark.data
def test_real_takes_mirror_exactly_and_naturally(bandai_files: list[Path]) -> None:
    takes = [read_bvh(f) for f in bandai_files[::80]]
    sk = takes[0].skeleton
    k = mirror_corrections(sk, BANDAI, takes)
    mirrored = []
    for m in takes:
        mm = mirror_motion(m, BANDAI, k)
        np.testing.assert_allclose(mm.positions(), mirror_positions(m.positions(), sk, BANDAI), atol=1e-4)
        _assert_same(mirror_motion(mm, BANDAI, k), m, deg=1e-6)
        mirrored.append(mm)
    _assert_same(
        mirror_motion(mirror_motion(takes[0], BANDAI), BANDAI), takes[0], deg=1e-6
    )  # own corrections

    def mean_local(ms: list[Motion]) -> np.ndarray:
        r = np.concatenate([matrix_from_quat(m.rotations) for m in ms])
        return orthonormalize(r.mean(axis=0))

    # the Bandai rest frames are not mirror images: a naive twist choice leaves mirrored local rotations
    # ~180 degrees from anything the real data holds; the resolved twist keeps them within ~20 degrees
    a, b = mean_local(takes), mean_local(mirrored)
    gap = np.degrees(np.arccos(np.clip((np.einsum("jab,jab->j", a, b) - 1) / 2, -1, 1)))
    limbs = [
        sk.index(n) for n in ("Spine", "Neck", "Shoulder_L", "UpperArm_R", "Hand_L", "UpperLeg_R", "Foot_L")
    ]
    assert gap[limbs].max() < 30, dict(zip(sk.names, np.round(gap), strict=True))
    # the data-free default (rig conventions) agrees with the data-resolved twist on this rig
    np.testing.assert_allclose(mirror_corrections(sk, BANDAI), k, atol=1e-12)
    # whereas mirrored limbs with the twist turned by 180 degrees would be far from the real ones
    flipped = k.copy()
    for name in ("UpperArm_L", "UpperArm_R"):
        flipped[sk.index(name)] = flipped[sk.index(name)] @ np.diag([1.0, -1.0, -1.0])
    bad = mean_local([mirror_motion(m, BANDAI, flipped) for m in takes])
    bad_gap = np.degrees(np.arccos(np.clip((np.einsum("jab,jab->j", a, bad) - 1) / 2, -1, 1)))
    assert bad_gap[sk.index("UpperArm_R")] > 90

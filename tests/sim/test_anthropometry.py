"""The body from the profile's segments: de Leva's masses, centres of mass and inertias, the standing height."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from artimo.motion import BANDAI, CMU, CMU_MB, STYLE100, Skeleton, detect_profile, forward_kinematics, read_bvh
from artimo.motion.rotations import quat_from_euler
from artimo.sim.humanoid.anthropometry import DE_LEVA_FEMALE, DE_LEVA_MALE, SEGMENT_KINDS
from artimo.sim.humanoid.model import HumanoidConfig, build_humanoid
from artimo.sim.humanoid.segments import MIN_BODY_MASS
from motion_factory import bandai_skeleton, cmu_mb_skeleton, cmu_skeleton, style100_skeleton

PAIRED = {"upper_arm", "forearm", "hand", "thigh", "shank", "foot"}


def _bandai_standing() -> tuple[Skeleton, tuple[np.ndarray, np.ndarray]]:
    """The Bandai-like rig (left bones along local +X, right ones along -X) standing straight: the hips
    turned so +X is up, the left thigh turned 180 degrees so both legs point down; y-up global rotations
    and positions."""
    sk = bandai_skeleton()
    eul = np.zeros((1, sk.num_joints, 3))
    eul[0, sk.index("Hips"), 0] = 90.0  # ZXY order: Z first, +X -> +Y
    eul[0, sk.index("UpperLeg_L"), 0] = 180.0
    q = quat_from_euler(np.deg2rad(eul), "ZXY")
    R, p = forward_kinematics(sk, q, np.broadcast_to(sk.offsets, (1, sk.num_joints, 3)).copy())
    return sk, (R[0], p[0])


def _cases():
    sk, stand = _bandai_standing()
    return {"bandai": (sk, BANDAI, stand), "100style": (style100_skeleton(), STYLE100, None),
            "cmu": (cmu_skeleton(), CMU, None), "cmu-mb": (cmu_mb_skeleton(), CMU_MB, None)}


def test_the_table_is_de_levas() -> None:
    for table, total in ((DE_LEVA_MALE, 100.00), (DE_LEVA_FEMALE, 99.99)):
        raw = sum(table.rows[k].mass_pct * (2 if k in PAIRED else 1) for k in SEGMENT_KINDS)
        assert raw == pytest.approx(total, abs=1e-9)
        assert sum(table.mass_fraction(k) * (2 if k in PAIRED else 1) for k in SEGMENT_KINDS) == pytest.approx(1.0)
    assert DE_LEVA_MALE.rows["thigh"].mass_pct == 14.16 and DE_LEVA_FEMALE.rows["thigh"].mass_pct == 14.78
    assert DE_LEVA_MALE.length_fraction("head") == pytest.approx(242.9 / 1741.0)


@pytest.mark.parametrize("name", ["bandai", "100style", "cmu", "cmu-mb"])
@pytest.mark.parametrize("table", ["de_leva_male", "de_leva_female"])
def test_each_profile_gets_the_tables_mass_and_segment_shares(name: str, table: str) -> None:
    sk, profile, stand = _cases()[name]
    assert detect_profile(sk) is profile
    h = build_humanoid(sk, HumanoidConfig(total_mass=80.0, anthropometry=table), profile=profile, stand_pose=stand)
    t = DE_LEVA_MALE if table == "de_leva_male" else DE_LEVA_FEMALE
    masses = h.model.body_mass
    assert masses.sum() == pytest.approx(80.0, rel=1e-12) and h.mass == pytest.approx(80.0, rel=1e-12)
    assert sorted({s.kind for s in h.segments}) == sorted(SEGMENT_KINDS) and len(h.segments) == 14
    covered = sorted(j for s in h.segments for j in s.joints)
    assert covered == sorted(h.simulated.tolist())  # every body in exactly one segment
    for seg in h.segments:
        share = sum(masses[h.body_ids[j]] for j in seg.joints) / 80.0
        assert share == pytest.approx(t.mass_fraction(seg.kind), abs=1e-12), seg.name


@pytest.mark.parametrize("name", ["bandai", "100style", "cmu"])
def test_standing_height_from_the_rest_pose(name: str) -> None:
    sk, profile, stand = _cases()[name]
    h = build_humanoid(sk, profile=profile, stand_pose=stand)
    # independent: these rigs stand straight, so the height is the vertical extent from the lowest foot
    # joint to the head's End Site, or (no End Site) the head joint plus the table's head less its bone
    p = stand[1] if stand is not None else np.array(
        [np.sum([sk.offsets[k] for k in _chain(sk, j)], axis=0) for j in range(sk.num_joints)])
    feet = [sk.index(n) for n in profile.contact_joints]
    head = sk.index(profile.head)
    low = p[feet, 1].min()
    ends = [np.linalg.norm(o) for j, o in sk.end_sites if j == head]
    if ends and max(ends) > 0.02:
        expected = p[head, 1] + max(ends) - low
    else:
        f = 242.9 / 1741.0
        expected = (p[head, 1] - low - np.linalg.norm(sk.offsets[head])) / (1 - f)
    assert h.stature == pytest.approx(expected, abs=2e-3)
    assert 1.3 < h.stature < 1.9


def _chain(sk: Skeleton, j: int) -> list[int]:
    out = []
    while j >= 0:
        out.append(j)
        j = sk.parents[j]
    return out


def test_cmu_limbs_get_the_tables_centre_of_mass_and_inertia_and_the_fingers_none() -> None:
    sk = cmu_skeleton()
    h = build_humanoid(sk, profile=CMU)
    m = h.model
    hip, knee = h.body_ids[sk.index("LeftHip")], sk.index("LeftKnee")
    bone = sk.offsets[knee]
    L = np.linalg.norm(bone)
    np.testing.assert_allclose(m.body_ipos[hip], 0.4095 * bone, atol=1e-9)  # de Leva: 40.95 % from the hip
    mass = 70.0 * 0.1416
    assert m.body_mass[hip] == pytest.approx(mass)
    # principal moments: about the bone m (0.149 L)^2, across it m (0.329 L)^2
    np.testing.assert_allclose(sorted(m.body_inertia[hip]),
                               sorted([mass * (0.149 * L) ** 2, *[mass * (0.329 * L) ** 2] * 2]), rtol=1e-6)
    for n in ("LFingers", "LThumb", "lhand", "RFingers", "RThumb", "rhand"):
        assert m.body_mass[h.body_ids[sk.index(n)]] == pytest.approx(MIN_BODY_MASS)
    # the hand's CoM on the line of the forearm, 79 % of the table's hand length (of the stature) out
    wrist = h.body_ids[sk.index("LeftWrist")]
    d = m.body_ipos[wrist]
    assert np.linalg.norm(d) == pytest.approx(0.79 * 86.2 / 1741.0 * h.stature, rel=1e-9)
    fore = sk.offsets[sk.index("LeftWrist")]
    assert d @ fore > 0.99 * np.linalg.norm(d) * np.linalg.norm(fore)
    # the head's sphere on the head joint only; the leaves of the hands get the hand's radius
    head_geom = [g for g in range(m.ngeom) if m.geom_bodyid[g] == h.body_ids[sk.index("Head")]]
    finger_geom = [g for g in range(m.ngeom) if m.geom_bodyid[g] == h.body_ids[sk.index("LFingers")]]
    assert m.geom_size[head_geom[0], 0] == pytest.approx(0.11 * h.height / 1.7)
    assert m.geom_size[finger_geom[0], 0] == pytest.approx(0.04 * h.height / 1.7)
    # the leg is measured from the hip joint, not from the zero-length LHipJoint: 0.41 + 0.39 m
    assert h.height == pytest.approx(1.7 * 0.80 / 0.8)


def test_without_a_profile_or_table_the_geometry_sets_the_masses() -> None:
    sk = cmu_skeleton()
    plain = build_humanoid(sk, HumanoidConfig(anthropometry=None), profile=CMU)
    assert plain.segments == () and plain.model.body_mass.sum() == pytest.approx(70.0)
    fingers = plain.model.body_mass[plain.body_ids[sk.index("LFingers")]]
    assert fingers > 100 * MIN_BODY_MASS  # a sphere of its own


@pytest.mark.data
def test_the_shared_cmu_take_builds_by_its_profile(cmu_dir: Path) -> None:
    for f in (cmu_dir / "131_02.bvh", cmu_dir / "scaled_131_02.bvh"):
        m = read_bvh(f)
        assert detect_profile(m.skeleton) is CMU and m.skeleton.num_joints == 31
        R, p = m.global_transforms()
        h = build_humanoid(m.skeleton, profile=CMU, stand_pose=(R[0], p[0]))
        assert h.mass == pytest.approx(70.0)
        assert h.height == pytest.approx(1.70, abs=0.01)  # legs of 0.80 m (was 1.96 m with the pelvis bone)
        assert h.stature == pytest.approx(1.41, abs=0.01)
        hands = [s for s in h.segments if s.kind == "hand"]
        assert sum(h.model.body_mass[h.body_ids[j]] for s in hands for j in s.joints) == pytest.approx(
            2 * 70.0 * DE_LEVA_MALE.mass_fraction("hand"))

"""Skeleton profiles: matching, detection and the error that lists the joints found."""

from __future__ import annotations

import pytest

from artimo.errors import ProfileError
from artimo.motion import BANDAI, CMU, CMU_MB, STYLE100, Skeleton, detect_profile, get_profile
from motion_factory import bandai_skeleton, cmu_mb_skeleton, cmu_skeleton, style100_skeleton


def test_detect_builtin_profiles() -> None:
    assert detect_profile(bandai_skeleton()) is BANDAI
    assert detect_profile(cmu_skeleton()) is CMU
    assert detect_profile(cmu_mb_skeleton()) is CMU_MB
    assert get_profile("100STYLE") is STYLE100
    assert detect_profile(style100_skeleton()) is STYLE100 and style100_skeleton().num_joints == 23
    assert BANDAI.unit_scale == 0.01


def test_profile_error_lists_joints_found() -> None:
    sk = Skeleton(("Root", "Pelvis"), (-1, 0), [[0, 0, 0], [0, 1, 0]], ((), ()))
    with pytest.raises(ProfileError) as exc:
        BANDAI.check(sk)
    msg = str(exc.value)
    assert "bandai" in msg and "Root, Pelvis" in msg and "Foot_L" in msg
    with pytest.raises(ProfileError, match="joints found .2.: Root, Pelvis"):
        detect_profile(sk)


def test_symmetry_map_is_an_involution() -> None:
    sk = bandai_skeleton()
    s = BANDAI.symmetry_map(sk)
    assert all(s[s[i]] == i for i in range(sk.num_joints))
    assert sk.names[s[sk.index("Hand_L")]] == "Hand_R"
    assert s[sk.index("Spine")] == sk.index("Spine")
    for p in (BANDAI, STYLE100, CMU, CMU_MB):
        assert len(set(p.contact_joints)) == 4
        lefts = {a for a, _ in p.symmetry}
        assert p.left_hip in lefts and p.left_hand in lefts


def test_optional_pairs_and_half_pairs() -> None:
    full = cmu_skeleton()
    assert full.num_joints == 31
    keep = [
        i for i, n in enumerate(full.names) if "Thumb" not in n and "Finger" not in n and "Index" not in n
    ]
    remap = {old: new for new, old in enumerate(keep)}
    sk = Skeleton(
        tuple(full.names[i] for i in keep),
        tuple(-1 if i == 0 else remap[full.parents[i]] for i in keep),
        full.offsets[keep],
        tuple(full.channels[i] for i in keep),
    )
    assert detect_profile(sk) is CMU  # a rig without fingers still matches
    s = CMU.symmetry_map(sk)
    assert sk.names[s[sk.index("LeftWrist")]] == "RightWrist"
    half = [i for i in range(full.num_joints) if full.names[i] != "RThumb"]
    remap = {old: new for new, old in enumerate(half)}
    sk2 = Skeleton(
        tuple(full.names[i] for i in half),
        tuple(-1 if i == 0 else remap[full.parents[i]] for i in half),
        full.offsets[half],
        tuple(full.channels[i] for i in half),
    )
    with pytest.raises(ProfileError, match="missing joints \\['RThumb'\\]"):
        CMU.check(sk2)


def test_cmu_and_100style_are_told_apart_by_their_signature_joints() -> None:
    cmu = cmu_skeleton()
    assert STYLE100.missing(cmu) == ("Chest3", "Chest4")  # the roles and contacts 100STYLE names are all there
    assert detect_profile(cmu) is CMU and detect_profile(style100_skeleton()) is STYLE100
    # without its signature joints a CMU-named rig fits neither: the error lists what each misses and the joints
    keep = [i for i, n in enumerate(cmu.names) if n not in ("lowerback", "lowerneck")]
    remap = {old: new for new, old in enumerate(keep)}
    parents = []
    for i in keep:
        p = cmu.parents[i]
        while p >= 0 and p not in remap:
            p = cmu.parents[p]
        parents.append(-1 if p < 0 else remap[p])
    sk = Skeleton(tuple(cmu.names[i] for i in keep), tuple(parents), cmu.offsets[keep],
                  tuple(cmu.channels[i] for i in keep))
    with pytest.raises(ProfileError) as exc:
        detect_profile(sk)
    msg = str(exc.value)
    assert "cmu: missing ['lowerback', 'lowerneck']" in msg and "100style: missing ['Chest3', 'Chest4']" in msg
    assert "joints found (29): Hips, LHipJoint, LeftHip" in msg


def test_a_layout_that_contradicts_the_roles_is_refused() -> None:
    sk = bandai_skeleton()
    names = list(sk.names)
    a, b = names.index("Head"), names.index("Hand_L")
    names[a], names[b] = "Hand_L", "Head"  # the head at the end of the left arm
    swapped = Skeleton(tuple(names), sk.parents, sk.offsets, sk.channels)
    assert not BANDAI.missing(swapped)
    assert BANDAI.layout_problems(swapped) == ("Hand_L is not below UpperArm_L", "Head is below UpperArm_L")
    with pytest.raises(ProfileError, match="bandai: Hand_L is not below UpperArm_L; Head is below UpperArm_L"):
        detect_profile(swapped)
    with pytest.raises(ProfileError, match="joints found .22.: joint_Root, Hips"):
        BANDAI.check(swapped)


@pytest.mark.data
def test_the_shared_cmu_takes_are_detected_as_cmu(cmu_dir) -> None:
    from artimo.motion import read_bvh

    for name, scale in (("131_02.bvh", 0.056444), ("scaled_131_02.bvh", 1.0)):
        m = read_bvh(cmu_dir / name)
        assert detect_profile(m.skeleton) is CMU and m.scale == scale and m.fps == pytest.approx(120.0)

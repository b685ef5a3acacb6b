"""Skeleton profiles: matching, detection and the error that lists the joints found."""

from __future__ import annotations

import pytest

from artimo.errors import ProfileError
from artimo.motion import BANDAI, CMU, STYLE100, Skeleton, detect_profile, get_profile
from motion_factory import bandai_skeleton, cmu_skeleton


def test_detect_builtin_profiles() -> None:
    assert detect_profile(bandai_skeleton()) is BANDAI
    assert detect_profile(cmu_skeleton()) is CMU
    assert get_profile("100STYLE") is STYLE100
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
    for p in (BANDAI, STYLE100, CMU):
        assert len(set(p.contact_joints)) == 4
        lefts = {a for a, _ in p.symmetry}
        assert p.left_hip in lefts and p.left_hand in lefts

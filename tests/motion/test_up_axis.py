"""Up axis: Z-up files made as Blender makes them read back to the original; detection and its note."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from tests.motion.test_bvh import assert_same_motion

from artimo.motion import (
    BVHConfig,
    Motion,
    Skeleton,
    format_bvh,
    forward_kinematics,
    parse_bvh,
    read_bvh,
    write_bvh,
)
from artimo.motion.up_axis import _chains, _positions, detect_up_axis
from motion_factory import bandai_skeleton, cmu_skeleton, random_motion, style100_skeleton

# Blender's BVH import (axis_forward -Z, axis_up Y): file Y -> Blender Z, file -Z -> Blender Y
BLENDER_IMPORT = Rotation.from_euler("x", 90, degrees=True)


def blender_z_up(m: Motion) -> Motion:
    """``m`` as Blender exports it: the axis change baked into the armature, so every offset, end site,
    translation and local rotation is turned (``C v``, ``C R C^T``). Computed with scipy, independently
    of artimo's conversion."""
    c = BLENDER_IMPORT.as_matrix()
    sk = m.skeleton
    skeleton = Skeleton(
        sk.names,
        sk.parents,
        sk.offsets @ c.T,
        sk.channels,
        tuple((p, c @ np.array(o)) for p, o in sk.end_sites),
    )
    f, j = m.rotations.shape[:2]
    local = Rotation.from_quat(m.rotations.reshape(-1, 4), scalar_first=True)
    turned = BLENDER_IMPORT * local * BLENDER_IMPORT.inv()
    rotations = turned.as_quat(scalar_first=True).reshape(f, j, 4)
    return Motion(skeleton, rotations, m.translations @ c.T, m.fps, m.scale, None)


def standing_bandai(frames: int, seed: int) -> Motion:
    """A Bandai-like clip that stands (Y up) only through its rotations: its bones lie along X at rest,
    as the real rig's do, so only the first frame tells the up axis."""
    m = random_motion(bandai_skeleton(), frames=frames, seed=seed, max_angle_deg=20.0)
    for name, turn in (("Hips", 90.0), ("UpperLeg_L", 180.0)):  # spine up X -> Y; the left leg down
        i = m.skeleton.index(name)
        q = Rotation.from_euler("z", turn, degrees=True) * Rotation.from_quat(
            m.rotations[:, i], scalar_first=True
        )
        m.rotations[:, i] = q.as_quat(scalar_first=True)
    return m


CLIPS = {
    "bandai": lambda: standing_bandai(12, 3),
    "cmu": lambda: random_motion(cmu_skeleton(), frames=12, seed=3, max_angle_deg=25.0),
    "100style": lambda: random_motion(style100_skeleton(), frames=12, seed=3, max_angle_deg=25.0),
}


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_blender_z_up_file_reads_back_to_the_original(name: str, caplog: pytest.LogCaptureFixture) -> None:
    m = CLIPS[name]()
    text = format_bvh(blender_z_up(m))
    with caplog.at_level(logging.INFO, logger="artimo.motion.bvh_read"):
        back = parse_bvh(text.encode(), "export.bvh")
    assert_same_motion(back, m)  # skeleton offsets, local rotations and translations, not only positions
    np.testing.assert_allclose(back.positions(), m.positions(), atol=1e-9, rtol=0)
    notes = [r.getMessage() for r in caplog.records]
    assert len(notes) == 1 and notes[0].startswith("export.bvh: Z up"), notes
    # the same clip Y up: detected as Y, no note
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="artimo.motion.bvh_read"):
        assert_same_motion(parse_bvh(format_bvh(m).encode(), "y.bvh"), m)
    assert not caplog.records


def test_up_axis_can_be_forced(tmp_path: Path) -> None:
    m = random_motion(cmu_skeleton(), frames=5, seed=5, max_angle_deg=25.0)
    path = tmp_path / "z.bvh"
    path.write_text(format_bvh(blender_z_up(m)))
    raw = read_bvh(path, BVHConfig(up_axis="y"))  # as the file stands: the head above the feet along Z
    np.testing.assert_allclose(raw.positions(), m.positions() @ BLENDER_IMPORT.as_matrix().T, atol=1e-9)
    assert_same_motion(read_bvh(path, BVHConfig(up_axis="z")), m)
    # artimo writes Z up on request the way Blender does (hierarchy included), and reads it back by itself
    written = write_bvh(tmp_path / "w.bvh", m, BVHConfig(up_axis="z"))
    assert_same_motion(read_bvh(written, BVHConfig(up_axis="y")), raw)
    assert_same_motion(read_bvh(written), m)


def _detect(m: Motion) -> tuple[str, str]:
    sk = m.skeleton
    from artimo.motion.profiles import profile_for_names

    return detect_up_axis(
        sk.names, sk.parents, sk.offsets, m.rotations[0], m.translations[0], profile_for_names(sk.names)
    )


def test_detection_uses_the_rest_pose_else_the_first_frame() -> None:
    cmu = random_motion(cmu_skeleton(), frames=2, seed=1, max_angle_deg=25.0)
    assert _detect(cmu) == ("y", "rest pose")  # a T pose
    assert _detect(blender_z_up(cmu)) == ("z", "rest pose")
    bandai = standing_bandai(2, 1)
    head, feet = bandai.positions()[0, 5], bandai.positions()[0, [16, 17, 20, 21]]
    assert (head[1] - feet[:, 1]).min() > 1.0  # it does stand
    assert _detect(bandai) == ("y", "first frame")  # its bones lie along X at rest
    assert _detect(blender_z_up(bandai)) == ("z", "first frame")
    # a figure lying along X in both: no way to tell, Y (as before detection existed)
    turn = Rotation.from_euler("z", -90, degrees=True)
    sk = cmu.skeleton
    lying_sk = Skeleton(sk.names, sk.parents, turn.apply(np.array(sk.offsets)), sk.channels, sk.end_sites)
    lying = Motion(
        lying_sk, np.tile([1.0, 0, 0, 0], (1, sk.num_joints, 1)), lying_sk.offsets[None].copy(), 30.0
    )
    axis, why = _detect(lying)
    assert axis == "y" and "not clearly above" in why


def test_chain_positions_in_plain_floats_match_forward_kinematics() -> None:
    """The detector's own FK of the head and feet chains (unnormalized quaternion products in plain
    floats) against the library's FK, on the rest pose and on random poses of two rigs."""
    for sk in (bandai_skeleton(), cmu_skeleton()):
        m = random_motion(sk, frames=3, seed=4)
        q = m.rotations * 1.5  # not unit: rotations are of the normalized quaternions
        _, want = forward_kinematics(sk, q, m.translations)
        chain = _chains(sk.parents, list(range(sk.num_joints)))
        for f in range(3):
            got = _positions(sk.parents, chain, q[f], m.translations[f])
            np.testing.assert_allclose([got[j] for j in range(sk.num_joints)], want[f], rtol=0, atol=1e-12)
        rest = _positions(sk.parents, chain, None, sk.offsets)
        _, want_rest = forward_kinematics(sk, np.tile([1.0, 0, 0, 0], (1, sk.num_joints, 1)), sk.offsets[None])
        np.testing.assert_allclose([rest[j] for j in range(sk.num_joints)], want_rest[0], rtol=0, atol=1e-12)

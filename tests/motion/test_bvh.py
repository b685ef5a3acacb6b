"""BVH reading and writing: round trips, channel layouts, units, up axis, bvhio compatibility."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from artimo.motion import BVHConfig, Motion, Skeleton, format_bvh, parse_bvh, read_bvh, write_bvh
from artimo.motion.rotations import quat_angle
from motion_factory import TINY_BVH, bandai_skeleton, cmu_skeleton, random_motion, style100_skeleton


def assert_same_motion(a: Motion, b: Motion, deg: float = 1e-4, metres: float = 1e-6) -> None:
    assert a.skeleton.names == b.skeleton.names
    assert a.skeleton.parents == b.skeleton.parents
    assert a.skeleton.channels == b.skeleton.channels
    assert a.skeleton.allclose(b.skeleton, atol=metres)
    assert a.rotations.shape == b.rotations.shape
    assert np.degrees(quat_angle(a.rotations, b.rotations)).max() < deg
    np.testing.assert_allclose(a.translations, b.translations, atol=metres, rtol=0)
    assert a.fps == pytest.approx(b.fps, rel=1e-9)


@pytest.mark.parametrize(
    "make", [bandai_skeleton, cmu_skeleton, style100_skeleton, lambda: bandai_skeleton(False)]
)
def test_write_read_round_trip(tmp_path: Path, make) -> None:
    m = random_motion(make(), frames=25, seed=1, max_angle_deg=170.0)
    path = write_bvh(tmp_path / "clip.bvh", m)
    back = read_bvh(path)
    assert back.scale == m.scale
    assert back.source == str(path)
    assert_same_motion(m, back)


def test_round_trip_in_metres_keeps_micrometres(tmp_path: Path) -> None:
    m = random_motion(cmu_skeleton(), frames=10, seed=2, scale=1.0)
    m.translations[:, 0] += 123.4567891  # far from the origin: digits matter
    back = read_bvh(write_bvh(tmp_path / "m.bvh", m, BVHConfig(scale=1.0)), BVHConfig(scale=1.0))
    assert_same_motion(m, back)


def test_channel_layouts_and_units() -> None:
    m = parse_bvh(TINY_BVH.encode(), "tiny.bvh", BVHConfig(scale=0.01))
    assert m.skeleton.channels[1] == ("Zrotation", "Yrotation", "Xrotation")
    assert m.skeleton.rotation_order(2) == "XYZ"
    assert m.fps == 30.0
    np.testing.assert_allclose(m.translations[2, 0], [0.02, 0.92, 0.01])
    np.testing.assert_allclose(m.skeleton.offsets[2], [0.1, -0.05, 0.0])
    assert m.skeleton.end_sites == ((1, (0.0, 0.2, 0.0)), (2, (0.0, -0.4, 0.0)))
    # joints without position channels keep their offsets
    np.testing.assert_allclose(m.translations[:, 1], np.broadcast_to([0, 0.1, 0], (3, 3)))
    # the reader's skeleton (built without re-validation) equals a validated one from the same parts
    sk = m.skeleton
    assert Skeleton(sk.names, sk.parents, sk.offsets, sk.channels, sk.end_sites) == sk
    assert sk.index("Leg") == 2 and not sk.offsets.flags.writeable


def test_scale_from_profile_and_heuristic(tmp_path: Path) -> None:
    m = random_motion(bandai_skeleton(), frames=3)
    text = format_bvh(m)
    assert parse_bvh(text.encode()).scale == 0.01  # Bandai profile
    # a renamed skeleton falls back to the size heuristic, which also says centimetres
    renamed = text.replace("Hips", "Pelvis").replace("Foot_L", "LAnkle")
    assert parse_bvh(renamed.encode()).scale == 0.01
    # the same figure written in metres is recognised as metres
    metres = format_bvh(m, BVHConfig(scale=1.0)).replace("Hips", "Pelvis")
    back = parse_bvh(metres.encode())
    assert back.scale == 1.0
    np.testing.assert_allclose(back.translations, m.translations, atol=1e-9)
    # a Bandai-named file in metres: the profile's centimetres would make a 2 cm figure, so metres win
    assert parse_bvh(format_bvh(m, BVHConfig(scale=1.0)).encode()).scale == 1.0


def test_z_up_conversion(tmp_path: Path) -> None:
    m = random_motion(cmu_skeleton(), frames=6, seed=4)
    p_y = m.positions()
    path = write_bvh(tmp_path / "z.bvh", m, BVHConfig(up_axis="z"))
    raw = read_bvh(path, BVHConfig(up_axis="y"))  # read without conversion: Z is up in the file
    p_file = raw.positions()
    np.testing.assert_allclose(p_file[..., 2], p_y[..., 1], atol=1e-9)  # file Z = our Y
    np.testing.assert_allclose(p_file[..., 1], -p_y[..., 2], atol=1e-9)
    np.testing.assert_allclose(p_file[..., 0], p_y[..., 0], atol=1e-9)
    assert_same_motion(read_bvh(path, BVHConfig(up_axis="z")), m)


def test_writer_output_is_readable_by_bvhio(tmp_path: Path) -> None:
    bvhio = pytest.importorskip("bvhio")
    for sk in (bandai_skeleton(), cmu_skeleton()):
        m = random_motion(sk, frames=5, seed=6)
        path = write_bvh(tmp_path / f"{sk.names[1]}.bvh", m)
        ours = m.positions() / m.scale  # file units
        root = bvhio.readAsHierarchy(str(path))
        for frame in (0, 4):
            root.loadPose(frame)
            for name in (sk.names[-1], sk.names[len(sk.names) // 2]):
                joint = next(j for j in root.filter(name) if j.Name == name)  # filter matches substrings
                np.testing.assert_allclose(
                    np.array(joint.PositionWorld), ours[frame, sk.index(name)], atol=2e-3
                )  # bvhio computes in float32


def test_writer_refuses_rotation_without_channels(tmp_path: Path) -> None:
    from artimo.errors import BVHError
    from artimo.motion import Skeleton

    sk = Skeleton(("a", "b"), (-1, 0), [[0, 0, 0], [0, 1, 0]], (("Xposition", "Yposition", "Zposition"), ()))
    m = Motion(sk, np.tile([[1.0, 0, 0, 0], [0.7071, 0.7071, 0, 0]], (2, 1, 1)), np.zeros((2, 2, 3)), 30.0)
    with pytest.raises(BVHError, match="'b' has no rotation channels"):
        write_bvh(tmp_path / "bad.bvh", m)
    assert not (tmp_path / "bad.bvh").exists()


def test_joints_with_one_or_two_rotation_channels_round_trip(tmp_path: Path) -> None:
    text = TINY_BVH.replace("CHANNELS 3 Zrotation Yrotation Xrotation", "CHANNELS 1 Xrotation")
    text = text.replace("CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 2 Zrotation Xrotation")
    rows = text.strip().splitlines()[-3:]
    text = text.replace("\n".join(rows), "\n".join(" ".join(r.split()[:9]) for r in rows))
    m = parse_bvh(text.encode(), "hinge.bvh", BVHConfig(scale=0.01))
    from scipy.spatial.transform import Rotation

    expected = Rotation.from_euler("ZX", [[-6.0, 16.0]], degrees=True).as_matrix()[0]
    from artimo.motion.rotations import matrix_from_quat

    np.testing.assert_allclose(matrix_from_quat(m.rotations[1, 2]), expected, atol=1e-12)
    assert_same_motion(read_bvh(write_bvh(tmp_path / "h.bvh", m), BVHConfig(scale=0.01)), m)
    bad = Motion(m.skeleton, m.rotations.copy(), m.translations, m.fps, m.scale)
    bad.rotations[1, 1] = [np.cos(0.2), 0, np.sin(0.2), 0]  # about Y: the joint only has Xrotation
    from artimo.errors import BVHError

    with pytest.raises(BVHError, match="'Spine' rotates about axes outside its channels 'X' in frame 1"):
        write_bvh(tmp_path / "bad.bvh", bad)

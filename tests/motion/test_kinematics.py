"""Forward kinematics against an independent per-frame, per-joint loop built on scipy."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from artimo.motion import BVHConfig, Skeleton, end_site_positions, forward_kinematics, parse_bvh, read_bvh
from artimo.motion.rotations import matrix_from_quat
from motion_factory import TINY_BVH, bandai_skeleton, cmu_skeleton, random_motion


def _loop_fk(parents, rot_xyzw, trans):
    f, j = trans.shape[:2]
    gr = np.zeros((f, j, 3, 3))
    gp = np.zeros((f, j, 3))
    for t in range(f):
        for i in range(j):
            local = Rotation.from_quat(rot_xyzw[t, i]).as_matrix()
            if parents[i] < 0:
                gr[t, i], gp[t, i] = local, trans[t, i]
            else:
                p = parents[i]
                gr[t, i] = gr[t, p] @ local
                gp[t, i] = gp[t, p] + gr[t, p] @ trans[t, i]
    return gr, gp


def test_fk_matches_loop_on_synthetic_skeletons() -> None:
    for sk in (bandai_skeleton(), cmu_skeleton()):
        m = random_motion(sk, frames=7, seed=3)
        gr, gp = forward_kinematics(sk, m.rotations, m.translations)
        q = m.rotations
        rgr, rgp = _loop_fk(sk.parents, np.concatenate([q[..., 1:], q[..., :1]], -1), m.translations)
        np.testing.assert_allclose(gr, rgr, atol=1e-12)
        np.testing.assert_allclose(gp, rgp, atol=1e-12)


def test_fk_of_tiny_file_from_raw_channels() -> None:
    """Read the file's numbers independently (scipy intrinsic Euler) and compare world positions."""
    m = parse_bvh(TINY_BVH.encode(), "tiny.bvh", BVHConfig(scale=0.01))
    assert m.scale == 0.01
    rows = np.array([list(map(float, ln.split())) for ln in TINY_BVH.strip().splitlines()[-3:]])
    s = 0.01
    for t in range(3):
        r_hips = Rotation.from_euler("ZXY", rows[t, 3:6], degrees=True).as_matrix()
        r_spine = Rotation.from_euler("ZYX", rows[t, 6:9], degrees=True).as_matrix()
        r_leg = Rotation.from_euler("XYZ", rows[t, 9:12], degrees=True).as_matrix()
        p_hips = rows[t, 0:3] * s
        p_spine = p_hips + r_hips @ np.array([0, 10.0, 0]) * s
        p_leg = p_hips + r_hips @ np.array([10.0, -5.0, 0]) * s
        head = p_spine + r_hips @ r_spine @ np.array([0, 20.0, 0]) * s
        foot = p_leg + r_hips @ r_leg @ np.array([0, -40.0, 0]) * s
        gr, gp = m.global_transforms()
        np.testing.assert_allclose(gp[t], [p_hips, p_spine, p_leg], atol=1e-12)
        ends = end_site_positions(m.skeleton, gr, gp)
        np.testing.assert_allclose(ends[t], [head, foot], atol=1e-12)


def test_fk_accepts_matrices_and_position_is_linear_in_translation() -> None:
    sk = cmu_skeleton()
    m = random_motion(sk, frames=4, seed=5)
    gr, gp = forward_kinematics(sk, m.rotations, m.translations)
    from artimo.motion.rotations import matrix_from_quat

    _, gp2 = forward_kinematics(sk, matrix_from_quat(m.rotations), m.translations)
    np.testing.assert_allclose(gp, gp2, atol=1e-14)
    # derivative of a joint's position w.r.t. its own local translation is the parent's global rotation
    h = 1e-6
    t2 = m.translations.copy()
    k = sk.index("LeftElbow")
    t2[:, k, 1] += h
    _, gp3 = forward_kinematics(sk, m.rotations, t2)
    np.testing.assert_allclose((gp3[:, k] - gp[:, k]) / h, gr[:, sk.parents[k], :, 1], atol=1e-6)


def _long_double_fk(parents, local, trans):
    """Per-joint FK in x87 long double (64-bit mantissa) from the same float64 local matrices."""
    lr = local.astype(np.longdouble)
    lt = trans.astype(np.longdouble)
    gr = np.empty_like(lr)
    gp = np.empty_like(lt)
    gr[:, 0], gp[:, 0] = lr[:, 0], lt[:, 0]
    for i in range(1, len(parents)):
        p = parents[i]
        gr[:, i] = gr[:, p] @ lr[:, i]
        gp[:, i] = gp[:, p] + (gr[:, p] @ lt[:, i][..., None])[..., 0]
    return gr, gp


def _fk_accuracy_cases(bandai_files):
    for sk in (bandai_skeleton(), cmu_skeleton()):
        m = random_motion(sk, frames=40, seed=11)
        yield sk, m.rotations, m.translations
    for f in bandai_files[:: max(1, len(bandai_files) // 5)][:5]:
        m = read_bvh(f)
        yield m.skeleton, m.rotations, m.translations


def test_fk_is_within_a_few_ulp_of_a_long_double_reference(bandai_files) -> None:
    """The depth-batched FK sums its products in float64 without FMA: rotations within 4 ulp of 1.0
    of a long-double per-joint FK, positions within 4 ulp of the clip's largest coordinate (the old
    per-joint BLAS FK measured 2.2 and 2.6 there, the new one 2.5 and 2.6; docs/tuning-bvh.md)."""
    eps = np.finfo(np.float64).eps
    for sk, rot, trans in _fk_accuracy_cases(bandai_files):
        gr, gp = forward_kinematics(sk, rot, trans)
        rgr, rgp = _long_double_fk(sk.parents, matrix_from_quat(rot), trans)
        assert float(np.abs(gr - rgr).max()) <= 4 * eps
        scale = float(np.abs(rgp).max())
        assert float(np.abs(gp - rgp).max()) <= 4 * np.spacing(scale)


def test_fk_of_matrices_is_the_fk_of_quaternions_to_the_bit_and_joints_first() -> None:
    for sk in (bandai_skeleton(), cmu_skeleton()):
        m = random_motion(sk, frames=9, seed=2)
        gr, gp = forward_kinematics(sk, m.rotations, m.translations)
        gr2, gp2 = forward_kinematics(sk, matrix_from_quat(m.rotations), m.translations)
        assert gr.tobytes() == gr2.tobytes() and gp.tobytes() == gp2.tobytes()
        # frames-first views of joints-first C-ordered buffers, as documented
        assert np.swapaxes(gr, 0, 1).flags.c_contiguous and np.swapaxes(gp, 0, 1).flags.c_contiguous
        assert gr.shape == (9, sk.num_joints, 3, 3) and gp.shape == (9, sk.num_joints, 3)


def test_fk_of_a_single_joint_skeleton() -> None:
    sk = Skeleton(("root",), (-1,), np.zeros((1, 3)), (("Xposition", "Yposition", "Zposition", "Zrotation"),))
    q = np.array([[[np.cos(0.3), 0.0, 0.0, np.sin(0.3)]]] * 2)
    t = np.array([[[1.0, 2.0, 3.0]], [[4.0, 5.0, 6.0]]])
    gr, gp = forward_kinematics(sk, q, t)
    want = Rotation.from_euler("z", 0.6).as_matrix()
    np.testing.assert_allclose(gr[:, 0], np.broadcast_to(want, (2, 3, 3)), atol=1e-15)
    assert gp.tolist() == t.tolist()

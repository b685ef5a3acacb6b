"""Rotation helpers against scipy.spatial.transform.Rotation and against each other."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from artimo.motion import rotations as r

ORDERS = ["".join(p) for p in itertools.permutations("XYZ")]


def _rand_quat(n: int, seed: int = 0) -> np.ndarray:
    q = Rotation.random(n, random_state=seed).as_quat()  # xyzw
    return np.concatenate([q[:, 3:], q[:, :3]], axis=1)


def _scipy(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.concatenate([q[..., 1:], q[..., :1]], axis=-1))


@pytest.mark.parametrize("order", ORDERS)
def test_euler_to_matrix_matches_scipy_intrinsic(order: str) -> None:
    ang = np.random.default_rng(1).uniform(-np.pi, np.pi, size=(200, 3))
    ours = r.euler_to_matrix(ang, order)
    ref = Rotation.from_euler(order, ang).as_matrix()
    np.testing.assert_allclose(ours, ref, atol=1e-12)


@pytest.mark.parametrize("order", ORDERS)
def test_matrix_to_euler_inverts(order: str) -> None:
    m = Rotation.random(300, random_state=2).as_matrix()
    ang = r.matrix_to_euler(m, order)
    np.testing.assert_allclose(r.euler_to_matrix(ang, order), m, atol=1e-12)
    assert np.all(np.abs(ang[:, 1]) <= np.pi / 2 + 1e-12)
    ref = Rotation.from_matrix(m).as_euler(order)
    np.testing.assert_allclose(ang, ref, atol=1e-9)


@pytest.mark.parametrize("order", ["ZXY", "ZYX", "XYZ"])
def test_matrix_to_euler_gimbal_lock(order: str) -> None:
    ang = np.array([[0.3, np.pi / 2, 0.2], [-1.0, -np.pi / 2, 0.5], [2.0, np.pi / 2 - 1e-12, -0.1]])
    m = r.euler_to_matrix(ang, order)
    back = r.matrix_to_euler(m, order)
    np.testing.assert_allclose(r.euler_to_matrix(back, order), m, atol=1e-9)


def test_quat_matrix_round_trip_and_scipy() -> None:
    q = _rand_quat(500)
    m = r.matrix_from_quat(q)
    np.testing.assert_allclose(m, _scipy(q).as_matrix(), atol=1e-12)
    q2 = r.quat_from_matrix(m)
    np.testing.assert_allclose(q2, r.quat_canonical(q), atol=1e-12)
    # near-180-degree rotations exercise the non-w branches
    flips = Rotation.from_rotvec(np.random.default_rng(3).normal(size=(50, 3)) * 0 + [np.pi - 1e-9, 0, 0])
    mm = flips.as_matrix()
    np.testing.assert_allclose(r.matrix_from_quat(r.quat_from_matrix(mm)), mm, atol=1e-9)


def test_quat_mul_rotate_inverse() -> None:
    a, b = _rand_quat(100, 4), _rand_quat(100, 5)
    ab = r.quat_mul(a, b)
    ref = (_scipy(a) * _scipy(b)).as_matrix()
    np.testing.assert_allclose(r.matrix_from_quat(ab), ref, atol=1e-12)
    v = np.random.default_rng(6).normal(size=(100, 3))
    np.testing.assert_allclose(r.quat_rotate(a, v), _scipy(a).apply(v), atol=1e-12)
    ident = r.quat_mul(a, r.quat_inverse(a))
    np.testing.assert_allclose(r.quat_canonical(ident), r.quat_identity((100,)), atol=1e-12)


def test_quat_from_euler_matches_scipy_and_any_length() -> None:
    ang = np.random.default_rng(7).uniform(-3, 3, size=(50, 2))
    q = r.quat_from_euler(ang, "ZX")
    np.testing.assert_allclose(r.matrix_from_quat(q), Rotation.from_euler("ZX", ang).as_matrix(), atol=1e-12)
    with pytest.raises(ValueError):
        r.quat_from_euler(ang, "ZQ")


def test_axis_angle_round_trip_and_scipy() -> None:
    rv = Rotation.random(100, random_state=8).as_rotvec()
    q = r.quat_from_axis_angle(rv)
    np.testing.assert_allclose(r.matrix_from_quat(q), Rotation.from_rotvec(rv).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(r.quat_to_axis_angle(q), rv, atol=1e-10)
    np.testing.assert_allclose(r.quat_angle(q), np.linalg.norm(rv, axis=1), atol=1e-10)


def test_slerp_endpoints_and_midpoint_angle() -> None:
    a, b = _rand_quat(30, 9), _rand_quat(30, 10)
    np.testing.assert_allclose(r.quat_canonical(r.quat_slerp(a, b, 0.0)), r.quat_canonical(a), atol=1e-12)
    np.testing.assert_allclose(r.quat_angle(r.quat_slerp(a, b, 1.0), b), 0.0, atol=1e-7)
    mid = r.quat_slerp(a, b, 0.5)
    np.testing.assert_allclose(r.quat_angle(a, mid), 0.5 * r.quat_angle(a, b), atol=1e-9)


def test_sixd_round_trip_and_gram_schmidt() -> None:
    m = Rotation.random(200, random_state=11).as_matrix()
    d = r.sixd_from_matrix(m)
    np.testing.assert_allclose(d[:, :3], m[:, :, 2])
    np.testing.assert_allclose(d[:, 3:], m[:, :, 1])
    np.testing.assert_allclose(r.matrix_from_sixd(d), m, atol=1e-12)
    noisy = d + np.random.default_rng(12).normal(0, 0.05, size=d.shape)
    back = r.matrix_from_sixd(noisy)
    np.testing.assert_allclose(
        back @ np.swapaxes(back, -1, -2), np.broadcast_to(np.eye(3), back.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(back), 1.0, atol=1e-12)
    fwd = noisy[:, :3] / np.linalg.norm(noisy[:, :3], axis=1, keepdims=True)
    np.testing.assert_allclose(back[:, :, 2], fwd, atol=1e-12)  # forward kept exactly
    degenerate = r.matrix_from_sixd(np.array([[0, 0, 1, 0, 0, 2.0], [0, 0, 0, 0, 0, 0.0]]))
    np.testing.assert_allclose(np.linalg.det(degenerate), 1.0, atol=1e-12)


def test_euler_derivative_matches_finite_difference() -> None:
    """d/dtheta of R_Z(a) R_X(b) R_Y(c) along c equals R @ [e_y]_x (the local angular velocity)."""
    ang = np.array([0.4, -0.7, 1.1])
    h = 1e-6
    dm = (r.euler_to_matrix(ang + [0, 0, h], "ZXY") - r.euler_to_matrix(ang - [0, 0, h], "ZXY")) / (2 * h)
    ey = np.array([[0, 0, 1.0], [0, 0, 0], [-1.0, 0, 0]])  # skew(e_y)
    np.testing.assert_allclose(dm, r.euler_to_matrix(ang, "ZXY") @ ey, atol=1e-8)


def test_orthonormalize() -> None:
    m = Rotation.random(10, random_state=13).as_matrix()
    np.testing.assert_allclose(
        r.orthonormalize(m + 1e-3 * np.random.default_rng(0).normal(size=m.shape)), m, atol=5e-3
    )
    np.testing.assert_allclose(r.orthonormalize(m), m, atol=1e-12)

"""Rotation helpers: unit quaternions ``(w, x, y, z)``, rotation matrices, Euler angles, 6D axes.

Conventions (see docs/architecture.md): right-handed, radians, quaternions scalar first, arrays
float64 with any leading batch shape ``(...)``. Matrices act on column vectors (``v' = R @ v``).

Euler angles follow BVH: ``order`` lists the axes as the rotation channels appear in the file,
and the rotation is *intrinsic* in that order, ``R = R_a(angles[..., 0]) @ R_b(angles[..., 1]) @
R_c(angles[..., 2])`` for ``order = "abc"`` (scipy's upper-case ``Rotation.from_euler("ZXY", ...)``).

The 6D representation is ``(forward, up) = (R[:, 2], R[:, 1])`` (the Z and Y columns), recovered by
Gram-Schmidt in :func:`matrix_from_sixd`.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "AXES",
    "euler_to_matrix",
    "matrix_components",
    "matrix_from_quat",
    "matrix_from_sixd",
    "matrix_to_euler",
    "orthonormalize",
    "quat_angle",
    "quat_canonical",
    "quat_conjugate",
    "quat_from_axis_angle",
    "quat_from_euler",
    "quat_from_half_angles",
    "quat_from_matrix",
    "quat_identity",
    "quat_inverse",
    "quat_mul",
    "quat_normalize",
    "quat_rotate",
    "quat_slerp",
    "quat_to_axis_angle",
    "sixd_from_matrix",
]

AXES = {"X": 0, "Y": 1, "Z": 2}


def _check_order(order: str) -> tuple[int, ...]:
    order = order.upper()
    if not order or any(a not in AXES for a in order):
        raise ValueError(f"Euler order must be a string of the axes X, Y, Z, got {order!r}")
    return tuple(AXES[a] for a in order)


def quat_identity(shape: tuple[int, ...] = ()) -> np.ndarray:
    """Identity quaternions of batch ``shape``: ``(*shape, 4)``."""
    q = np.zeros((*shape, 4))
    q[..., 0] = 1.0
    return q


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` (a zero quaternion becomes the identity)."""
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    out = np.where(n > 0, q / np.where(n > 0, n, 1.0), quat_identity(q.shape[:-1]))
    return out


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of ``(..., 4)`` quaternions (apply ``b`` first, then ``a``)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate ``(w, -x, -y, -z)`` of ``(..., 4)`` quaternions."""
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_inverse(q: np.ndarray) -> np.ndarray:
    """Inverse of ``(..., 4)`` quaternions (conjugate over squared norm)."""
    q = np.asarray(q, dtype=np.float64)
    return quat_conjugate(q) / np.sum(q * q, axis=-1, keepdims=True)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4)``; returns ``(..., 3)``."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_canonical(q: np.ndarray) -> np.ndarray:
    """The sign of ``q (..., 4)`` with ``w >= 0`` (``q`` and ``-q`` are the same rotation)."""
    q = np.asarray(q, dtype=np.float64)
    return np.where(q[..., :1] < 0, -q, q)


def quat_from_axis_angle(axis_angle: np.ndarray) -> np.ndarray:
    """Quaternions ``(..., 4)`` from rotation vectors ``(..., 3)`` (axis times angle in rad)."""
    aa = np.asarray(axis_angle, dtype=np.float64)
    angle = np.linalg.norm(aa, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle, with its limit 1/2 at angle 0
    k = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5 - angle**2 / 48.0)
    return np.concatenate([np.cos(half), aa * k], axis=-1)


def quat_to_axis_angle(q: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` (angle in [0, pi] rad times unit axis) of quaternions ``(..., 4)``."""
    q = quat_canonical(quat_normalize(q))
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    k = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
    return q[..., 1:] * k


def quat_angle(a: np.ndarray, b: np.ndarray | None = None) -> np.ndarray:
    """Rotation angle ``(...)`` in rad of ``a`` (or of ``a^-1 b`` when ``b`` is given), in [0, pi]."""
    q = a if b is None else quat_mul(quat_conjugate(a), b)
    q = quat_normalize(q)
    return 2.0 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(q[..., 0]))


def quat_slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical linear interpolation from ``a`` (t=0) to ``b`` (t=1) along the shorter arc."""
    a = quat_normalize(a)
    b = quat_normalize(b)
    t = np.asarray(t, dtype=np.float64)[..., None]
    d = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(d < 0, -b, b)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    small = s < 1e-9
    wa = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / np.where(small, 1.0, s))
    wb = np.where(small, t, np.sin(t * theta) / np.where(small, 1.0, s))
    return quat_normalize(wa * a + wb * b)


def matrix_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)`` (normalized first)."""
    q = np.asarray(q, dtype=np.float64)
    shape = q.shape[:-1]
    m = matrix_components(np.ascontiguousarray(np.moveaxis(q, -1, 0)).reshape(4, -1))
    return np.ascontiguousarray(m.T).reshape(*shape, 3, 3)


def matrix_components(wxyz: np.ndarray) -> np.ndarray:
    """The rotation matrices of quaternions given component-major, ``(4, N)`` rows w, x, y, z
    (normalized first), as ``(9, N)``: one row per matrix entry, row-major (``m[3 a + b] = R[a, b]``)."""
    w, x, y, z = wxyz
    n2 = w * w + x * x + y * y + z * z
    s = 2.0 / np.where(n2 > 0, n2, 1.0)
    xs, ys, zs = x * s, y * s, z * s
    wx, wy, wz = w * xs, w * ys, w * zs
    xx, xy, xz = x * xs, x * ys, x * zs
    yy, yz, zz = y * ys, y * zs, z * zs
    m = np.empty((9, w.size))  # row-major entries, component-major memory
    np.subtract(1.0, np.add(yy, zz, out=m[0]), out=m[0])
    np.subtract(xy, wz, out=m[1])
    np.add(xz, wy, out=m[2])
    np.add(xy, wz, out=m[3])
    np.subtract(1.0, np.add(xx, zz, out=m[4]), out=m[4])
    np.subtract(yz, wx, out=m[5])
    np.subtract(xz, wy, out=m[6])
    np.add(yz, wx, out=m[7])
    np.subtract(1.0, np.add(xx, yy, out=m[8]), out=m[8])
    return m


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` with ``w >= 0`` of rotation matrices ``(..., 3, 3)``.

    Uses the numerically stable branch (largest of w, x, y, z) per matrix.
    """
    m = np.asarray(m, dtype=np.float64)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    tr = m00 + m11 + m22
    cand = np.stack([tr, m00, m11, m22], axis=-1)  # 4*w^2-1, etc. up to a constant
    best = np.argmax(cand, axis=-1)
    q = np.empty((*m.shape[:-2], 4))
    # branch w
    r = np.sqrt(np.maximum(1.0 + tr, 1e-300))
    qw = np.stack(
        [
            0.5 * r,
            (m[..., 2, 1] - m[..., 1, 2]) / (2 * r),
            (m[..., 0, 2] - m[..., 2, 0]) / (2 * r),
            (m[..., 1, 0] - m[..., 0, 1]) / (2 * r),
        ],
        -1,
    )
    r = np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 1e-300))
    qx = np.stack(
        [
            (m[..., 2, 1] - m[..., 1, 2]) / (2 * r),
            0.5 * r,
            (m[..., 0, 1] + m[..., 1, 0]) / (2 * r),
            (m[..., 0, 2] + m[..., 2, 0]) / (2 * r),
        ],
        -1,
    )
    r = np.sqrt(np.maximum(1.0 - m00 + m11 - m22, 1e-300))
    qy = np.stack(
        [
            (m[..., 0, 2] - m[..., 2, 0]) / (2 * r),
            (m[..., 0, 1] + m[..., 1, 0]) / (2 * r),
            0.5 * r,
            (m[..., 1, 2] + m[..., 2, 1]) / (2 * r),
        ],
        -1,
    )
    r = np.sqrt(np.maximum(1.0 - m00 - m11 + m22, 1e-300))
    qz = np.stack(
        [
            (m[..., 1, 0] - m[..., 0, 1]) / (2 * r),
            (m[..., 0, 2] + m[..., 2, 0]) / (2 * r),
            (m[..., 1, 2] + m[..., 2, 1]) / (2 * r),
            0.5 * r,
        ],
        -1,
    )
    b = best[..., None]
    q = np.where(b == 0, qw, np.where(b == 1, qx, np.where(b == 2, qy, qz)))
    return quat_canonical(quat_normalize(q))


def _cos_sin(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(cos x, sin x)`` with one transcendental call: where ``|x| <= pi/2`` (BVH angles within
    +-180 degrees, halved), ``cos x = sqrt((1 - sin x)(1 + sin x))`` (absolute error below 3e-8);
    elsewhere ``numpy.cos``."""
    s = np.sin(x)
    c = np.subtract(1.0, s)
    c *= np.add(1.0, s)
    np.maximum(c, 0.0, out=c)
    np.sqrt(c, out=c)  # in place: the same operations as sqrt(max((1 - s)(1 + s), 0)), fewer arrays
    far = np.abs(x) > 0.5 * np.pi
    if far.any():
        c[far] = np.cos(x[far])
    return c, s


def quat_from_half_angles(half: np.ndarray, order: str) -> np.ndarray:
    """Quaternions ``(..., 4)`` of intrinsic Euler angles given as half angles ``(3, ...)`` in rad,
    one row per axis of ``order`` (three distinct axes). The fast path of :func:`quat_from_euler`;
    the BVH reader lays its channels out this way directly."""
    i, j, k = _check_order(order)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0  # closed form of q_a q_b q_c; +1 for cyclic orders
    (ca, cb, cc), (sa, sb, sc) = _cos_sin(half)
    cacb, sasb, casb, sacb = ca * cb, sa * sb, ca * sb, sa * cb
    scs, sasbs = (sc, sasb) if sign > 0 else (-sc, -sasb)  # the sign, folded in once
    q = np.empty((*half.shape[1:], 4))  # w, then x, y, z in the axes' places
    np.subtract(cacb * cc, sasb * scs, out=q[..., 0])
    np.add(sacb * cc, casb * scs, out=q[..., 1 + i])
    np.subtract(casb * cc, sacb * scs, out=q[..., 1 + j])
    np.add(cacb * sc, sasbs * cc, out=q[..., 1 + k])
    return q


def quat_from_euler(angles: np.ndarray, order: str = "ZXY") -> np.ndarray:
    """Quaternions ``(..., 4)`` of intrinsic Euler angles ``(..., len(order))`` in rad (BVH order).

    ``order`` may have any length (a BVH joint may list 1, 2 or 3 rotation channels, even repeated).
    """
    axes = _check_order(order)
    angles = np.asarray(angles, dtype=np.float64)
    if angles.shape[-1] != len(axes):
        raise ValueError(f"expected {len(axes)} angles for order {order!r}, got shape {angles.shape}")
    if len(axes) == 3 and len(set(axes)) == 3:
        half = np.multiply(np.moveaxis(angles, -1, 0), 0.5)  # (3, ...): one contiguous array per angle
        return quat_from_half_angles(half, order)
    half = 0.5 * angles
    c, s = np.cos(half), np.sin(half)
    q = np.zeros((*angles.shape[:-1], 4))
    q[..., 0] = c[..., 0]
    q[..., 1 + axes[0]] = s[..., 0]
    for n in range(1, len(axes)):
        e = np.zeros_like(q)
        e[..., 0] = c[..., n]
        e[..., 1 + axes[n]] = s[..., n]
        q = quat_mul(q, e)
    return q


def euler_to_matrix(angles: np.ndarray, order: str = "ZXY") -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of intrinsic Euler angles ``(..., len(order))`` in rad."""
    return matrix_from_quat(quat_from_euler(angles, order))


def matrix_to_euler(m: np.ndarray, order: str = "ZXY") -> np.ndarray:
    """Intrinsic Euler angles ``(..., 3)`` in rad of rotation matrices ``(..., 3, 3)``.

    ``order`` is three distinct axes (Tait-Bryan, as BVH uses). The middle angle lies in
    [-pi/2, pi/2], the others in (-pi, pi]. At gimbal lock (middle angle +-pi/2) the last angle
    is set to 0 and the first takes the whole rotation about the shared axis.
    """
    axes = _check_order(order)
    if len(axes) != 3 or len(set(axes)) != 3:
        raise ValueError(f"matrix_to_euler needs three distinct axes, got {order!r}")
    i, j, k = axes
    sign = 1.0 if (j - i) % 3 == 1 else -1.0  # even (cyclic) permutation: +1
    m = np.asarray(m, dtype=np.float64)
    cb = np.hypot(m[..., i, i], m[..., i, j])
    b = np.arctan2(sign * m[..., i, k], cb)
    a = np.arctan2(-sign * m[..., j, k], m[..., k, k])
    c = np.arctan2(-sign * m[..., i, j], m[..., i, i])
    lock = cb < 1e-9
    if np.any(lock):
        a_lock = np.arctan2(sign * m[..., k, j], m[..., j, j])
        a = np.where(lock, a_lock, a)
        c = np.where(lock, 0.0, c)
    return np.stack([a, b, c], axis=-1)


def sixd_from_matrix(m: np.ndarray) -> np.ndarray:
    """6D representation ``(..., 6)`` = (forward = Z column, up = Y column) of matrices ``(..., 3, 3)``."""
    m = np.asarray(m, dtype=np.float64)
    return np.concatenate([m[..., :, 2], m[..., :, 1]], axis=-1)


def matrix_from_sixd(d: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` from (forward, up) 6D vectors ``(..., 6)`` by Gram-Schmidt.

    The forward axis is kept (normalized) as the Z column; up is made orthogonal to it and
    normalized as the Y column; X = Y x Z. Degenerate input (zero or parallel vectors) gives
    an arbitrary but valid rotation.
    """
    d = np.asarray(d, dtype=np.float64)
    f = d[..., 0:3]
    u = d[..., 3:6]
    fn = np.linalg.norm(f, axis=-1, keepdims=True)
    z = np.where(fn > 1e-12, f / np.where(fn > 1e-12, fn, 1.0), np.array([0.0, 0.0, 1.0]))
    u = u - np.sum(u * z, axis=-1, keepdims=True) * z
    un = np.linalg.norm(u, axis=-1, keepdims=True)
    # fallback up: any vector orthogonal to z
    alt = np.cross(
        z, np.where(np.abs(z[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    )
    alt = alt / np.linalg.norm(alt, axis=-1, keepdims=True)
    y = np.where(un > 1e-12, u / np.where(un > 1e-12, un, 1.0), alt)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


def orthonormalize(m: np.ndarray) -> np.ndarray:
    """Nearest rotation matrices ``(..., 3, 3)`` (polar decomposition via SVD, det +1)."""
    u, _, vt = np.linalg.svd(np.asarray(m, dtype=np.float64))
    d = np.sign(np.linalg.det(u @ vt))
    d = np.where(d == 0, 1.0, d)
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt

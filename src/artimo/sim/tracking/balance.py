"""Root wrenches of the tracker: the balance controller through the stance legs and the root assist.

* :func:`support_forces`: virtual-model support and balance as generalized forces on the hinges
  (``qfrc_bias - sum_c J_c^T f_c`` plus ``sum_c (J_root - J_c)^T w / n`` over the soles in contact).
* :func:`balance_wrench`: the PD wrench on the root pose error that the stance legs produce.
* :func:`assist_wrench`: the external, capped root assist (residual force control).
* :func:`capped_residual`: the assist from the root residual the floor cannot supply, capped.
* :func:`inverse_feedforward`: ``mj_inverse`` hinge torques of a reference.
"""

from __future__ import annotations

import math
from typing import TypeVar

import mujoco
import numpy as np

from artimo.sim.constants import FREE_DOFS, GRAVITY, ROOT_QUAT
from artimo.sim.humanoid.model import Humanoid
from artimo.sim.tracking.config import AssistConfig, TrackConfig
from artimo.sim.tracking.rotation_error import quat_error

_F = TypeVar("_F", float, np.ndarray)  # a float, or an array of them elementwise

_MINVAL = 1e-15  # MuJoCo's mjMINVAL: below it mju_normalize3 gives the x axis

__all__ = ["assist_wrench", "balance_wrench", "capped_residual", "inverse_feedforward", "support_forces"]


def support_forces(model: mujoco.MjModel, data: mujoco.MjData, humanoid: Humanoid, jac: np.ndarray,
             jacr: np.ndarray, weight: float, balance: np.ndarray | None, support_scale: float,
             toe_scale: float = 1.0, free_fall: bool = False) -> np.ndarray:
    """Generalized forces (nv,) of the support and balance feed-forward (hinge entries are used).

    Support: ``qfrc_bias - sum_c J_c^T (0, 0, weight / n)`` over the n soles touching the floor.
    Balance: ``sum_c (J_root - J_c)^T (wrench / n)``, internal between the root and the soles.
    With no sole touching and ``free_fall``, the hinges get the forces that keep their accelerations
    at zero while the root moves freely, ``bias_h - M_hr M_rr^-1 bias_r`` (in flight the body falls
    as a whole: holding a leg up against gravity, as ``qfrc_bias`` alone would, flings it up).
    """
    tau = support_scale * data.qfrc_bias
    touching = []
    for i in range(data.ncon):
        con = data.contact[i]
        g = con.geom2 if con.geom1 == 0 else con.geom1 if con.geom2 == 0 else -1  # geom 0 is the floor
        if g in humanoid.foot_geoms and g not in touching:
            touching.append(int(g))
    if not touching:
        if free_fall and support_scale:
            M = np.zeros((model.nv, model.nv))
            mujoco.mj_fullM(model, data, M)
            b = data.qfrc_bias
            tau = support_scale * (b - M[:, :FREE_DOFS] @ np.linalg.solve(M[:FREE_DOFS, :FREE_DOFS], b[:FREE_DOFS]))
            tau[:FREE_DOFS] = 0.0
        return tau
    n = len(touching)
    if balance is not None:
        root = int(humanoid.body_ids[humanoid.root])
        mujoco.mj_jacBody(model, data, jac, jacr, root)
        jp_root, jr_root = jac.copy(), jacr.copy()
    for g in touching:
        mujoco.mj_jacGeom(model, data, jac, jacr, g)
        if support_scale and weight > 0:
            tau = tau - support_scale * jac[2] * (weight / n)
        if balance is not None:
            tau = tau + (jp_root - jac).T @ (balance[0:3] / n) + (jr_root - jacr).T @ (balance[3:6] / n)
    if toe_scale != 1.0:
        tau[humanoid.toe_dofs] *= toe_scale
    return tau


def balance_wrench(data: mujoco.MjData, q_ref: np.ndarray, v_ref: np.ndarray, m: float, inertia: float,
                    config: TrackConfig, tmax: float) -> np.ndarray:
    """The balance controller's wrench on the root (world): horizontal force N, torque N m."""
    q = data.qpos
    v = data.qvel
    out = np.zeros(6)
    out[0:2] = m * (config.balance_kp * (q_ref[0:2] - q[0:2]) + config.balance_kd * (v_ref[0:2] - v[0:2]))
    out[2] = (
        m * config.balance_vertical * (config.balance_kp * (q_ref[2] - q[2]) + config.balance_kd * (v_ref[2] - v[2]))
    )
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, q[ROOT_QUAT])
    Rr = np.empty(9)
    mujoco.mju_quat2Mat(Rr, q_ref[ROOT_QUAT])
    w = R.reshape(3, 3) @ v[3:6]
    w_ref = Rr.reshape(3, 3) @ v_ref[3:6]
    torque = inertia * (
        config.balance_kp_rot * quat_error(q_ref[ROOT_QUAT], q[ROOT_QUAT]) + config.balance_kd_rot * (w_ref - w)
    )
    nrm = np.linalg.norm(torque)
    if nrm > tmax:
        torque *= tmax / nrm
    out[3:6] = torque
    return out


def assist_wrench(data: mujoco.MjData, q_ref: np.ndarray, v_ref: np.ndarray, m: float, inertia: float,
            ac: AssistConfig, fmax: float, tmax: float) -> np.ndarray:
    """The capped root wrench (force world N, torque world N m) from the root pose error."""
    q = data.qpos
    v = data.qvel
    force = m * (ac.kp * (q_ref[0:3] - q[0:3]) + ac.kd * (v_ref[0:3] - v[0:3]))
    if ac.vertical_only:
        force[0:2] = 0.0
    n = float(np.linalg.norm(force))
    if ac.deadband > 0:  # only what exceeds the deadband: small errors are the balance controller's
        db = ac.deadband * m * GRAVITY
        force *= max(0.0, n - db) / max(n, 1e-12)
        n = max(0.0, n - db)
    if n > fmax:
        force *= fmax / n
    # angular velocities of the free joint are in the body frame: rotate to world
    R9 = np.empty(9)
    mujoco.mju_quat2Mat(R9, q[ROOT_QUAT])
    R = R9.reshape(3, 3)
    Rr = np.empty(9)
    mujoco.mju_quat2Mat(Rr, q_ref[ROOT_QUAT])
    w = R @ v[3:6]
    w_ref = Rr.reshape(3, 3) @ v_ref[3:6]
    torque = inertia * (ac.kp_rot * quat_error(q_ref[ROOT_QUAT], q[ROOT_QUAT]) + ac.kd_rot * (w_ref - w))
    n = float(np.linalg.norm(torque))
    if n > tmax:
        torque *= tmax / n
    out = np.empty(6)
    out[0:3] = force
    out[3:6] = torque
    return out


def _quat2mat(w: _F, x: _F, y: _F, z: _F) -> list[_F]:
    """:func:`mujoco.mju_quat2Mat` in Python floats (the same products and sums, so the same bits): the
    rotation matrix (9,) row-major of the unit quaternion ``w, x, y, z``; or of many, elementwise on arrays
    (S,) of their components (the same operations, the same bits)."""
    q00, q01, q02, q03 = w * w, w * x, w * y, w * z
    q11, q12, q13, q22, q23, q33 = x * x, x * y, x * z, y * y, y * z, z * z
    return [(q00 - q22) + (q11 - q33), 2 * (q12 - q03), 2 * (q13 + q02),
            2 * (q12 + q03), (q00 + q22) + (-q11 - q33), 2 * (q23 - q01),
            2 * (q13 - q02), 2 * (q23 + q01), (q00 - q22) + (-q11 + q33)]


def _quat_error(r: list[float], q: list[float]) -> tuple[float, float, float]:
    """:func:`artimo.sim.tracking.rotation_error.quat_error` of the quaternions ``r`` and ``q`` (4 floats
    each, w x y z) in Python floats: ``mju_negQuat``, ``mju_mulQuat``, the flip and ``mju_quat2Vel``
    with the same operations in the same order, so the same bits (tested against it)."""
    a0, a1, a2, a3 = r
    b0, b1, b2, b3 = q[0], -q[1], -q[2], -q[3]
    e0 = (a0 * b0 - a1 * b1) + (-a2 * b2 - a3 * b3)
    e1 = (a0 * b1 + a1 * b0) + (a2 * b3 - a3 * b2)
    e2 = (a0 * b2 - a1 * b3) + (a2 * b0 + a3 * b1)
    e3 = (a0 * b3 + a1 * b2) + (-a2 * b1 + a3 * b0)
    if e0 < 0:
        e0, e1, e2, e3 = -e0, -e1, -e2, -e3
    norm = math.sqrt(e1 * e1 + e2 * e2 + e3 * e3)
    if norm < _MINVAL:
        x, y, z = 1.0, 0.0, 0.0
    else:
        inv = 1 / norm
        x, y, z = e1 * inv, e2 * inv, e3 * inv
    speed = 2 * math.atan2(norm, e0)
    if speed > math.pi:
        speed -= 2 * math.pi
    return x * speed, y * speed, z * speed


def _capped(x: float, y: float, z: float, cap: float) -> tuple[float, float, float]:
    """The 3-vector ``x, y, z`` scaled down to norm ``cap`` where it is longer."""
    n = math.sqrt(x * x + y * y + z * z)
    if n > cap:
        c = cap / n
        return x * c, y * c, z * c
    return x, y, z


def capped_residual(resid: np.ndarray, fmax: float, tmax: float, R: np.ndarray) -> np.ndarray:
    """The assist from a root residual (6,): (9,) = capped force (world), torque (world), torque (body).

    Args:
        resid: (6,) generalized root force, N (world) then N m (body frame).
        fmax, tmax: caps on the force's and the torque's norms, N and N m.
        R: (3, 3) the root's orientation (body to world).
    """
    r = resid.tolist() if isinstance(resid, np.ndarray) else list(resid)
    # the two caps in Python floats (t.dot(t)'s sum in its order, the same scaling): the same bits as
    # in numpy, without a microsecond of call overhead per 3-vector
    out = np.array(_capped(r[0], r[1], r[2], fmax) + (0.0, 0.0, 0.0) + _capped(r[3], r[4], r[5], tmax))
    out[3:6] = R @ out[6:9]
    return out


def inverse_feedforward(humanoid: Humanoid, qpos: np.ndarray, qvel: np.ndarray, qacc: np.ndarray) -> np.ndarray:
    """(F, nv) hinge torques from ``mj_inverse`` at the reference states (F, nq), (F, nv), (F, nv), with
    the reference's own contacts; the root part is zeroed."""
    model = humanoid.model
    data = mujoco.MjData(model)
    out = np.zeros((qpos.shape[0], model.nv))
    for f in range(qpos.shape[0]):
        data.qpos[:] = qpos[f]
        data.qvel[:] = qvel[f]
        data.qacc[:] = qacc[f]
        mujoco.mj_inverse(model, data)
        out[f] = data.qfrc_inverse
    out[:, :FREE_DOFS] = 0.0
    return out

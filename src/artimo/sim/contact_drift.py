"""The velocity-product acceleration that MuJoCo's contact rows leave out, put back.

MuJoCo solves each contact row for an acceleration ``a = J qacc`` that meets its reference
``aref = -b v - k r`` (``v = J qvel``; friction rows have no ``k r``). But the row's velocity one step
later is ``J' qvel'``, and ``J`` changes as the body moves: the true acceleration of the contact point is
``J qacc + Jdot qdot``. The second term, the velocity product (centripetal and Coriolis accelerations
along the chain from the free root to the foot), is left out, so every step a planted foot picks up
``dt Jdot qdot`` of slip that the next step's ``-b v`` only partly removes: it creeps at about
``|Jdot qdot| / b`` however far inside its friction cone. On a real walk ``Jdot qdot`` was 1.0 m/s^2 on
the loaded sole corners; on a run's push-off 15-50 m/s^2, so the soles slid at 50-90 mm/s with a
tangential force of 0.4-0.5 times the normal one.

:func:`add_velocity_product` subtracts each contact row's velocity-product term from ``efc_aref``
between :func:`mujoco.mj_step1` and :func:`mujoco.mj_step2` (:func:`step`), so the solver aims the full
acceleration, not only ``J qacc``, at the reference. Nothing else changes: the forces stay in their
friction cones and the normal rows keep their stiffness.
"""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["add_velocity_product", "point_bias_acceleration", "step"]


def point_bias_acceleration(model: mujoco.MjModel, data: mujoco.MjData, bodies: np.ndarray,
                            points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The accelerations of body-fixed points at zero joint acceleration, world frame.

    Needs ``data.cacc`` from :func:`mujoco.mj_rnePostConstraint` with ``qacc = 0`` (so it holds the
    velocity products ``cdof_dot qvel`` summed down the tree, plus ``-gravity`` from the world) and the
    positions and velocities of the current state (:func:`mujoco.mj_step1`).

    Args:
        bodies: (N,) body ids.
        points: (N, 3) world positions, m.

    Returns:
        linear (N, 3) m/s^2 (the classical acceleration of each point, ``-gravity`` included) and
        angular (N, 3) rad/s^2.
    """
    c = data.subtree_com[model.body_rootid[bodies]]  # (N, 3) where cvel and cacc are expressed
    r = points - c  # (N, 3)
    cacc, cvel = data.cacc[bodies], data.cvel[bodies]  # (N, 6) each: angular, linear
    w = cvel[:, :3]
    v = cvel[:, 3:] + np.cross(w, r)
    return cacc[:, 3:] + np.cross(cacc[:, :3], r) + np.cross(w, v), cacc[:, :3].copy()


def add_velocity_product(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Subtract every active contact row's velocity-product acceleration from ``data.efc_aref``.

    Call after :func:`mujoco.mj_step1` and before :func:`mujoco.mj_step2`. Elliptic cones: rows along
    the contact frame (normal, two tangents, then torsion and rolling about the frame's axes); pyramidal
    cones: the edge rows ``n +- mu_k d_k``. ``data.qacc`` is left as it was.
    """
    n = data.ncon
    if n == 0:
        return
    qacc = data.qacc.copy()
    data.qacc[:] = 0.0
    mujoco.mj_rnePostConstraint(model, data)
    data.qacc[:] = qacc
    con = data.contact
    adr = np.asarray(con.efc_address)
    active = adr >= 0
    if not active.any():
        return
    geoms = np.asarray(con.geom)[active]  # (N, 2)
    pos = np.asarray(con.pos)[active]  # (N, 3)
    frame = np.asarray(con.frame)[active].reshape(-1, 3, 3)  # (N, 3, 3): rows normal, tangent 1, tangent 2
    dim = np.asarray(con.dim)[active]
    mu = np.asarray(con.friction)[active]  # (N, 5)
    adr = adr[active]
    b = model.geom_bodyid[geoms]  # (N, 2)
    lin, ang = point_bias_acceleration(model, data, b.reshape(-1), np.repeat(pos, 2, axis=0))
    lin, ang = lin.reshape(-1, 2, 3), ang.reshape(-1, 2, 3)
    # rows measure geom 2 relative to geom 1 (the normal points from 1 to 2); gravity cancels
    d_lin = np.einsum("nij,nj->ni", frame, lin[:, 1] - lin[:, 0])  # (N, 3)
    d_ang = np.einsum("nij,nj->ni", frame, ang[:, 1] - ang[:, 0])
    along = np.concatenate([d_lin, d_ang[:, :1], d_ang[:, 1:]], axis=1)  # (N, 6): n, t1, t2, spin, roll 1, roll 2
    elliptic = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    aref = data.efc_aref
    for m in np.unique(dim):
        sel = dim == m
        a, base = along[sel], adr[sel]
        if elliptic or m == 1:  # rows along n, t1, t2, ...
            aref[base[:, None] + np.arange(m)] -= a[:, :m]
        else:  # pyramid edges n + mu_j d_j, n - mu_j d_j
            j = np.arange(m - 1)
            edge = mu[sel][:, : m - 1] * a[:, 1:m]  # (N, m-1)
            aref[base[:, None] + 2 * j] -= a[:, :1] + edge
            aref[base[:, None] + 2 * j + 1] -= a[:, :1] - edge

def step(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """One :func:`mujoco.mj_step` whose contact rows include their velocity-product acceleration.

    Not for the RK4 integrator (it cannot be split into ``mj_step1`` and ``mj_step2``).
    """
    mujoco.mj_step1(model, data)
    add_velocity_product(model, data)
    mujoco.mj_step2(model, data)

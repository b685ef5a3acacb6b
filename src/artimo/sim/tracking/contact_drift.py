"""The velocity-product acceleration that MuJoCo's contact rows leave out, put back.

MuJoCo solves each contact row for an acceleration ``a = J qacc`` that meets its reference
``aref = -b v - k r`` (``v = J qvel``; friction rows have no ``k r``). But the row's velocity one step
later is ``J' qvel'``, and ``J`` changes as the body moves: the true acceleration of the contact point is
``J qacc + Jdot qdot``. The second term, the velocity product (centripetal and Coriolis accelerations
along the chain from the free root to the foot), is left out, so every step a planted foot picks up
``dt Jdot qdot`` of slip that the next step's ``-b v`` only partly removes: it creeps at about
``|Jdot qdot| / b`` however far inside its friction cone. On a real walk ``Jdot qdot`` was 1.0 m/s^2 on
the loaded sole corners; on a run's push-off (``run_active_001``) the soles slid at 50-90 mm/s with a
tangential force of 0.4-0.5 times the normal one, which at the soles' ``b`` of 263/s (8 ms) takes
13-24 m/s^2 of velocity product. With it put back, the runs' skating fell by a fifth to a quarter.

:func:`add_velocity_product` subtracts each contact row's velocity-product term from ``efc_aref``
between :func:`mujoco.mj_step1` and :func:`mujoco.mj_step2` (:func:`step`), so the solver aims the full
acceleration, not only ``J qacc``, at the reference. Nothing else changes: the forces stay in their
friction cones and the normal rows keep their stiffness. :class:`VelocityProduct` is the same
correction from MuJoCo's ``Jdot`` in fewer numpy operations (the tracker's 480 Hz loop uses it:
``docs/tuning.md#physics-speed``).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

__all__ = ["VelocityProduct", "add_velocity_product", "point_bias_acceleration", "step"]


#: (9, 3): the flattened outer product ``a b^T`` (N, 9) times this is ``a x b`` (N, 3), in one matmul
_CROSS: np.ndarray = np.zeros((3, 3, 3))
_CROSS[1, 2, 0] = _CROSS[2, 0, 1] = _CROSS[0, 1, 2] = 1.0
_CROSS[2, 1, 0] = _CROSS[0, 2, 1] = _CROSS[1, 0, 2] = -1.0
_CROSS = _CROSS.reshape(9, 3)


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
    r = points - data.subtree_com[model.body_rootid[bodies]]  # (N, 3) from where cvel and cacc are expressed
    cacc, cvel = data.cacc[bodies], data.cvel[bodies]  # (N, 6) each: angular, linear
    w, alpha = cvel[:, :3], cacc[:, :3]
    # spatial to classical: a + alpha x r + w x (v + w x r), with w x (w x r) = w (w . r) - r |w|^2
    wr = np.sum(w * r, axis=1, keepdims=True)
    ww = np.sum(w * w, axis=1, keepdims=True)
    outer = alpha[:, :, None] * r[:, None, :] + w[:, :, None] * cvel[:, None, 3:]  # (N, 3, 3)
    lin = cacc[:, 3:] + outer.reshape(-1, 9) @ _CROSS + w * wr - r * ww  # alpha x r + w x v: one matmul
    return lin, alpha  # alpha: a fancy-indexed copy of data.cacc


def add_velocity_product(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Subtract every active contact row's velocity-product acceleration from ``data.efc_aref``.

    Call after :func:`mujoco.mj_step1` and before :func:`mujoco.mj_step2`. Elliptic cones: rows along
    the contact frame (normal, two tangents, then torsion and rolling about the frame's axes); pyramidal
    cones: the edge rows ``n +- mu_k d_k``. ``data.qacc`` is left as it was.
    """
    if data.ncon == 0:
        return
    con = data.contact
    adr = con.efc_address
    active = adr >= 0
    every = bool(active.all())
    if not every:
        if not active.any():
            return
        adr = adr[active]
    qacc = data.qacc.copy()
    data.qacc[:] = 0.0
    mujoco.mj_rnePostConstraint(model, data)
    data.qacc[:] = qacc
    geoms, pos, frame, dim = con.geom, con.pos, con.frame, con.dim
    if not every:
        geoms, pos, frame, dim = geoms[active], pos[active], frame[active], dim[active]
    frame = frame.reshape(-1, 3, 3)  # rows: normal, tangent 1, tangent 2
    n = len(adr)
    b = model.geom_bodyid[geoms]  # (N, 2)
    lin, ang = point_bias_acceleration(model, data, b.T.reshape(-1), np.concatenate([pos, pos]))
    # rows measure geom 2 relative to geom 1 (the normal points from 1 to 2); gravity cancels
    d_lin = (frame @ (lin[n:] - lin[:n])[:, :, None])[:, :, 0]  # (N, 3)
    d_ang = (frame @ (ang[n:] - ang[:n])[:, :, None])[:, :, 0]
    along = np.concatenate([d_lin, d_ang], axis=1)  # (N, 6): n, t1, t2, spin, roll 1, roll 2
    elliptic = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    aref = data.efc_aref
    for m in ((int(dim[0]),) if (dim == dim[0]).all() else np.unique(dim).tolist()):
        sel = dim == m
        a, base = along[sel], adr[sel]
        if elliptic or m == 1:  # rows along n, t1, t2, ...
            aref[base[:, None] + np.arange(m)] -= a[:, :m]
        else:  # pyramid edges n + mu_j d_j, n - mu_j d_j
            j = np.arange(m - 1)
            edge = (con.friction if every else con.friction[active])[sel][:, : m - 1] * a[:, 1:m]  # (N, m-1)
            aref[base[:, None] + 2 * j] -= a[:, :1] + edge
            aref[base[:, None] + 2 * j + 1] -= a[:, :1] - edge


def step(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """One :func:`mujoco.mj_step` whose contact rows include their velocity-product acceleration.

    Not for the RK4 integrator (it cannot be split into ``mj_step1`` and ``mj_step2``).
    """
    mujoco.mj_step1(model, data)
    add_velocity_product(model, data)
    mujoco.mj_step2(model, data)


class VelocityProduct:
    """:func:`add_velocity_product` for one model, in fewer numpy operations: each active contact's
    ``Jdot`` from MuJoCo's :func:`mujoco.mj_jacDot` at the contact point (the geom-2 body's, less the
    geom-1 body's unless that is the world), all of them times ``qvel`` in one product, then the
    contact frames. The same accelerations as :func:`point_bias_acceleration`'s to rounding (1e-14 m/s^2
    on a walk), not bit for bit; no :func:`mujoco.mj_rnePostConstraint` and no ``qacc`` swap.
    ``docs/tuning.md#physics-speed`` has the timings.

    Args:
        model: the compiled model whose data it corrects.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self._elliptic = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        self._geom_body = model.geom_bodyid.tolist()
        self._rows = [np.arange(m) for m in range(7)]
        self._one = (np.zeros((3, model.nv)), np.zeros((3, model.nv)))  # the geom-1 body's Jdot
        self._nv = model.nv
        self._grow(0)

    def _grow(self, n: int) -> None:
        """Per-contact Jdot buffers for ``n`` contacts: contiguous (N, 3, nv) each, so that the first
        ``n`` of them are one (3n, nv) matrix without a copy, and their per-contact views."""
        self._jp, self._jr = np.zeros((n, 3, self._nv)), np.zeros((n, 3, self._nv))
        self._views = [(self._jp[k], self._jr[k]) for k in range(n)]
        self._fast: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}

    def _fast_buffers(self, n: int, m: int) -> tuple[np.ndarray, ...]:
        """The buffers and views of :meth:`__call__`'s usual case for ``n`` contacts of dimension ``m`` (1 or 3):
        the first ``n`` Jdot as one (3n, nv) matrix, ``Jdot qdot`` (n, 3, 1) and flat, the rows' accelerations
        (n, 3, 1) and those of the rows (the normal's alone for ``m = 1``), and for pyramids the edge rows
        (n, m - 1, 2) with their views."""
        out = self._fast.get((n, m))
        if out is None:
            v, a = np.zeros((n, 3, 1)), np.zeros((n, 3, 1))
            a2 = a[:, :, 0]
            both = np.zeros((n, max(m - 1, 1), 2))
            out = self._fast[(n, m)] = (self._jp[:n].reshape(3 * n, self._nv), v, v.reshape(-1), a,
                                        a[:, 0, 0] if m == 1 else a.reshape(-1), a2[:, :1], a2[:, 1:m],
                                        both[:, :, 0], both[:, :, 1], both.reshape(-1))
        return out

    def __call__(self, data: mujoco.MjData) -> None:
        """Subtract every active contact row's velocity-product acceleration from ``data.efc_aref``
        (between :func:`mujoco.mj_step1` and :func:`mujoco.mj_step2`); ``data`` is otherwise left alone."""
        n = data.ncon
        if n == 0:
            return
        con = data.contact
        adr = con.efc_address.tolist()
        dims = con.dim.tolist()
        m = dims[0]
        rows = m if self._elliptic or m == 1 else 2 * (m - 1)
        a0 = adr[0]
        # the usual case: every contact active, of one dimension without torsion or rolling, its rows one
        # after the other (MuJoCo's layout); else the general path
        if m > 3 or a0 < 0 or dims.count(m) != n or adr != list(range(a0, a0 + n * rows, rows)):
            self._general(data, con, adr, dims)
            return
        if len(self._views) < n:
            self._grow(max(n, 2 * len(self._views)))
        bufs = self._fast.get((n, m)) or self._fast_buffers(n, m)
        jp_n, v, v_flat, a, a_rows, a_n, a_t, plus, minus, both_flat = bufs
        views, p1, body, model = self._views, self._one[0], self._geom_body, self.model
        geom, pos = con.geom.tolist(), con.pos
        for k in range(n):
            g1, g2 = geom[k]
            jp = views[k][0]
            mujoco.mj_jacDot(model, data, jp, None, pos[k], body[g2])
            b1 = body[g1]
            if b1:  # rows measure geom 2 relative to geom 1
                mujoco.mj_jacDot(model, data, p1, None, pos[k], b1)
                jp -= p1
        np.dot(jp_n, data.qvel, out=v_flat)  # np.dot: matmul's bits (gemv) with less of the ufunc machinery
        np.matmul(con.frame.reshape(n, 3, 3), v, out=a)  # rows: normal, tangent 1, tangent 2
        aref = data.efc_aref
        if rows == m:  # rows along n, t1, t2
            aref[a0:a0 + n * m] -= a_rows
            return
        edge = con.friction[:, : m - 1] * a_t  # pyramid edges n + mu_j d_j, n - mu_j d_j
        np.add(a_n, edge, out=plus)
        np.subtract(a_n, edge, out=minus)
        aref[a0:a0 + n * rows] -= both_flat

    def _general(self, data: mujoco.MjData, con: Any, adr: list[int], dims_all: list[int]) -> None:
        """:meth:`__call__` for any contacts: inactive ones, several dimensions, torsion and rolling rows."""
        every = min(adr) >= 0
        act = list(range(len(adr))) if every else [i for i, a in enumerate(adr) if a >= 0]
        if not act:
            return
        n = len(act)
        dims = dims_all if every else [dims_all[i] for i in act]
        top = max(dims)
        angular = top > 3  # torsion and rolling rows need the angular part
        if len(self._views) < n:
            self._grow(max(n, 2 * len(self._views)))
        views, (p1, r1) = self._views, self._one
        geom, pos, model, body = con.geom.tolist(), con.pos, self.model, self._geom_body
        for k, i in enumerate(act):
            b1, b2 = body[geom[i][0]], body[geom[i][1]]
            jp, jr = views[k]
            mujoco.mj_jacDot(model, data, jp, jr if angular else None, pos[i], b2)
            if b1:  # rows measure geom 2 relative to geom 1
                mujoco.mj_jacDot(model, data, p1, r1 if angular else None, pos[i], b1)
                jp -= p1
                if angular:
                    jr -= r1
        qvel = data.qvel
        frame = (con.frame if every else con.frame[act]).reshape(-1, 3, 3)  # rows: normal, tangent 1, tangent 2
        along = (frame @ (self._jp[:n].reshape(3 * n, -1) @ qvel).reshape(n, 3, 1))[:, :, 0]  # (N, 3)
        if angular:
            d_ang = (frame @ (self._jr[:n].reshape(3 * n, -1) @ qvel).reshape(n, 3, 1))[:, :, 0]
            along = np.concatenate([along, d_ang], axis=1)  # n, t1, t2, spin, roll 1, roll 2
        base = adr if every else [adr[i] for i in act]
        aref = data.efc_aref
        friction = None if self._elliptic else con.friction if every else con.friction[act]  # pyramids only
        if min(dims) == top:
            self._rows_of(aref, along, base, top, friction)
            return
        dim = np.array(dims)
        base_a = np.array(base)
        for m in sorted(set(dims)):
            sel = dim == m
            self._rows_of(aref, along[sel], base_a[sel].tolist(), m, None if friction is None else friction[sel])

    def _rows_of(self, aref: np.ndarray, a: np.ndarray, base: list[int], m: int, friction: np.ndarray | None
                 ) -> None:
        """Subtract the accelerations ``a`` (N, >= m) of N contacts of dimension ``m`` from their rows
        (``base``: each contact's first row); where the contacts' rows follow each other, as MuJoCo lays
        them out, as one slice."""
        rows = m if self._elliptic or m == 1 else 2 * (m - 1)
        n, a0 = len(base), base[0]
        if base == list(range(a0, a0 + n * rows, rows)):  # the same differences, on a slice
            if rows == m:
                aref[a0:a0 + n * m] -= a[:, :m].reshape(-1) if a.shape[1] != m else a.reshape(-1)
                return
            assert friction is not None  # pyramids have their friction
            edge = friction[:, : m - 1] * a[:, 1:m]  # pyramid edges n + mu_j d_j, n - mu_j d_j
            both = np.empty((n, m - 1, 2))
            np.add(a[:, :1], edge, out=both[:, :, 0])
            np.subtract(a[:, :1], edge, out=both[:, :, 1])
            aref[a0:a0 + n * rows] -= both.reshape(-1)
            return
        b = np.array(base)
        if rows == m:  # rows along n, t1, t2, ...
            aref[b[:, None] + self._rows[m]] -= a[:, :m]
            return
        j = self._rows[m - 1]  # pyramid edges n + mu_j d_j, n - mu_j d_j
        assert friction is not None
        edge = friction[:, : m - 1] * a[:, 1:m]
        aref[b[:, None] + 2 * j] -= a[:, :1] + edge
        aref[b[:, None] + 2 * j + 1] -= a[:, :1] - edge

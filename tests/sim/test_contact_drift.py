"""The velocity-product acceleration of contact points: the bias acceleration of body-fixed points against
finite differences of ``J(q) qdot``, the contact rows' geometry against MuJoCo's own ``efc_vel``, and the
shift of each row's reference acceleration."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from artimo.sim.tracking import contact_drift


def _pendulum(cone: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A 1 m rod on a free joint with a box foot hinged under it, the foot flat on the floor, the rod
    leaning 0.2 rad and swinging, a little into its fall (so every velocity is non-zero)."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 1 / 480
    spec.option.cone = cone
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1])
    rod = spec.worldbody.add_body(name="rod")
    rod.add_freejoint()
    rod.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, -0.5, 0, 0, 0.5], size=[0.03, 0, 0], mass=10.0,
                 contype=0, conaffinity=0)
    foot = rod.add_body(name="foot", pos=[0, 0, -0.5])
    foot.add_joint(name="ankle", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
    foot.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.05, 0.02], pos=[0, 0, -0.02], mass=1.0)
    model = spec.compile()
    data = mujoco.MjData(model)
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, [0.0, 1.0, 0.0], 0.2)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, quat)
    data.qpos[:3] = np.array([0.0, 0.0, 0.04]) - R.reshape(3, 3) @ [0.0, 0.0, -0.5]
    data.qpos[3:7] = quat
    data.qpos[7] = -0.2
    data.qvel[:] = [0.02, -0.01, 0.03, 0.3, 0.8, -0.2, -0.5]  # and a twist, so no term vanishes by symmetry
    for _ in range(60):
        mujoco.mj_step(model, data)
    return model, data


def _point_velocity(model, data, qpos, body, local) -> np.ndarray:
    """World velocity (3,) of the point ``local`` (body frame) of ``body`` at ``qpos``, with ``data.qvel``."""
    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(model, d)
    mujoco.mj_comPos(model, d)
    p = d.xpos[body] + d.xmat[body].reshape(3, 3) @ local
    jac = np.zeros((3, model.nv))
    mujoco.mj_jac(model, d, jac, None, p, body)
    return jac @ data.qvel


def test_bias_acceleration_of_a_body_point_is_jdot_qdot() -> None:
    model, data = _pendulum(mujoco.mjtCone.mjCONE_ELLIPTIC)
    mujoco.mj_step1(model, data)
    data.qacc[:] = 0.0
    mujoco.mj_rnePostConstraint(model, data)
    foot = model.body("foot").id
    rng = np.random.default_rng(0)
    locals_ = rng.uniform(-0.1, 0.1, (5, 3))
    points = data.xpos[foot] + locals_ @ data.xmat[foot].reshape(3, 3).T
    lin, ang = contact_drift.point_bias_acceleration(model, data, np.full(5, foot), points)
    eps = 1e-6
    qp, qm = data.qpos.copy(), data.qpos.copy()
    mujoco.mj_integratePos(model, qp, data.qvel, eps)
    mujoco.mj_integratePos(model, qm, data.qvel, -eps)
    for k in range(5):
        fd = (
            _point_velocity(model, data, qp, foot, locals_[k]) - _point_velocity(model, data, qm, foot, locals_[k])
        ) / (2 * eps)
        np.testing.assert_allclose(lin[k] + model.opt.gravity, fd, atol=1e-6)  # less the world's -gravity
        assert np.linalg.norm(fd) > 0.05
    # the angular part: the derivative of the body's angular velocity at qacc = 0
    jr = np.zeros((3, model.nv))

    def omega(q):
        d = mujoco.MjData(model)
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        mujoco.mj_comPos(model, d)
        mujoco.mj_jacBody(model, d, None, jr, foot)
        return jr @ data.qvel

    np.testing.assert_allclose(ang[0], (omega(qp) - omega(qm)) / (2 * eps), atol=1e-6)


@pytest.mark.parametrize("cone", [mujoco.mjtCone.mjCONE_ELLIPTIC, mujoco.mjtCone.mjCONE_PYRAMIDAL])
def test_rows_shift_by_their_own_velocity_product(cone: int) -> None:
    """Each row's reference acceleration falls by the row's ``Jdot qdot``: the finite difference of the
    row's velocity ``e . v`` (``e`` the row direction, ``v`` the contact point's velocity on the foot)."""
    model, data = _pendulum(cone)
    mujoco.mj_step1(model, data)
    assert data.ncon >= 2  # the foot on an edge or flat
    before = data.efc_aref.copy()
    contact_drift.add_velocity_product(model, data)
    shift = data.efc_aref - before
    foot = model.body("foot").id
    eps = 1e-6
    qp, qm = data.qpos.copy(), data.qpos.copy()
    mujoco.mj_integratePos(model, qp, data.qvel, eps)
    mujoco.mj_integratePos(model, qm, data.qvel, -eps)
    R, x = data.xmat[foot].reshape(3, 3), data.xpos[foot]
    for i in range(data.ncon):
        con = data.contact[i]
        assert model.geom_bodyid[con.geom[1]] == foot and model.geom_bodyid[con.geom[0]] == 0
        local = R.T @ (con.pos - x)
        v = _point_velocity(model, data, data.qpos, foot, local)
        acc = (_point_velocity(model, data, qp, foot, local) - _point_velocity(model, data, qm, foot, local)) / (
            2 * eps
        )
        n, t1, t2 = con.frame.reshape(3, 3)
        mu = con.friction[0]
        dirs = (
            [n, t1, t2]
            if cone == mujoco.mjtCone.mjCONE_ELLIPTIC
            else [n + mu * t1, n - mu * t1, n + mu * t2, n - mu * t2]
        )
        rows = slice(con.efc_address, con.efc_address + len(dirs))
        # the directions are MuJoCo's rows: they give its own row velocities
        np.testing.assert_allclose(data.efc_vel[rows], [e @ v for e in dirs], atol=1e-12)
        np.testing.assert_allclose(shift[rows], [-(e @ acc) for e in dirs], atol=1e-6)
    assert np.abs(shift).max() > 1e-2
    # qacc is left as it was, and the step runs on
    contact_drift.step(model, data)
    assert np.all(np.isfinite(data.qpos))


def test_without_contacts_nothing_changes() -> None:
    model, data = _pendulum(mujoco.mjtCone.mjCONE_ELLIPTIC)
    data.qpos[2] += 0.5  # lifted clear of the floor
    mujoco.mj_step1(model, data)
    assert data.ncon == 0
    qacc = data.qacc.copy()
    contact_drift.add_velocity_product(model, data)
    np.testing.assert_array_equal(data.qacc, qacc)


def _two_bodies_on_the_floor(cone: int, condim: int, load_condim: int | None = None
                             ) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The pendulum's world, plus a free box resting on the foot (a contact whose geom 1 is not the
    world's), all with ``condim`` (6: torsion and rolling rows too), the box with ``load_condim`` if given."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 1 / 480
    spec.option.cone = cone
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1], condim=condim)
    rod = spec.worldbody.add_body(name="rod")
    rod.add_freejoint()
    rod.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, -0.5, 0, 0, 0.5], size=[0.03, 0, 0], mass=10.0,
                 contype=0, conaffinity=0)
    foot = rod.add_body(name="foot", pos=[0, 0, -0.5])
    foot.add_joint(name="ankle", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
    foot.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.05, 0.02], pos=[0, 0, -0.02], mass=1.0, condim=condim)
    load = spec.worldbody.add_body(name="load", pos=[0.03, 0.0, 0.0699])
    load.add_freejoint()
    load.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03, 0.03, 0.03], mass=0.5,
                  condim=condim if load_condim is None else load_condim)
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:3] = [0.0, 0.0, 0.54]
    data.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
    data.qvel[:7] = [0.02, -0.01, 0.03, 0.3, 0.8, -0.2, -0.5]
    data.qvel[7:] = [0.1, 0.05, 0.0, 0.4, -0.3, 0.6]
    for _ in range(10):
        mujoco.mj_step(model, data)
    return model, data


@pytest.mark.parametrize("cone", [mujoco.mjtCone.mjCONE_ELLIPTIC, mujoco.mjtCone.mjCONE_PYRAMIDAL])
@pytest.mark.parametrize(("condim", "load_condim"), [(1, None), (3, None), (6, None), (3, 6)])
def test_velocity_product_from_jacdot_is_the_reference_correction(cone: int, condim: int,
                                                                   load_condim: int | None) -> None:
    """The tracker's :class:`VelocityProduct` (MuJoCo's ``Jdot`` at the contact points) shifts every row as
    :func:`add_velocity_product` (``cacc`` at ``qacc = 0``) does: normal, friction, torsion and rolling rows,
    elliptic and pyramidal, a foot on the world's floor and a box on the foot (geom 1 not the world's), and
    contacts of two dimensions at once (their rows no longer one run per dimension)."""
    model, data = _two_bodies_on_the_floor(cone, condim, load_condim)
    mujoco.mj_step1(model, data)
    if load_condim is not None:
        assert len(set(data.contact.dim.tolist())) == 2
    bodies = model.geom_bodyid[data.contact.geom]
    assert data.ncon >= 2 and (bodies[:, 0] > 0).any() and (bodies[:, 0] == 0).any()
    before, qacc = data.efc_aref.copy(), data.qacc.copy()
    contact_drift.add_velocity_product(model, data)
    reference = data.efc_aref - before
    data.efc_aref[:] = before
    contact_drift.VelocityProduct(model)(data)
    shift = data.efc_aref - before
    assert np.abs(reference).max() > 1e-3  # a real shift on every kind of row
    np.testing.assert_allclose(shift, reference, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(data.qacc, qacc)


def test_velocity_product_without_contacts_leaves_the_rows_alone() -> None:
    model, data = _pendulum(mujoco.mjtCone.mjCONE_ELLIPTIC)
    data.qpos[2] += 0.5
    mujoco.mj_step1(model, data)
    assert data.ncon == 0
    aref = data.efc_aref.copy()
    contact_drift.VelocityProduct(model)(data)
    np.testing.assert_array_equal(data.efc_aref, aref)


@pytest.mark.parametrize("cone", [mujoco.mjtCone.mjCONE_ELLIPTIC, mujoco.mjtCone.mjCONE_PYRAMIDAL])
def test_consecutive_rows_as_a_slice_are_the_scattered_rows_bit_for_bit(cone: int) -> None:
    """Contacts whose rows follow each other (as MuJoCo lays them out) are shifted as one slice: the same
    numbers as the row-by-row (scattered) update of the same accelerations."""
    model, data = _two_bodies_on_the_floor(cone, 3)
    mujoco.mj_step1(model, data)
    vp = contact_drift.VelocityProduct(model)
    n = data.ncon
    rows = 3 if cone == mujoco.mjtCone.mjCONE_ELLIPTIC else 4
    base = data.contact.efc_address.tolist()
    assert n >= 2 and base == [base[0] + rows * k for k in range(n)]
    a = np.random.default_rng(4).normal(size=(n, 3))
    friction = data.contact.friction.copy()
    sliced, scattered = data.efc_aref.copy(), data.efc_aref.copy()
    vp._rows_of(sliced, a, base, 3, friction)
    order = list(range(n))[::-1]  # the contacts in reverse: not one run of rows, so row by row
    vp._rows_of(scattered, a[order], [base[k] for k in order], 3, friction[order])
    np.testing.assert_array_equal(sliced, scattered)
    assert np.abs(sliced - data.efc_aref).max() > 0.1

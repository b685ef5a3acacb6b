"""Root tracking through the floor: corner forces in friction cones, checked against the equations of motion."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from sim_factory import TINY_FEET, standing_motion, tiny_skeleton

from artimo.sim.humanoid.model import build_humanoid
from artimo.sim.humanoid.reference import build_reference
from artimo.sim.tracking.config import ContactForceConfig
from artimo.sim.tracking.contact_forces import ContactForces


@pytest.fixture(scope="module")
def standing():
    h = build_humanoid(tiny_skeleton(), feet=TINY_FEET)
    ref = build_reference(h, standing_motion(h.skeleton, frames=2))
    data = mujoco.MjData(h.model)
    data.qpos[:] = ref.qpos[0]
    data.qpos[2] -= 0.001  # resting 1 mm in the floor
    mujoco.mj_forward(h.model, data)
    touching = {int(g) for g in h.foot_geoms}
    return h, data, touching


def test_standing_body_weight_is_carried_by_the_sole_corners(standing) -> None:
    h, data, touching = standing
    cf = ContactForces(h, friction=1.0)
    tau, resid = cf.solve(h.model, data, np.zeros(6), touching)
    assert cf.num_points == 16  # four corners on each of the four sole boxes
    # the forces hold the weight (root rows of M qacc + h = J^T f with qacc = 0: h_z = m g)
    assert cf.forces[:, 2].sum() == pytest.approx(h.weight, rel=0.02)
    assert np.linalg.norm(resid[:3]) < 0.02 * h.weight
    assert np.all(cf.forces[:, 2] >= -1e-9)
    # the hinge feed-forward is the bias less J^T f, computed independently
    jac = np.zeros((3, h.model.nv))
    expect = data.qfrc_bias.copy()
    gid = {}  # corner -> its body, from the sole boxes directly
    for g in h.foot_geoms:
        R = data.geom_xmat[g].reshape(3, 3)
        for c in np.array([[sx, sy, -1.0] for sx in (-1, 1) for sy in (-1, 1)]):
            gid[tuple(np.round(data.geom_xpos[g] + (c * h.model.geom_size[g]) @ R.T, 9))] = int(h.model.geom_bodyid[g])
    for p, f in zip(cf.points, cf.forces, strict=True):
        mujoco.mj_jac(h.model, data, jac, None, p, gid[tuple(np.round(p, 9))])
        expect -= jac.T @ f
    expect[:6] = 0.0
    np.testing.assert_allclose(tau, expect, atol=1e-6 * h.weight)


def test_the_floor_cannot_push_beyond_friction_and_the_rest_is_the_residual(standing) -> None:
    h, data, touching = standing
    cfg = ContactForceConfig(friction_margin=0.5)
    cf = ContactForces(h, friction=1.0, config=cfg)
    acc = np.zeros(6)
    acc[0] = 2.0 * 9.81  # two g forward: far beyond what friction 0.5 gives
    _, resid = cf.solve(h.model, data, acc, touching)
    f = cf.forces
    # every corner force inside its (pyramid) cone, so the sum too
    assert np.all(np.abs(f[:, 0]) <= 0.5 * f[:, 2] + 1e-9) and np.all(np.abs(f[:, 1]) <= 0.5 * f[:, 2] + 1e-9)
    assert f[:, 0].sum() <= 0.5 * f[:, 2].sum() + 1e-9
    # the generalized root force asked for is M_r a + h_r; what the floor did not give is the residual
    Ma = np.zeros(h.model.nv)
    qacc = np.zeros(h.model.nv)
    qacc[:6] = acc
    mujoco.mj_mulM(h.model, data, Ma, qacc)
    b = Ma[:6] + data.qfrc_bias[:6]
    assert resid[0] == pytest.approx(b[0] - f[:, 0].sum(), rel=1e-6, abs=1e-6)
    # 2 m g asked; the floor gives at most half the normal force, so most of it is left
    assert resid[0] >= b[0] - 0.5 * f[:, 2].sum() - 1e-6
    assert resid[0] > 1.0 * h.weight


def test_no_corner_on_the_floor_leaves_everything_to_the_residual(standing) -> None:
    h, data, _ = standing
    cf = ContactForces(h, friction=1.0)
    tau, resid = cf.solve(h.model, data, np.zeros(6), set())
    assert cf.num_points == 0
    assert np.all(tau == 0.0)
    np.testing.assert_allclose(resid, data.qfrc_bias[:6])


def test_in_the_air_the_residual_is_the_whole_demand_unless_the_body_is_above_its_reference() -> None:
    from artimo.sim.tracking.contact_forces import RootThroughFloor

    h = build_humanoid(tiny_skeleton(), feet=TINY_FEET)
    ref = build_reference(h, standing_motion(h.skeleton, frames=3))
    data = mujoco.MjData(h.model)
    data.qpos[:] = ref.qpos[0]
    data.qpos[2] += 0.2  # 20 cm above the floor: no contact
    mujoco.mj_forward(h.model, data)
    def control(cfg: ContactForceConfig):
        ctl = RootThroughFloor(h, ref.qacc, np.zeros(1), cfg, kp=np.array([100.0, 100.0, 200.0]),
                               kd=np.array([20.0, 20.0, 40.0]), kp_rot=500.0, kd_rot=45.0, torque_cap=500.0)
        return ctl.control(h.model, data, 0, ref.qpos[0], ref.qvel[0])

    tau, resid = control(ContactForceConfig(reference_acc=0.0))
    acc = np.zeros(h.model.nv)
    acc[2] = 200.0 * (-0.2)  # the height PD pulls down at 40 m/s^2, faster than gravity
    Ma = np.zeros(h.model.nv)
    mujoco.mj_mulM(h.model, data, Ma, acc)
    np.testing.assert_allclose(resid[:3], Ma[:3] + data.qfrc_bias[:3], rtol=1e-9, atol=1e-6)
    assert resid[2] < 0  # pulled down: the assist may do that
    # 2 cm above, the PD asks for less than gravity (4 m/s^2): the residual would hold the body up, unless no_lift_above
    data.qpos[2] = ref.qpos[0, 2] + 0.02
    mujoco.mj_forward(h.model, data)
    _, up = control(ContactForceConfig(reference_acc=0.0))
    assert up[2] > 0.5 * h.weight
    _, held = control(ContactForceConfig(reference_acc=0.0, no_lift_above=True))
    assert held[2] == 0.0
    assert np.all(tau[:6] == 0.0)


def test_the_floor_force_on_the_root_is_the_corner_jacobians_transposed_times_the_forces() -> None:
    """The root block of the solve (written from the free joint's Jacobian columns, not from mj_jac) is
    ``sum_c J_c[:, :6]^T f_c`` of the corners' own Jacobians, for a body turned and tilted on the floor."""
    h = build_humanoid(tiny_skeleton(), feet=TINY_FEET)
    ref = build_reference(h, standing_motion(h.skeleton, frames=2))
    data = mujoco.MjData(h.model)
    data.qpos[:] = ref.qpos[0]
    turn = np.zeros(4)
    mujoco.mju_euler2Quat(turn, [0.03, -0.02, 0.8], "xyz")  # a yaw and a slight tilt
    mujoco.mju_mulQuat(data.qpos[3:7], turn, ref.qpos[0, 3:7].copy())
    mujoco.mj_forward(h.model, data)
    data.qpos[2] -= min(data.geom_xpos[g][2] - h.model.geom_size[g][2] for g in h.foot_geoms) + 0.001
    mujoco.mj_forward(h.model, data)
    cf = ContactForces(h, friction=1.0, config=ContactForceConfig(corner_height=0.05))
    acc = np.array([1.0, -0.5, 0.3, 0.4, -0.6, 0.2])
    _, resid = cf.solve(h.model, data, acc, {int(g) for g in h.foot_geoms})
    assert cf.num_points >= 8 and np.abs(cf.forces).sum() > 0.5 * h.weight
    expect = np.zeros(6)
    jac = np.zeros((3, h.model.nv))
    for p, f in zip(cf.points, cf.forces, strict=True):
        body = min(h.foot_geoms, key=lambda g: np.abs((p - data.geom_xpos[g]) @ data.geom_xmat[g].reshape(3, 3)
                                                       / h.model.geom_size[g]).max())
        mujoco.mj_jac(h.model, data, jac, None, p, int(h.model.geom_bodyid[body]))
        expect += jac[:, :6].T @ f
    np.testing.assert_allclose(cf.last_b - resid, expect, rtol=1e-9, atol=1e-9 * h.weight)

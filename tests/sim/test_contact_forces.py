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
from artimo.sim.tracking.control_law import reference_root_acc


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
        ctl = RootThroughFloor(h, cfg, kp=np.array([100.0, 100.0, 200.0]),
                               kd=np.array([20.0, 20.0, 40.0]), kp_rot=500.0, kd_rot=45.0, torque_cap=500.0)
        ctl.root_acc = reference_root_acc(ref.qacc, np.zeros(1), cfg)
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


def _unit(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_the_float_rotations_are_mujocos_bit_for_bit() -> None:
    """The control update's rotations in Python floats are MuJoCo's ``mju_quat2Mat`` and the trackers'
    :func:`quat_error` exactly (the same operations in the same order), also for the flipped product
    (w < 0), nearly equal orientations and equal ones."""
    from artimo.sim.tracking.balance import _quat2mat, _quat_error
    from artimo.sim.tracking.rotation_error import quat_error

    rng = np.random.default_rng(7)
    a, b = _unit(rng, 3000), _unit(rng, 3000)
    b[:1000] = a[:1000] + 1e-7 * rng.normal(size=(1000, 4))  # nearly equal
    b[1000:1010] = a[1000:1010]  # equal: a zero rotation
    b[1010:1500] = -b[1010:1500]  # the other sign: the product is flipped
    mat = np.empty(9)
    for x, y in zip(a, b, strict=True):
        mujoco.mju_quat2Mat(mat, x)
        assert _quat2mat(*x.tolist()) == mat.tolist()
        assert list(_quat_error(x.tolist(), y.tolist())) == quat_error(x, y).tolist()
    assert _quat2mat(1.0, 0.0, 0.0, 0.0) == np.eye(3).ravel().tolist()


def test_capped_residual_is_the_numpy_formula_bit_for_bit() -> None:
    """The residual's caps in floats give the numbers of the vector formula: force and torque scaled to
    their caps where longer, the torque also turned to the world."""
    from artimo.sim.tracking.balance import capped_residual

    rng = np.random.default_rng(8)
    for _ in range(500):
        resid = rng.normal(scale=300.0, size=6)
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, _unit(rng, 1)[0])
        R = R.reshape(3, 3)
        f, t = resid[:3].copy(), resid[3:].copy()
        for v, cap in ((f, 200.0), (t, 150.0)):
            n = np.sqrt(v.dot(v))
            if n > cap:
                v *= cap / n
        out = capped_residual(resid, 200.0, 150.0, R)
        np.testing.assert_array_equal(out, np.concatenate([f, R @ t, t]))


def _floor_control(h, cfg: ContactForceConfig):
    from artimo.sim.tracking.contact_forces import RootThroughFloor

    ref_qacc = np.random.default_rng(9).normal(size=(4, h.model.nv))
    ctl = RootThroughFloor(h, cfg, kp=np.array([100.0, 100.0, 200.0]),
                           kd=np.array([20.0, 20.0, 40.0]), kp_rot=500.0, kd_rot=45.0, torque_cap=40.0)
    ctl.root_acc = reference_root_acc(ref_qacc, np.linspace(0, 2, 6), cfg)
    return ctl


def test_the_desired_root_acceleration_is_the_vector_formula_bit_for_bit(standing) -> None:
    """Reference acceleration plus the root's PD, in floats, equals the vector formula it replaced (numpy
    and MuJoCo's 3 x 3 products) at turned, moving states."""
    from artimo.sim.tracking.rotation_error import quat_error

    h, data, _ = standing
    ctl = _floor_control(h, ContactForceConfig())
    rng = np.random.default_rng(10)
    d = mujoco.MjData(h.model)
    for step in range(6):
        d.qpos[:] = data.qpos
        d.qpos[:3] += rng.normal(scale=0.05, size=3)
        d.qpos[3:7] = _unit(rng, 1)[0]
        d.qvel[:] = rng.normal(size=h.model.nv)
        mujoco.mj_kinematics(h.model, d)
        q_ref, v_ref = d.qpos.copy(), rng.normal(size=h.model.nv)
        q_ref[:3] += rng.normal(scale=0.05, size=3)
        q_ref[3:7] = _unit(rng, 1)[0]
        R = d.xmat[ctl.root_body]
        Rr, w, w_ref = np.empty(9), np.empty(3), np.empty(3)
        mujoco.mju_quat2Mat(Rr, q_ref[3:7])
        mujoco.mju_mulMatVec3(w, R, d.qvel[3:6])
        mujoco.mju_mulMatVec3(w_ref, Rr, v_ref[3:6])
        ra = ctl.root_acc[step].copy()
        ra[0:3] += ctl.kp * (q_ref[0:3] - d.qpos[0:3]) + ctl.kd * (v_ref[0:3] - d.qvel[0:3])
        w_ref = (w_ref - w) * ctl.kd_rot + ctl.kp_rot * quat_error(q_ref[3:7], d.qpos[3:7])
        mujoco.mju_mulMatTVec3(w, R, w_ref)
        ra[3:6] += w
        np.testing.assert_array_equal(ctl.desired_root_acc(d, step, q_ref, v_ref), ra)


def test_the_torque_through_the_legs_on_the_hinges_alone_is_the_general_product(standing) -> None:
    """With a free root the hinge feed-forward leaves out the root's own rotational Jacobian (it has only
    the free joint's columns, which are zeroed): the same numbers as the general ``(n J_root - sum J_sole)^T``
    product, at a solve and at the held update after it."""
    h, data, _ = standing
    cfg = ContactForceConfig(decimation=2, torque_legs=0.6)
    fast, general = _floor_control(h, cfg), _floor_control(h, cfg)
    general._root_free = False
    assert fast._root_free
    d = mujoco.MjData(h.model)
    d.qpos[:] = data.qpos
    d.qvel[:] = np.random.default_rng(11).normal(scale=0.3, size=h.model.nv)
    mujoco.mj_forward(h.model, d)
    q_ref, v_ref = d.qpos.copy(), np.zeros(h.model.nv)
    q_ref[3:7] = [0.99, 0.1, -0.05, 0.02]
    q_ref[3:7] /= np.linalg.norm(q_ref[3:7])
    for step in range(2):  # a solve, then the held forces
        tau_f, res_f = fast.control(h.model, d, step, q_ref, v_ref)
        tau_g, res_g = general.control(h.model, d, step, q_ref, v_ref)
        assert np.abs(tau_f).max() > 1.0
        np.testing.assert_array_equal(tau_f, tau_g)
        np.testing.assert_array_equal(res_f, res_g)


def test_a_blocks_control_is_the_per_update_control_bit_for_bit(standing) -> None:
    """The law's route (:meth:`control_at`: the reference's floats and world angular velocity made once per
    block, in numpy) gives the numbers of :meth:`control` from the reference rows, over a solve and held
    updates, at turned, moving states."""
    h, data, _ = standing
    cfg = ContactForceConfig(decimation=2, torque_legs=0.6)
    block, single = _floor_control(h, cfg), _floor_control(h, cfg)
    rng = np.random.default_rng(12)
    S = block.root_acc.shape[0]
    q = np.repeat(data.qpos[None], S, axis=0)
    q[:, 3:7] = _unit(rng, S)
    v = rng.normal(size=(S, h.model.nv))
    block.set_block(block.root_acc, q, v)
    d = mujoco.MjData(h.model)
    for step in range(S):
        d.qpos[:] = data.qpos
        d.qpos[:3] += rng.normal(scale=0.002, size=3)
        d.qvel[:] = rng.normal(scale=0.3, size=h.model.nv)
        mujoco.mj_forward(h.model, d)
        tau_b, res_b, R = block.control_at(h.model, d, step)
        tau_s, res_s = single.control(h.model, d, step, q[step], v[step])
        assert R == d.xmat[block.root_body].tolist() and np.abs(tau_s).max() > 1.0
        np.testing.assert_array_equal(tau_b[6:], tau_s[6:])
        assert res_b == res_s.tolist()


def test_a_frames_assist_is_the_sum_of_its_instants_wrenches_bit_for_bit() -> None:
    """The frame's mean assist from the root through the floor's records (force, body-frame torque, the root's
    rotation) is the per-instant formula, ``R @ t`` each and the wrenches summed left to right, bit for bit."""
    from artimo.sim.tracking.control_law import frame_assist

    rng = np.random.default_rng(13)
    for _ in range(200):
        records, acc = [], np.zeros(6)
        for q in _unit(rng, 16):
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, q)
            f, t = rng.normal(scale=80.0, size=3), rng.normal(scale=40.0, size=3)
            records.append((*f.tolist(), *t.tolist(), R.tolist()))
            acc += np.concatenate([f, R.reshape(3, 3) @ t])
        np.testing.assert_array_equal(frame_assist(records, 16), acc / 16)
        mixed = [np.concatenate([r[:3], np.array(r[6]).reshape(3, 3) @ np.array(r[3:6])]) for r in records[:1]]
        mixed += records[1:]
        np.testing.assert_array_equal(frame_assist(mixed, 16), acc / 16)

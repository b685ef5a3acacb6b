"""Damping the contact solver sees: the same implicit step as MuJoCo's without contacts, contact rows that
get the acceleration they were solved for, the actuator's force range kept, the model left alone."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from sim_factory import hinged_foot as _leg
from sim_factory import hinged_foot_start as _start

from artimo.errors import SimulationError
from artimo.sim.tracking.solver_damping import SolverDamping


def test_the_copy_carries_the_damping_in_its_armature_and_the_model_is_left_alone() -> None:
    model = _leg()
    before = (model.dof_armature.copy(), model.dof_damping.copy(), model.actuator_biasprm.copy())
    damper = SolverDamping(model)
    np.testing.assert_array_equal(model.dof_armature, before[0])
    np.testing.assert_array_equal(model.dof_damping, before[1])
    np.testing.assert_array_equal(model.actuator_biasprm, before[2])
    h = model.opt.timestep
    np.testing.assert_allclose(damper.model.dof_armature[6], before[0][6] + h * (20.0 + 0.5))
    np.testing.assert_allclose(damper.model.dof_armature[:6], before[0][:6])
    assert damper.model.actuator_biasprm[0, 2] == 0.0 and not damper.model.dof_damping.any()


def test_without_contacts_it_is_mujocos_implicit_step() -> None:
    """Off the floor, MuJoCo's implicitfast step and the copy with the explicit damping force follow the
    same trajectory (for a diagonal damping both are one implicit Euler step)."""
    model = _leg(floor=False)
    damper = SolverDamping(model)
    a, b = _start(model), _start(damper.model)
    for _ in range(40):
        mujoco.mj_step(model, a)
        force = damper.force(b)
        b.qfrc_applied[:] = force
        mujoco.mj_step(damper.model, b)
    assert np.abs(a.qvel[6]) > 0.01  # still moving
    np.testing.assert_allclose(b.qpos, a.qpos, atol=1e-9)
    np.testing.assert_allclose(b.qvel, a.qvel, atol=1e-8)


def test_contact_rows_get_the_acceleration_they_were_solved_for() -> None:
    """On the floor: the solver picks ``qacc`` for its contact rows, but MuJoCo's implicit damping then
    integrates another one, so the rows' velocity changes by something else; with the damping in the
    solver the change is ``h J qacc`` exactly."""
    def row_error(model, data, damper=None) -> float:
        for _ in range(30):
            if damper is not None:
                data.qfrc_applied[:] = damper.force(data)
            mujoco.mj_step(model, data)
        if damper is not None:
            data.qfrc_applied[:] = damper.force(data)
        mujoco.mj_step1(model, data)
        v0 = data.qvel.copy()
        J = data.efc_J.reshape(data.nefc, model.nv).copy()
        assert data.ncon >= 2
        mujoco.mj_step2(model, data)
        planned = J @ data.qacc
        achieved = J @ (data.qvel - v0) / model.opt.timestep
        return float(np.abs(achieved - planned).max())

    model = _leg()
    model.opt.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    damper = SolverDamping(model)
    implicit = row_error(model, _start(model))
    solved = row_error(damper.model, _start(damper.model), damper)
    assert implicit > 1e-2  # m/s^2 of slip the solver did not plan
    assert solved < 1e-9 * max(1.0, implicit)


def test_the_actuator_force_range_bounds_position_and_damping_together() -> None:
    model = _leg(floor=False)
    damper = SolverDamping(model)
    data = mujoco.MjData(damper.model)
    mujoco.mj_forward(damper.model, data)
    data.ctrl[:] = 1.0  # kp x 1 rad = 200 N m, far past the 30 N m limit
    data.qvel[6] = 2.0  # kv x 2 rad/s = -40 N m of damping
    force = damper.force(data)
    # position part clamped by MuJoCo at +30; the whole force must be clip(200 - 40) = 30: no room to damp
    assert damper.actuator_damping[0] == pytest.approx(0.0)
    assert force[6] == pytest.approx(-0.5 * 2.0)  # only the passive damping
    data.qvel[6] = -2.0
    damper.force(data)
    assert damper.actuator_damping[0] == pytest.approx(0.0)  # 200 + 40, clamped to 30 either way
    data.ctrl[:] = 0.05  # 10 N m of position force: damping fits up to the limit
    data.qvel[6] = 2.0
    damper.force(data)
    assert damper.actuator_damping[0] == pytest.approx(-40.0)
    data.qvel[6] = -2.0
    damper.force(data)
    assert damper.actuator_damping[0] == pytest.approx(20.0)  # 10 + 40 = 50, clamped to 30


def test_refuses_an_integrator_it_cannot_stand_in_for() -> None:
    with pytest.raises(SimulationError, match="implicitfast"):
        SolverDamping(_leg(integrator=mujoco.mjtIntegrator.mjINT_EULER))


def test_the_in_place_force_is_the_plain_formula_bit_for_bit() -> None:
    """force() writes into buffers; its numbers are those of the plain numpy formula
    ``-d qdot + clip(p - kv qdot) - clip(p)``, ``p = kp ctrl + bias0 + bias1 q``, at any state."""
    model = _leg(floor=False)
    damper = SolverDamping(model)
    data = mujoco.MjData(damper.model)
    m = damper.model
    dof = m.jnt_dofadr[m.actuator_trnid[:, 0]]
    qadr = m.jnt_qposadr[m.actuator_trnid[:, 0]]
    kv = -model.actuator_biasprm[:, 2]
    lo, hi = model.actuator_forcerange[:, 0], model.actuator_forcerange[:, 1]
    rng = np.random.default_rng(3)
    for _ in range(50):
        data.qpos[:] = rng.normal(size=m.nq)
        data.qvel[:] = rng.normal(scale=3.0, size=m.nv)
        data.ctrl[:] = rng.normal(scale=0.3, size=m.nu)
        p = m.actuator_gainprm[:, 0] * data.ctrl + m.actuator_biasprm[:, 0] + m.actuator_biasprm[:, 1] * data.qpos[qadr]
        share = np.clip(p - kv * data.qvel[dof], lo, hi) - np.clip(p, lo, hi)
        expected = -model.dof_damping * data.qvel
        expected[dof] += share
        np.testing.assert_array_equal(damper.force(data), expected)
        np.testing.assert_array_equal(damper.actuator_damping, share)

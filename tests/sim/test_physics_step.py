"""The tracker's physics step: plain MuJoCo without corrections, a model copy with solver damping,
qfrc_applied left as the caller set it, and the refusals."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from sim_factory import hinged_foot as _leg
from sim_factory import hinged_foot_start as _start

from artimo.errors import SimulationError
from artimo.sim.tracking import contact_drift
from artimo.sim.tracking.physics_step import PhysicsStep


@pytest.mark.parametrize("velocity_product, reference", [(False, mujoco.mj_step), (True, contact_drift.step)])
def test_without_solver_damping_it_steps_the_model_itself(velocity_product, reference) -> None:
    model = _leg()
    step = PhysicsStep(model, velocity_product=velocity_product)
    assert step.model is model and step.actuator_damping == 0.0
    a, b = _start(model), _start(model)
    for _ in range(20):
        step(a)
        reference(model, b)
    if velocity_product:  # VelocityProduct's Jdot from mj_jacDot: the reference's numbers to rounding
        np.testing.assert_allclose(a.qpos, b.qpos, rtol=0, atol=1e-12)
        assert a.ncon >= 1
    else:
        np.testing.assert_array_equal(a.qpos, b.qpos)


def test_solver_damping_steps_a_copy_and_leaves_qfrc_applied_alone() -> None:
    model = _leg()
    step = PhysicsStep(model, velocity_product=True, solver_damping=True)
    assert step.model is not model and step.model.actuator_biasprm[0, 2] == 0.0
    data = _start(step.model)
    data.qfrc_applied[6] = 1.5
    for _ in range(20):
        step(data)
    assert data.qfrc_applied[6] == pytest.approx(1.5) and not data.qfrc_applied[:6].any()
    assert np.abs(step.actuator_damping).max() > 0.0


def test_refusals_name_the_integrator() -> None:
    with pytest.raises(SimulationError, match="RK4"):
        PhysicsStep(_leg(integrator=mujoco.mjtIntegrator.mjINT_RK4), velocity_product=True)
    with pytest.raises(SimulationError, match="implicitfast"):
        PhysicsStep(_leg(integrator=mujoco.mjtIntegrator.mjINT_RK4), solver_damping=True)

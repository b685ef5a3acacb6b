"""One physics step of a tracked body, with the corrections to MuJoCo's contact solve that the tracking
selects: the contact rows' velocity product (:mod:`artimo.sim.tracking.contact_drift`) and the damping the
contact solver sees (:mod:`artimo.sim.tracking.solver_damping`)."""

from __future__ import annotations

import mujoco
import numpy as np

from artimo.errors import SimulationError
from artimo.sim.tracking import contact_drift
from artimo.sim.tracking.solver_damping import SolverDamping

__all__ = ["PhysicsStep"]


class PhysicsStep:
    """Steps ``model`` (or, with solver damping, a copy of it: simulate :attr:`model`).

    Args:
        model: the compiled model.
        velocity_product: put ``Jdot qdot`` into the contact rows (not with RK4).
        solver_damping: move the hinges' damping into the contact solve (implicit integrators only).

    Raises:
        SimulationError: a correction the model cannot take: the velocity product with RK4, solver
            damping without an implicit integrator or with actuators that are not on single joints
            with gear 1 and no dynamics (:class:`~artimo.sim.tracking.solver_damping.SolverDamping`).
    """

    def __init__(self, model: mujoco.MjModel, *, velocity_product: bool = False, solver_damping: bool = False) -> None:
        if velocity_product and model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
            raise SimulationError("contact_velocity_product needs a one-stage integrator (implicitfast, implicit or "
                                  "Euler): RK4 cannot be split into mj_step1 and mj_step2")
        self._damper = SolverDamping(model) if solver_damping else None
        self.model = model if self._damper is None else self._damper.model
        self._product = contact_drift.VelocityProduct(self.model) if velocity_product else None

    @property
    def actuator_damping(self) -> np.ndarray | float:
        """The damping share (nu,) of each actuator's force in the last step, N m (0 without solver
        damping: MuJoCo's ``actuator_force`` has it already)."""
        return 0.0 if self._damper is None else self._damper.actuator_damping

    def _step(self, data: mujoco.MjData) -> None:
        """:func:`mujoco.mj_step`, or :func:`artimo.sim.tracking.contact_drift.step` with the velocity product."""
        if self._product is None:
            mujoco.mj_step(self.model, data)
            return
        mujoco.mj_step1(self.model, data)
        self._product(data)
        mujoco.mj_step2(self.model, data)

    def __call__(self, data: mujoco.MjData) -> None:
        """One step of ``data`` (made from :attr:`model`); ``qfrc_applied`` is left as it was."""
        if self._damper is None:
            self._step(data)
            return
        damping = self._damper.force(data)
        applied = data.qfrc_applied
        applied += damping
        if self._product is None:
            mujoco.mj_step(self.model, data)
        else:  # _step, inline: a Python call less at 480 Hz
            mujoco.mj_step1(self.model, data)
            self._product(data)
            mujoco.mj_step2(self.model, data)
        applied -= damping

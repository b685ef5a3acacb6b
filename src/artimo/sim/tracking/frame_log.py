"""The per-frame record of a tracked clip: states, the assist, floor contacts and actuator loads."""

from __future__ import annotations

import mujoco
import numpy as np

from artimo.sim.humanoid.model import Humanoid
from artimo.sim.tracking.physics_step import PhysicsStep
from artimo.sim.tracking.result import TrackResult

__all__ = ["FrameLog"]


class FrameLog:
    """The per-frame record of a tracked clip (F frames): states, assist, contacts, actuator loads.

    Filled by :func:`artimo.sim.tracking.tracker.track` and by the live loop's headless session
    (:mod:`artimo.sim.live.session`), so both clip folders hold the same arrays.
    """

    def __init__(self, humanoid: Humanoid, F: int, physics_step: PhysicsStep) -> None:
        model = humanoid.model
        self.model, self.physics_step, self.act_d = model, physics_step, humanoid.actuated_dof
        G = len(humanoid.foot_geoms)
        self.foot_index = {gid: k for k, gid in enumerate(humanoid.foot_geoms)}
        self.floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.qpos = np.zeros((F, model.nq))
        self.qvel = np.zeros((F, model.nv))
        self.assist = np.zeros((F, 6))
        self.contacts = np.zeros((F, G), bool)
        self.contact_force = np.zeros((F, G))
        self.body_contact = np.zeros(F, bool)
        self.actuator_force = np.zeros((F, model.nu))
        self.saturated = np.zeros(F)
        self.overdriven = np.zeros(F)
        self.flim = model.actuator_forcerange[:, 1].copy()
        self._sat, self._over, self._nu = 0.999 * self.flim, 1.001 * self.flim, max(1, model.nu)
        self._c6 = np.zeros(6)

    def record(self, data: mujoco.MjData, f: int) -> None:
        """Store frame ``f``'s state, actuator forces and floor contacts (the assist is set by the caller)."""
        self.qpos[f] = data.qpos
        self.qvel[f] = data.qvel
        force = self.actuator_force[f]
        force[:] = data.actuator_force + self.physics_step.actuator_damping
        # the shares as counts over nu (a mean of booleans: the same numbers, without np.mean's wrapper)
        self.saturated[f] = np.count_nonzero(np.abs(force) >= self._sat) / self._nu
        self.overdriven[f] = np.count_nonzero(np.abs(force + data.qfrc_applied[self.act_d]) > self._over) / self._nu
        n = data.ncon
        if not n:
            return
        floor, feet, c6 = self.floor, self.foot_index, self._c6
        con = data.contact  # its arrays once (data.contact[i] is a struct wrapper per contact)
        for i, (a, b) in enumerate(zip(con.geom1.tolist(), con.geom2.tolist(), strict=True)):
            other = b if a == floor else a if b == floor else -1
            if other < 0:
                continue
            k = feet.get(other)
            if k is None:
                self.body_contact[f] = True
            else:
                self.contacts[f, k] = True
                mujoco.mj_contactForce(self.model, data, i, c6)
                self.contact_force[f, k] += abs(c6[0])

    def hold_from(self, f: int) -> None:
        """After a blow-up at frame ``f``: hold the last good state (at rest) for the remaining frames."""
        self.qpos[f:] = self.qpos[f - 1]
        self.qvel[f:] = 0.0
        self.actuator_force[f:] = self.actuator_force[f - 1]

    def result(self, *, sim_time: float, wall_time: float, physics_steps: int,
               diverged_frame: int | None) -> TrackResult:
        """The record as a :class:`TrackResult` (frame 0's assist is frame 1's)."""
        F = self.qpos.shape[0]
        self.assist[0] = self.assist[1] if F > 1 else 0.0
        return TrackResult(qpos=self.qpos, qvel=self.qvel, assist=self.assist, contacts=self.contacts,
                           contact_force=self.contact_force, body_contact=self.body_contact,
                           actuator_force=self.actuator_force, saturated=self.saturated,
                           overdriven=self.overdriven, sim_time=sim_time, wall_time=wall_time,
                           physics_steps=physics_steps, diverged_frame=diverged_frame)

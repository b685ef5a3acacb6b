"""The one tracker: PD tracking of reference frames seen through a look-ahead window, one frame at a time.

The physics runs at ``1 / HumanoidConfig.timestep`` (480 Hz: 16 steps per 30 fps frame); the control
law (:class:`~artimo.sim.tracking.control_law.ControlLaw`) runs every ``control_decimation`` physics steps
on the reference interpolated at that instant (lerp hinges, slerp the root). The reference comes in one
of two ways:

- **the whole clip** (:meth:`StreamingTracker.load`, ``artimo record``): the window is the clip, and every
  instant's targets are planned at once;
- **streamed** (:meth:`StreamingTracker.push`, ``artimo play``): the source runs ``lookahead`` frames ahead
  of the body, so the window holds a few past frames, the tracked one and ``lookahead`` future ones; each
  frame's targets are planned from it. What needs the future (the hinges' target lead, the smoothed
  reference root acceleration of the root through the floor, central-difference velocities) reads it from
  the window, so the body follows the command ``lookahead / fps`` seconds later.

Both run the same control law and the same physics step (:class:`~artimo.sim.tracking.physics_step.PhysicsStep`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from artimo.errors import SimulationError
from artimo.sim.humanoid.model import Humanoid
from artimo.sim.humanoid.reference import Reference, body_summary
from artimo.sim.tracking.config import TrackConfig
from artimo.sim.tracking.control_law import ControlLaw, control_targets, frame_assist
from artimo.sim.tracking.physics_step import PhysicsStep
from artimo.sim.tracking.reference_window import ReferenceWindow

__all__ = ["FrameStep", "StreamingTracker", "blew_up", "substeps_per_frame"]

_BAD = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                          mujoco.mjtWarning.mjWARN_BADQPOS)]


def substeps_per_frame(model: mujoco.MjModel, fps: float) -> int:
    """Physics steps per reference frame.

    Raises:
        SimulationError: the frame rate does not divide the physics rate.
    """
    dt = float(model.opt.timestep)
    sub = round(1.0 / (dt * fps))
    if sub < 1 or abs(sub * dt * fps - 1.0) > 1e-4:
        raise SimulationError(f"the reference at {fps} fps does not divide the physics rate {1 / dt:.1f} Hz; "
                              "resample it")
    return sub


def blew_up(data: mujoco.MjData, max_root_speed: float) -> bool:
    """Whether MuJoCo flagged a bad acceleration, velocity or position, the state is not finite, or the root
    moves faster than ``max_root_speed`` m/s (a blow-up MuJoCo did not flag)."""
    if data.warning.number[_BAD].any() or not np.isfinite(data.qpos).all():
        return True
    v = data.qvel[0:3]
    return math.sqrt(v.dot(v)) > max_root_speed  # np.linalg.norm's own sum


@dataclass(frozen=True)
class FrameStep:
    """One simulated frame.

    Attributes:
        assist: (6,) the mean root assist over the frame: force (world, z-up) N, torque N m.
        diverged: MuJoCo flagged a bad state, the state is not finite, or the root flew off.
    """

    assist: np.ndarray
    diverged: bool


class StreamingTracker:
    """PD tracking of a humanoid, one reference frame at a time (see the module docstring).

    Args:
        humanoid: the model (its physics rate must be a multiple of ``fps``).
        config: tracking and assist.
        fps: the reference's frame rate.
        lookahead: streamed frames the source runs ahead of the body (0: the body tracks the newest frame).
        past: streamed frames kept behind the tracked one.

    Raises:
        SimulationError: ``fps`` does not divide the physics rate, or a contact-solve correction the
            integrator cannot take (:class:`~artimo.sim.tracking.physics_step.PhysicsStep`).
    """

    #: m/s; a faster root is a numerical blow-up MuJoCo did not flag (no body moves at 20 m/s here)
    max_root_speed: float = 20.0

    def __init__(self, humanoid: Humanoid, config: TrackConfig, fps: float, *, lookahead: int = 0,
                 past: int = 10) -> None:
        if lookahead < 0:
            raise SimulationError(f"lookahead must be 0 or more frames, got {lookahead}")
        self.substeps = substeps_per_frame(humanoid.model, fps)
        self.fps, self.config, self.lookahead = float(fps), config, int(lookahead)
        kv = humanoid.model.actuator_biasprm[:, 2].copy() * -1.0
        self.physics_step = PhysicsStep(humanoid.model, velocity_product=config.contact_velocity_product,
                                        solver_damping=config.solver_damping)
        if self.physics_step.model is not humanoid.model:  # solver damping simulates a copy (kv was read above)
            humanoid = dataclasses.replace(humanoid, model=self.physics_step.model)
        self.humanoid, self.model = humanoid, humanoid.model
        self.data = mujoco.MjData(self.model)
        self.law = ControlLaw(humanoid, config, kv)
        self.window = ReferenceWindow(self.model, fps, past)
        self.dt = float(self.model.opt.timestep)
        self.decimation = max(1, int(config.control_decimation))
        self.frame = 0  # the frame the body is at
        self.step_count = 0  # physics steps since the start
        self._block = (0, 0)  # the physics steps [start, end) the law's targets cover
        self._whole: Reference | None = None
        self.reference = np.zeros(self.model.nq)  # the tracked reference pose (at the body's frame)
        self.reference_velocity = np.zeros(self.model.nv)

    # -- the reference ---------------------------------------------------------------------------
    def load(self, ref: Reference) -> None:
        """Track the whole clip ``ref`` from its first frame: its targets are planned at once."""
        self.substeps = substeps_per_frame(self.model, ref.fps)
        self._whole = ref
        S = (ref.num_frames - 1) * self.substeps
        self.law.set_targets(control_targets(self.humanoid, ref, self.config, np.arange(S) * self.dt + self.dt))
        self._block = (0, S)
        self.frame = self.step_count = 0
        self.reference, self.reference_velocity = ref.qpos[0].copy(), ref.qvel[0].copy()

    def push(self, qpos: np.ndarray) -> None:
        """The source's next frame (nq,); the body tracks it ``lookahead`` frames later."""
        self.window.push(qpos)

    @property
    def newest(self) -> np.ndarray:
        """(nq,) the newest streamed pose (the reference of the whole clip's last frame when loaded)."""
        return self.window.newest if self._whole is None else self._whole.qpos[-1]

    @property
    def ready(self) -> bool:
        """Whether the reference reaches far enough ahead to simulate the next frame."""
        if self._whole is not None:
            return self.frame + 1 < self._whole.num_frames
        return self.window.last >= self.frame + 1 + self.lookahead

    def _plan_frame(self) -> None:
        """The targets of the next frame's instants, from the window."""
        w = self.window
        w.drop_before(self.frame)
        ref = w.reference()
        local = self.frame - w.first
        t_end = local / self.fps + (np.arange(self.substeps) + 1) * self.dt
        self.law.set_targets(control_targets(self.humanoid, ref, self.config, t_end))
        self._block = (self.step_count, self.step_count + self.substeps)

    # -- the body --------------------------------------------------------------------------------
    def start(self, qpos: np.ndarray, qvel: np.ndarray | None = None) -> float:
        """Put the body in state ``qpos`` (nq,), ``qvel`` (nv,; None: at rest), lifted out of the floor if it
        starts in it (a penetrating start kicks the body up); returns the metres it was lifted.

        Streamed, this is a reset: the window restarts at the body's frame holding the lifted pose
        ``lookahead + 1`` times (the body stands on it while the source catches up).
        """
        d = self.data
        if self._whole is None:
            mujoco.mj_resetData(self.model, d)
        d.qpos[:] = qpos
        d.qvel[:] = 0.0 if qvel is None else qvel
        _, _, lowest = body_summary(self.humanoid, np.asarray(qpos)[None])
        lift = max(0.0, -float(lowest[0]))
        d.qpos[2] += lift
        mujoco.mj_forward(self.model, d)
        self.law.reset()
        if self._whole is None:
            self.window.clear(self.frame)
            for _ in range(self.lookahead + 1):
                self.window.push(d.qpos)
            self.reference, self.reference_velocity = d.qpos.copy(), np.zeros(self.model.nv)
        return lift

    def advance(self) -> FrameStep:
        """Simulate one frame towards the reference (``ready`` must be true).

        Raises:
            SimulationError: the reference does not reach far enough ahead.
        """
        if not self.ready:
            raise SimulationError(f"frame {self.frame + 1} is not in the reference yet (push more frames)")
        if self.step_count >= self._block[1]:
            self._plan_frame()
        law, model, data, step, first = self.law, self.model, self.data, self.physics_step, self._block[0]
        records = []  # each step's assist, summed at the frame's end
        s, dec = self.step_count, self.decimation
        for _ in range(self.substeps):
            if s % dec == 0:
                law.update(model, data, s - first)
            step(data)
            records.append(law.record)
            s += 1
        self.step_count = s
        self.frame += 1
        i = s - first - 1
        self.reference, self.reference_velocity = law.t.q[i].copy(), law.t.v[i].copy()
        return FrameStep(assist=frame_assist(records, self.substeps), diverged=self.diverged())

    def diverged(self) -> bool:
        """Whether MuJoCo flagged a bad acceleration, velocity or position, the state is not finite, or the
        root moves faster than :attr:`max_root_speed`."""
        return blew_up(self.data, self.max_root_speed)

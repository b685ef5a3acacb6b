"""PD tracking of a whole reference clip at 480 Hz with a bounded root assist (``artimo record``).

:func:`track` runs the one tracker, :class:`~artimo.sim.tracking.streaming.StreamingTracker`, with the whole
clip as its window: the controller (actuator targets, assist, feed-forward) runs every ``control_decimation``
physics steps on the reference interpolated at that instant (lerp hinges, slerp the root). The position
actuators do the joint PD. The *assist* is a residual wrench on the root (residual force control, Yuan &
Kitani 2020): a PD on the root pose error, written to ``qfrc_applied[:6]``, capped in force (a fraction of
body weight) and torque; ``strict`` sets it to zero. Its size is logged every frame, because above
roughly 0.3 body weight a clip is no longer honestly physically filtered. With ``contact_forces``
(recorded clips, :data:`~artimo.sim.tracking.presets.RECORD_TRACK`) the root's PD becomes a desired
acceleration that the floor produces first (:mod:`artimo.sim.tracking.contact_forces`): the assist is only the
residual it cannot. The control law itself is :mod:`artimo.sim.tracking.control_law`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from artimo.sim.humanoid.model import Humanoid
from artimo.sim.humanoid.reference import Reference
from artimo.sim.tracking.config import TrackConfig
from artimo.sim.tracking.frame_log import FrameLog
from artimo.sim.tracking.result import TrackResult
from artimo.sim.tracking.streaming import StreamingTracker

__all__ = ["track"]

log = logging.getLogger(__name__)


def track(
    humanoid: Humanoid,
    ref: Reference,
    config: TrackConfig = TrackConfig(),
    *,
    on_frame: Callable[[int], None] | None = None,
) -> TrackResult:
    """Simulate the humanoid tracking ``ref`` from its first frame.

    Args:
        humanoid: the model.
        ref: the grounded reference (its fps must divide the physics rate).
        config: tracking and assist.
        on_frame: called after each recorded frame with its index (progress bars, tests).

    Raises:
        SimulationError: a frame rate that does not divide the physics rate, or a contact-solve correction
            the integrator cannot take (:class:`~artimo.sim.tracking.physics_step.PhysicsStep`). A diverged
            simulation does not raise: it is logged, the last good state is held and
            ``TrackResult.diverged_frame`` says where.
    """
    tracker = StreamingTracker(humanoid, config, ref.fps)
    tracker.load(ref)
    F = ref.num_frames
    frames = FrameLog(tracker.humanoid, F, tracker.physics_step)
    tracker.start(ref.qpos[0], ref.qvel[0])
    frames.record(tracker.data, 0)
    t0 = time.perf_counter()
    diverged = None
    for f in range(1, F):
        result = tracker.advance()
        if result.diverged:
            # MuJoCo reset the state after a numerical blow-up (it happens after a fall): keep the
            # last good state for the remaining frames, report where, and stop stepping.
            diverged = f
            log.warning("the simulation diverged at frame %d (t = %.2f s); holding the last good state", f,
                        f / ref.fps)
            frames.hold_from(f)
            if on_frame is not None:
                for k in range(f, F):
                    on_frame(k)
            break
        frames.assist[f] = result.assist
        frames.record(tracker.data, f)
        if on_frame is not None:
            on_frame(f)
    wall = time.perf_counter() - t0
    step = tracker.step_count
    return frames.result(sim_time=step * tracker.dt, wall_time=wall, physics_steps=step, diverged_frame=diverged)

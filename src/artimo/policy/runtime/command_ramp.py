"""A rate limit on the commanded velocity: the controller's stick never steps faster than a person can.

A stick let go at a full run asks the run-time controller for 2.8 m/s -> 0 in one frame. The
desired future trajectory then drops at once, and the generator answers with a root that loses a
third of its speed within a frame: a pop of 1,000-1,400 m/s³ of mean joint jerk where no frame of
the capture exceeds about 930 (``docs/tuning.md#transitions``). :class:`CommandRamp` moves the
commanded world velocity toward the stick's by at most ``decel_m_s2 / fps`` per frame when the
speed falls (``accel_m_s2`` when it rises or keeps), so a stop from a run is a ramp of a few tenths
of a second instead of a step; a start, which the network handles smoothly, can stay unlimited.

The ramp works on the resolved command, before the control enters the frame: in
:meth:`Controller.step <artimo.policy.runtime.controller.Controller.step>` and, for a crowd, on the
packed controls of :class:`~artimo.policy.runtime.crowd.CrowdController` (an engine running the
exported frame graph applies :func:`ramp_velocity` to its own controls the same way).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from artimo.errors import ConfigError

__all__ = ["CommandRamp", "ramp_packed", "ramp_velocity"]


@dataclasses.dataclass(frozen=True)
class CommandRamp:
    """Largest change of the commanded world velocity, m/s², when its speed rises and when it falls.

    Attributes:
        accel_m_s2: limit while the commanded speed rises or stays (0: none).
        decel_m_s2: limit while it falls (0: none). A stop from the 2.8 m/s run then takes
            ``2.8 / decel_m_s2`` seconds of command.
        settle_m_s2: limit while it falls from at most ``settle_below_m_s`` (0: ``decel_m_s2`` there
            too): the last step of a stop, where the generator turns from walking to standing
            (around 0.45 m/s of command, whatever the deceleration before), goes slower.
        settle_below_m_s: the speed under which ``settle_m_s2`` applies (m/s).
    """

    accel_m_s2: float = 0.0
    decel_m_s2: float = 0.0
    settle_m_s2: float = 0.0
    settle_below_m_s: float = 0.0

    def __post_init__(self) -> None:
        values = (self.accel_m_s2, self.decel_m_s2, self.settle_m_s2, self.settle_below_m_s)
        if not np.isfinite(values).all() or min(values) < 0:
            raise ConfigError(f"command ramp: limits must be finite and >= 0 m/s², got {self}")

    @property
    def active(self) -> bool:
        """Whether either limit is set (an inactive ramp passes the command through untouched)."""
        return self.accel_m_s2 > 0 or self.decel_m_s2 > 0


def ramp_velocity(previous: np.ndarray, command: np.ndarray, ramp: CommandRamp, fps: float) -> np.ndarray:
    """The commanded velocity after one frame of ``ramp``, ``(..., 3)`` m/s.

    Args:
        previous: ``(..., 3)`` the ramped velocity of the previous frame (m/s, world).
        command: ``(..., 3)`` the velocity the control asks for now.
        ramp: the limits; fps: frames per second.

    Returns:
        ``previous + d``, where ``d = command - previous`` shortened to at most ``limit / fps``, with
        ``limit = decel_m_s2`` where ``|command| < |previous|`` (``settle_m_s2`` where, besides,
        ``|previous| <= settle_below_m_s`` and ``settle_m_s2 > 0``) and ``accel_m_s2`` elsewhere (a
        zero limit: ``d`` unchanged).
    """
    previous, command = np.asarray(previous, np.float64), np.asarray(command, np.float64)
    delta = command - previous
    now = np.linalg.norm(previous, axis=-1)
    falling = np.linalg.norm(command, axis=-1) < now
    settle = (ramp.settle_m_s2 > 0) & (now <= ramp.settle_below_m_s)
    limit = np.where(falling, np.where(settle, ramp.settle_m_s2, ramp.decel_m_s2), ramp.accel_m_s2) / fps
    size = np.linalg.norm(delta, axis=-1)
    scale = np.where((limit > 0) & (size > limit), limit / np.maximum(size, 1e-12), 1.0)
    return previous + delta * scale[..., None]


def ramp_packed(control: np.ndarray, previous: np.ndarray, ramp: CommandRamp,
                fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Packed controls ``(N, 8 + S)`` (:func:`~artimo.policy.runtime.crowd.pack_controls`: velocity in columns
    0-2, speed in 3) with their velocities ramped from ``previous`` ``(N, 3)``; returns ``(controls, velocities)``.

    An inactive ramp returns ``control`` itself and its velocity columns.
    """
    if not ramp.active:
        return control, np.array(control[:, 0:3], dtype=np.float64)
    vel = ramp_velocity(previous, control[:, 0:3], ramp, fps)
    out = np.array(control, dtype=np.float64)
    out[:, 0:3], out[:, 3] = vel, np.linalg.norm(vel, axis=-1)
    return out, vel

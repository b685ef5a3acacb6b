"""The OP3's source limit: what a control may ask of the pose source when it drives the servo robot.

The OP3 does not run (a run's flight phases and a human run's speed scaled to a 0.3 m leg are beyond
its 5 N m servos and its ankle strategy: ``docs/tuning.md#op3-speed-cap``), so the live loop asks the
source for a walk, no faster than :attr:`Op3SpeedCap.max_speed`, before the source sees the control:
:func:`cap_control` turns ``run`` off and shortens the stick (or the velocity) so that the resolved
speed is at most the cap. The cap is in the source's (human) metres per second; the live loop shows it
in the robot's (times the retargeting scale) in the overlay and the telemetry.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from artimo.control.command import Control, ControlConfig, resolve_control
from artimo.errors import ConfigError

__all__ = ["Op3ControlLimiter", "Op3SpeedCap", "cap_control"]


@dataclass(frozen=True)
class Op3SpeedCap:
    """The OP3's source limit.

    Attributes:
        max_speed: m/s of the source's (human-scale) command at most; None: no speed cap.
        allow_run: let ``run`` through (off: a run request walks).
        max_turn_rate: deg/s, the commanded direction of travel turns no faster (None: as asked); a sharp
            turn of the stick becomes an arc.
        allow_facing: let ``facing`` through (off: the OP3 faces where it walks, so a strafe or a walk
            backwards turns it and it walks forwards the same way; the sideways and backwards gaits
            topple it, ``docs/tuning.md#op3-speed-cap``).
    """

    max_speed: float | None = 1.0
    allow_run: bool = False
    allow_facing: bool = False
    max_turn_rate: float | None = 60.0

    def __post_init__(self) -> None:
        if self.max_speed is not None and not self.max_speed > 0:
            raise ConfigError(f"Op3SpeedCap.max_speed: expected a positive speed in m/s or None, got {self.max_speed}")
        if self.max_turn_rate is not None and not self.max_turn_rate > 0:
            raise ConfigError(f"Op3SpeedCap.max_turn_rate: expected a positive rate in deg/s or None, got "
                              f"{self.max_turn_rate}")


def cap_control(control: Control, cap: Op3SpeedCap, styles: tuple[str, ...],
                config: ControlConfig) -> tuple[Control, bool]:
    """``control`` limited to ``cap``: no run and no set facing unless allowed, and a resolved speed of at
    most ``cap.max_speed``.

    Args:
        control: the player's control.
        cap: the limit.
        styles: the source's style names (the styles' own walk speeds set a full stick's speed).
        config: the source's control speeds.

    Returns:
        the limited control (the stick or the velocity scaled down, its direction, heading and styles kept)
        and whether the limit changed it.
    """
    limited = control
    if control.run and not cap.allow_run:
        limited = dataclasses.replace(limited, run=False)
    if control.facing is not None and not cap.allow_facing:
        limited = dataclasses.replace(limited, facing=None)
    if cap.max_speed is not None:
        norm = math.hypot(*limited.stick)
        if limited.velocity is None and norm > 1.0:  # outside the unit disc: as the resolution clamps it
            limited = dataclasses.replace(limited, stick=(limited.stick[0] / norm, limited.stick[1] / norm))
        known = {k: v for k, v in limited.styles.items() if k in styles}
        speed = resolve_control(dataclasses.replace(limited, styles=known), styles, config).speed
        if speed > cap.max_speed:
            k = cap.max_speed / speed
            if limited.velocity is not None:
                limited = dataclasses.replace(limited, velocity=(k * limited.velocity[0], k * limited.velocity[1]))
            else:
                limited = dataclasses.replace(limited, stick=(k * limited.stick[0], k * limited.stick[1]))
    return limited, limited is not control


class Op3ControlLimiter:
    """:func:`cap_control` plus the turn-rate limit, frame by frame (the direction of travel is state).

    A control that moves (faster than ``stop_speed``) is turned into a world ``velocity`` command whose
    direction follows the asked one at ``cap.max_turn_rate`` at most; a control that stands keeps the
    last direction, so a walk that stops and restarts the same way does not turn.

    Args:
        cap: the limit. styles, config: the source's style names and control speeds. fps: frames per second.
        stop_speed: m/s (source scale), below this the control stands.
    """

    def __init__(self, cap: Op3SpeedCap, styles: tuple[str, ...], config: ControlConfig, fps: float,
                 stop_speed: float = 0.05) -> None:
        self.cap, self.styles, self.config, self.fps, self.stop_speed = cap, styles, config, float(fps), stop_speed
        self.reset()

    def reset(self) -> None:
        """Forget the direction of travel (the next moving control sets it as asked)."""
        self.direction: float | None = None  # rad, atan2(vx, vz) of the world velocity

    def __call__(self, control: Control) -> tuple[Control, bool]:
        """``control`` limited; and whether the limit changed it."""
        limited, capped = cap_control(control, self.cap, self.styles, self.config)
        if self.cap.max_turn_rate is None:
            return limited, capped
        known = {k: v for k, v in limited.styles.items() if k in self.styles}
        v = resolve_control(dataclasses.replace(limited, styles=known), self.styles, self.config).velocity
        speed = float(math.hypot(v[0], v[2]))
        if speed < self.stop_speed:
            return limited, capped
        asked = math.atan2(v[0], v[2])
        if self.direction is None:
            self.direction = asked
        step = math.radians(self.cap.max_turn_rate) / self.fps
        turn = math.remainder(asked - self.direction, 2 * math.pi)
        if abs(turn) <= step + 1e-12:
            self.direction = asked
            return limited, capped
        self.direction = math.remainder(self.direction + math.copysign(step, turn), 2 * math.pi)
        velocity = (speed * math.sin(self.direction), speed * math.cos(self.direction))
        return dataclasses.replace(limited, velocity=velocity), True

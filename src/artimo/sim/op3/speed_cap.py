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

__all__ = ["Op3SpeedCap", "cap_control"]


@dataclass(frozen=True)
class Op3SpeedCap:
    """The OP3's source limit.

    Attributes:
        max_speed: m/s of the source's (human-scale) command at most; None: no speed cap.
        allow_run: let ``run`` through (off: a run request walks).
    """

    max_speed: float | None = 1.0
    allow_run: bool = False

    def __post_init__(self) -> None:
        if self.max_speed is not None and not self.max_speed > 0:
            raise ConfigError(f"Op3SpeedCap.max_speed: expected a positive speed in m/s or None, got {self.max_speed}")


def cap_control(control: Control, cap: Op3SpeedCap, styles: tuple[str, ...],
                config: ControlConfig) -> tuple[Control, bool]:
    """``control`` limited to ``cap``: no run unless allowed, and a resolved speed of at most ``cap.max_speed``.

    Args:
        control: the player's control.
        cap: the limit.
        styles: the source's style names (the styles' own walk speeds set a full stick's speed).
        config: the source's control speeds.

    Returns:
        the limited control (the stick or the velocity scaled down, its direction, heading, facing and
        styles kept) and whether the limit changed it.
    """
    limited = control
    if control.run and not cap.allow_run:
        limited = dataclasses.replace(limited, run=False)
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

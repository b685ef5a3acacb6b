"""The user's control for one frame: where to go, where to face, walk or run, and the style mix.

A :class:`Control` is what a joystick, a keyboard or a control script gives the run-time controller
(:mod:`artimo.policy.runtime.controller`) each frame. Directions follow the library conventions (Y up,
right-handed, yaw ``theta`` about +Y with forward ``(sin theta, 0, cos theta)``, so yaw 0 faces +Z and
a positive yaw turns the character to its left):

- ``stick = (x, y)`` in the unit disc: ``y`` pushes along the *heading* (the camera's forward, yaw
  ``heading``), ``x`` to its right; the speed is ``|stick| * walk_speed`` (or ``run_speed`` with
  ``run``). Or ``velocity = (vx, vz)`` m/s in the world, which overrides the stick.
- ``facing``: world yaw (rad) the body should face (strafing, walking backwards); None faces the
  direction of travel (or keeps the current facing when standing).
- ``styles``: one weight in [0, 1] per style name. The data is one-hot, so fractional weights mix
  styles (the paper's style mixing; they are extrapolation for the network). Styles not named get 0.

:func:`resolve_control` checks a control against a :class:`ControlConfig` and the model's style list
and turns it into a :class:`ResolvedControl` (world velocity, facing direction, style vector). NaN
or infinite values are refused with :class:`~artimo.errors.ControlError`; out-of-range values are
clamped (logged once per kind) or, with ``out_of_range="refuse"``, refused.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping
from typing import Literal

import numpy as np

from artimo.errors import ConfigError, ControlError

__all__ = ["Control", "ControlConfig", "ResolvedControl", "resolve_control", "stick_to_world"]

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Control:
    """One frame of user control (see the module docstring for the frames and signs).

    Attributes:
        stick: ``(x, y)`` stick vector, unit disc; x right, y forward of the heading.
        heading: yaw (rad) of the stick's forward direction in the world (the camera's heading).
        velocity: ``(vx, vz)`` desired planar world velocity (m/s); overrides ``stick`` when given.
        facing: desired body yaw (rad, world); None: face the direction of travel.
        run: run instead of walk (the stick maps to ``run_speed``).
        styles: style name -> weight in [0, 1].
    """

    stick: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0
    velocity: tuple[float, float] | None = None
    facing: float | None = None
    run: bool = False
    styles: Mapping[str, float] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class ControlConfig:
    """Speeds and limits of the control.

    Attributes:
        walk_speed: speed of a full stick when walking (m/s); the median root speed of the Bandai
            walking takes is 1.2 m/s (10-90 %: 0.8-1.5).
        run_speed: speed of a full stick when running (m/s); Bandai running takes: median 2.6 m/s
            (10-90 %: 1.5-3.3). The paper's demo ran 3x faster than it walked.
        max_speed: largest accepted speed of a ``velocity`` command (m/s).
        style_speeds: ``(style, walk m/s, run m/s)`` per style: a full stick moves at the speed of the
            style asked for (for a mix, the weighted mean of its styles'), as the training takes of that
            style walk and run (:mod:`artimo.policy.data.style_gaits`); styles not listed, and controls
            without styles, use ``walk_speed`` / ``run_speed``. A ``velocity`` command is taken as given.
        out_of_range: ``"clamp"`` out-of-range values (stick outside the unit disc, weights
            outside [0, 1], speeds above ``max_speed``) with a logged warning, or ``"refuse"`` them
            with :class:`ControlError`.
    """

    walk_speed: float = 1.2
    run_speed: float = 2.8
    max_speed: float = 5.0
    out_of_range: Literal["clamp", "refuse"] = "clamp"
    style_speeds: tuple[tuple[str, float, float], ...] = ()

    def __post_init__(self) -> None:
        for entry in self.style_speeds:
            if len(entry) != 3 or not (0 < entry[1] <= entry[2] <= self.max_speed):
                raise ConfigError(f"control.style_speeds: expected (style, walk, run) with 0 < walk <= run <= "
                                  f"max_speed {self.max_speed}, got {entry!r}")
        if not (0 < self.walk_speed <= self.run_speed <= self.max_speed):
            raise ConfigError(
                f"control: need 0 < walk_speed <= run_speed <= max_speed, got {self.walk_speed}, "
                f"{self.run_speed}, {self.max_speed}"
            )
        if self.out_of_range not in ("clamp", "refuse"):
            raise ConfigError(f"control: out_of_range must be 'clamp' or 'refuse', got {self.out_of_range!r}")


@dataclasses.dataclass(frozen=True)
class ResolvedControl:
    """A checked control in the controller's terms.

    Attributes:
        velocity: ``(3,)`` desired world velocity (m/s), Y = 0.
        facing: ``(3,)`` unit world facing direction, or None to face the travel direction.
        styles: ``(S,)`` style weights in [0, 1], in the model's style order.
        speed: ``|velocity|`` (m/s).
    """

    velocity: np.ndarray
    facing: np.ndarray | None
    styles: np.ndarray
    speed: float


_warned: set[str] = set()


def _finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ControlError(f"control.{name}: expected a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise ControlError(f"control.{name}: expected a finite number, got {v}; the control is refused")
    return v


def _out_of_range(config: ControlConfig, what: str) -> None:
    if config.out_of_range == "refuse":
        raise ControlError(f"control.{what}; refused (ControlConfig.out_of_range='refuse')")
    key = what.split(" ")[0]
    if key not in _warned:
        _warned.add(key)
        log.warning("control.%s; clamped (further clamps of %s are not logged)", what, key)


def stick_to_world(stick: tuple[float, float], heading: float) -> np.ndarray:
    """World direction ``(3,)`` of a stick vector: ``y`` along the heading, ``x`` to its right.

    The right of a heading of yaw ``h`` is ``(-cos h, 0, sin h)`` (forward ``(sin h, 0, cos h)``
    rotated by -90 degrees about +Y).
    """
    x, y = stick
    s, c = math.sin(heading), math.cos(heading)
    return np.array([y * s - x * c, 0.0, y * c + x * s])


def _top_speed(control: Control, config: ControlConfig) -> float:
    """A full stick's speed: the asked styles' walk or run speed, weighted by the styles' weights
    (``config.style_speeds``), else the one walk or run speed. Weights are checked later."""
    default = config.run_speed if control.run else config.walk_speed
    table = {name: (walk, run) for name, walk, run in config.style_speeds}
    if not table or not isinstance(control.styles, Mapping):
        return default
    total, acc = 0.0, 0.0
    for name, w in control.styles.items():
        try:
            v = min(max(float(w), 0.0), 1.0)
        except (TypeError, ValueError):
            return default  # resolve_control names the bad weight
        if not math.isfinite(v) or v <= 0:
            continue
        walk, run = table.get(name, (config.walk_speed, config.run_speed))
        total, acc = total + v, acc + v * (run if control.run else walk)
    return acc / total if total > 0 else default


def resolve_control(
    control: Control, styles: tuple[str, ...], config: ControlConfig = ControlConfig()
) -> ResolvedControl:
    """Check ``control`` and express it for the controller.

    Args:
        control: the user's control.
        styles: the model's style names (:attr:`artimo.policy.data.layout.Layout.styles`).
        config: speeds and the out-of-range policy.

    Raises:
        ControlError: a NaN or infinite value, a stick or velocity that is not a pair, styles that are
            not a mapping or name an unknown style, or (with ``"refuse"``) an out-of-range value; the
            message names the field and what was expected.
    """
    heading = _finite("heading", control.heading)
    if control.velocity is not None:
        if len(control.velocity) != 2:
            raise ControlError(f"control.velocity: expected (vx, vz), got {control.velocity!r}")
        vx, vz = (_finite(f"velocity[{i}]", v) for i, v in enumerate(control.velocity))
        velocity = np.array([vx, 0.0, vz])
        speed = float(np.hypot(vx, vz))
        if speed > config.max_speed:
            _out_of_range(config, f"velocity speed {speed:.3g} m/s exceeds max_speed {config.max_speed} m/s")
            velocity *= config.max_speed / speed
            speed = config.max_speed
    else:
        if len(control.stick) != 2:
            raise ControlError(f"control.stick: expected (x, y), got {control.stick!r}")
        sx, sy = (_finite(f"stick[{i}]", v) for i, v in enumerate(control.stick))
        norm = math.hypot(sx, sy)
        if norm > 1.0 + 1e-6:
            _out_of_range(config, f"stick length {norm:.3g} is outside the unit disc")
            sx, sy = sx / norm, sy / norm
            norm = 1.0
        top = _top_speed(control, config)
        velocity = stick_to_world((sx, sy), heading) * top
        speed = float(min(norm, 1.0) * top)
    facing = None
    if control.facing is not None:
        f = _finite("facing", control.facing)
        facing = np.array([math.sin(f), 0.0, math.cos(f)])
    weights = np.zeros(len(styles))
    if not isinstance(control.styles, Mapping):
        raise ControlError(
            f"control.styles: expected a mapping of style name to weight, got {type(control.styles).__name__}"
        )
    for name, w in control.styles.items():
        if name not in styles:
            raise ControlError(f"control.styles: unknown style {name!r}; the model knows {list(styles)}")
        v = _finite(f"styles[{name!r}]", w)
        if not 0.0 <= v <= 1.0:
            _out_of_range(config, f"styles weight {name!r}={v:.3g} is outside [0, 1]")
            v = min(max(v, 0.0), 1.0)
        weights[styles.index(name)] = v
    return ResolvedControl(velocity=velocity, facing=facing, styles=weights, speed=speed)

"""Per-style speeds for the stick (issue 22, item 1): the layout's measured gaits turned into the
controller's ``control.style_speeds`` table."""

from __future__ import annotations

import dataclasses
import logging

from artimo.policy.data.layout import Layout
from artimo.policy.runtime.controller_config import ControllerConfig

__all__ = ["with_style_speeds"]

log = logging.getLogger(__name__)


def with_style_speeds(config: ControllerConfig, layout: Layout) -> ControllerConfig:
    """``config`` with ``control.style_speeds`` from the layout's per-style gaits (when
    ``config.style_speeds`` is on and the control has none).

    The default style (``config.default_style``, else ``normal`` when the model has it, else its first
    style) keeps ``control.walk_speed`` and ``run_speed``; every other style's full stick is those times
    the ratio of its median speed to the default style's in the data (elderly walks at 0.68 of normal in
    the Bandai takes: 0.82 m/s where normal walks at 1.2). A gait a style has no takes of keeps the
    default speed.
    """
    c = config.control
    if not config.style_speeds or c.style_speeds or not layout.style_gaits:
        return config
    gaits = {g.style: g for g in layout.style_gaits}
    anchor = config.default_style or ("normal" if "normal" in layout.styles else layout.styles[0])
    base = gaits.get(anchor)
    if base is None or base.walk is None:
        return config

    def scaled(value: float | None, reference: float | None, speed: float) -> float:
        return speed if value is None or not reference else speed * value / reference

    table = []
    for g in layout.style_gaits:
        walk = min(scaled(g.walk, base.walk, c.walk_speed), c.max_speed)
        run = min(max(walk, scaled(g.run, base.run, c.run_speed)), c.max_speed)
        table.append((g.style, round(walk, 4), round(run, 4)))
    log.info("per-style speeds (walk, run m/s): %s", ", ".join(f"{s} {w:.2f}/{r:.2f}" for s, w, r in table))
    return dataclasses.replace(config, control=dataclasses.replace(c, style_speeds=tuple(table)))

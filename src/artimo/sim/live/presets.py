"""Settings the live loop gives the components it drives.

``LIVE_CONTROLLER``: the run-time controller as the live path was measured and tuned with (issue 20's
play-throughs): no command ramp, LMP's blend curves (every one rising from 0 at the pivot) and style mixing
by labels. The newer defaults of :class:`~artimo.policy.runtime.controller_config.ControllerConfig` make
better generated clips (no pops at stops, 2 degrees of turn lag, mixes that blend) but the physics that
tracks the live body does not take them, measured on the six 60 s play-throughs
(``benchmarks/play_throughs.py``, shipped model):

- with the ramp, the humanoid fell and diverged once each on the two scripts that stop from a run; without
  it (the new curves kept) on none;
- with the new curves (no ramp), the OP3 under its speed limit fell 5 times in 6 runs; with LMP's curves
  once, on the style switches, where the mixes ran as rollouts;
- with all three as before: see ``benchmarks/results/play_throughs.json``.

``docs/tuning.md#transitions`` and ``#style-mixing`` hold the numbers.
"""

from __future__ import annotations

import dataclasses

from artimo.policy.runtime.command_ramp import CommandRamp
from artimo.policy.runtime.controller_config import BlendCurve, ControllerConfig

__all__ = ["LIVE_CONTROLLER"]

LIVE_CONTROLLER = dataclasses.replace(
    ControllerConfig(),
    command_ramp=CommandRamp(),
    position=BlendCurve(0.5),
    direction=BlendCurve(0.6),
    velocity=BlendCurve(0.7),
    style_mixing="labels",
)

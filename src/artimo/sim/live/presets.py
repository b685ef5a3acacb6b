"""Settings the live loop gives the components it drives.

``LIVE_CONTROLLER``: the run-time controller's defaults without the command ramp. The ramp
(:attr:`~artimo.policy.runtime.controller_config.ControllerConfig.command_ramp`) removes the kinematic
pops of starts and stops in generated clips, but the physics tracking the live body does not take its
slower stops: on the six 60 s play-throughs (``benchmarks/play_throughs.py``) the humanoid fell and
diverged once each on the two scripts that stop from a run (``start_stop``, ``let_go_at_full_run``)
with the ramp, and on none without it, everything else the same (``docs/tuning.md#transitions``).
"""

from __future__ import annotations

import dataclasses

from artimo.policy.runtime.command_ramp import CommandRamp
from artimo.policy.runtime.controller_config import ControllerConfig

__all__ = ["LIVE_CONTROLLER"]

LIVE_CONTROLLER = dataclasses.replace(ControllerConfig(), command_ramp=CommandRamp())

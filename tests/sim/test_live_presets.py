"""The live loop's controller settings: the run-time defaults without the command ramp, with LMP's blend
curves and label mixing, everything else the same (docs/tuning.md#transitions)."""

from __future__ import annotations

import dataclasses

import numpy as np

from artimo.policy.runtime.command_ramp import ramp_velocity
from artimo.policy.runtime.controller_config import ControllerConfig
from artimo.sim.live.presets import LIVE_CONTROLLER


def test_live_controller_differs_from_the_defaults_only_in_the_ramp_and_the_curves():
    default, live = dataclasses.asdict(ControllerConfig()), dataclasses.asdict(LIVE_CONTROLLER)
    differ = sorted(k for k in default if default[k] != live[k])
    assert differ == ["command_ramp", "direction", "position", "style_mixing", "velocity"]
    assert not LIVE_CONTROLLER.command_ramp.active and ControllerConfig().command_ramp.active
    assert LIVE_CONTROLLER.style_mixing == "labels"
    # LMP's curves: every one rises from 0 at the pivot
    r = np.array([0.0])
    for curve in (LIVE_CONTROLLER.position, LIVE_CONTROLLER.direction, LIVE_CONTROLLER.velocity):
        assert curve(r)[0] == 0.0


def test_without_the_ramp_a_stop_command_passes_at_once():
    v = ramp_velocity(np.array([2.8, 0.0, 0.0]), np.zeros(3), LIVE_CONTROLLER.command_ramp, 30.0)
    np.testing.assert_array_equal(v, np.zeros(3))

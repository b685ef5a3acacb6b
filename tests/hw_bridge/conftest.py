"""Fixtures of the hw_bridge tests: one harness per bus backend (the contract suite), the emulator.

The contract suite runs each test against ``MockBus`` (fake clock) and against ``DynamixelBus`` driving
the real dynamixel-sdk over the pseudo-terminal emulator (wire time off, short timeouts).
"""

from __future__ import annotations

import pytest
from _servo_harness import IDS, EmulatorHarness, MockHarness

from artimo.hw_bridge import Emulator, EmulatorConfig

HARNESSES = {"mock": MockHarness, "dynamixel": EmulatorHarness}


@pytest.fixture(params=sorted(HARNESSES))
def harness_factory(request):
    """Build harnesses of one backend (``initial`` positions optional); all are closed afterwards."""
    made = []

    def make(initial=None):
        h = HARNESSES[request.param](initial)
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()


@pytest.fixture
def harness(harness_factory):
    return harness_factory()


@pytest.fixture
def emulator():
    with Emulator(EmulatorConfig(ids=IDS, time_constant_s=0.02)) as emu:
        yield emu

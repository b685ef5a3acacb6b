"""The OP3's source limit (``LiveConfig.op3_speed``): no run, no set facing, a top speed and a turn-rate
limit on the control before the source sees it, shown in the telemetry row and the overlay; and the
OP3 walking a real take under it without a fall."""

from __future__ import annotations

import math

import numpy as np
import pytest

from artimo.control.command import Control, ControlConfig, resolve_control
from artimo.errors import ConfigError
from artimo.sim.op3.speed_cap import Op3ControlLimiter, Op3SpeedCap, cap_control

STYLES = ("fast", "slow")
CONFIG = ControlConfig(style_speeds=(("fast", 1.6, 3.5), ("slow", 0.8, 1.5)))


def _speed(control: Control) -> float:
    return resolve_control(control, STYLES, CONFIG).speed


def test_cap_turns_a_run_into_a_walk_at_the_cap_keeping_the_direction():
    asked = Control(stick=(0.6, 0.8), heading=0.4, run=True, facing=1.0, styles={"fast": 1.0})
    limited, capped = cap_control(asked, Op3SpeedCap(max_speed=1.0), STYLES, CONFIG)
    assert capped and not limited.run and limited.facing is None
    assert _speed(asked) == pytest.approx(3.5)  # a full stick's run of that style
    assert _speed(limited) == pytest.approx(1.0)  # the walk (1.6 m/s) shortened to the cap
    np.testing.assert_allclose(np.array(limited.stick) / np.hypot(*limited.stick), (0.6, 0.8))
    assert limited.heading == asked.heading and limited.styles == asked.styles


def test_cap_leaves_a_slow_walk_alone_and_scales_a_velocity_command():
    slow = Control(stick=(0.0, 1.0), styles={"slow": 1.0})
    limited, capped = cap_control(slow, Op3SpeedCap(max_speed=1.0), STYLES, CONFIG)
    assert not capped and limited is slow  # 0.8 m/s: under the cap
    fast = Control(velocity=(3.0, -4.0))
    limited, capped = cap_control(fast, Op3SpeedCap(max_speed=1.0), STYLES, CONFIG)
    assert capped and limited.velocity == pytest.approx((0.6, -0.8))
    # outside the unit disc: the resolution clamps it to a full stick, so does the cap
    wide, _ = cap_control(Control(stick=(0.0, 3.0)), Op3SpeedCap(max_speed=0.6), STYLES, CONFIG)
    assert _speed(wide) == pytest.approx(0.6)
    # unlimited: everything through
    free = Control(stick=(0.0, 1.0), run=True, facing=0.5)
    assert cap_control(free, Op3SpeedCap(max_speed=None, allow_run=True, allow_facing=True), STYLES, CONFIG) == \
        (free, False)
    with pytest.raises(ConfigError, match="max_speed"):
        Op3SpeedCap(max_speed=0.0)
    with pytest.raises(ConfigError, match="max_turn_rate"):
        Op3SpeedCap(max_turn_rate=-1.0)


def test_limiter_turns_the_direction_of_travel_at_the_rate_and_keeps_it_through_a_stop():
    limiter = Op3ControlLimiter(Op3SpeedCap(max_speed=None, max_turn_rate=60.0), STYLES, CONFIG, fps=30.0)

    def direction(c: Control) -> float:  # deg, of the resolved world velocity (atan2(vx, vz))
        v = resolve_control(c, STYLES, CONFIG).velocity
        return math.degrees(math.atan2(v[0], v[2]))

    north = Control(stick=(0.0, 1.0))  # heading 0: +z
    out, capped = limiter(north)
    assert not capped and direction(out) == pytest.approx(0.0)
    east = Control(stick=(0.0, 1.0), heading=math.pi / 2)  # a 90 degree turn of the stick
    seen = []
    for _ in range(50):
        out, capped = limiter(east)
        seen.append((direction(out), _speed(out), capped))
    # 2 degrees a frame at 30 fps, the speed of the walk kept, 45 frames to get there
    np.testing.assert_allclose([s[0] for s in seen[:45]], 2.0 * np.arange(1, 46), atol=1e-9)
    np.testing.assert_allclose([s[1] for s in seen], 1.2)
    assert all(s[2] for s in seen[:44]) and not any(s[2] for s in seen[45:])
    limiter(Control())  # a stop keeps the direction...
    out, capped = limiter(north)  # ...so the walk north turns back at the rate
    assert capped and direction(out) == pytest.approx(88.0)
    limiter.reset()
    out, capped = limiter(north)
    assert not capped and direction(out) == pytest.approx(0.0)

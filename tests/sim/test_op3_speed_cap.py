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


def _overlay_value(texts: list[tuple], key: str) -> str:
    keys, values = texts[0][2].split("\n"), texts[0][3].split("\n")
    return values[keys.index(key)] if key in keys else ""


def test_the_live_op3_walks_under_the_cap_and_shows_it_in_telemetry_and_overlay():
    # the shipped generator asked to run, strafe and walk backwards; 8 s: it walks, no faster than the
    # cap, turns at the rate, shows the cap, and stays up
    from artimo.policy.runtime.generate import GenerateConfig, default_checkpoint, load_controller
    from artimo.sim.live.loop import ControllerSource, LiveConfig, LiveLoop
    from artimo.sim.live.viewer import overlay_texts

    if not default_checkpoint().exists():
        pytest.fail(f"the shipped model is missing at {default_checkpoint()}")
    src = ControllerSource(load_controller(GenerateConfig()))
    cap = Op3SpeedCap(max_speed=0.9)
    loop = LiveLoop(src, LiveConfig(robot="op3", op3_speed=cap, reset_after_fall_s=0.0))
    scale = float(loop.retargeter.scale)
    controls = [Control(stick=(0.0, 0.0), styles={"active": 1.0}) for _ in range(15)]
    controls += [Control(stick=(0.0, 1.0), run=True, styles={"active": 1.0}) for _ in range(90)]
    controls += [Control(stick=(1.0, 0.0), facing=0.0, styles={"active": 1.0}) for _ in range(75)]
    controls += [Control(stick=(0.0, -1.0), styles={"active": 1.0}) for _ in range(60)]
    infos = [loop.step(c) for c in controls]
    rows = [i.to_json() for i in infos]
    assert all(r["speed_cap"] == pytest.approx(0.9 * scale, abs=1e-4) for r in rows)
    assert not any(r["run_allowed"] for r in rows) and all(r["capped"] for r in rows[15:])
    speeds = [math.hypot(*r["commanded_velocity"][:2]) for r in rows]
    assert max(speeds) == pytest.approx(0.9 * scale, abs=1e-3)  # active walks 1.58 m/s: held at the cap
    assert all(i.gait != "run" for i in infos)
    # the direction of the command turns 2 degrees a frame at most (60 deg/s at 30 fps)
    moving = [i.commanded_velocity[:2] for i in infos[15:]]
    turns = [math.degrees(math.acos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1, 1)))
             for a, b in zip(moving, moving[1:], strict=False)]
    assert max(turns) == pytest.approx(2.0, abs=1e-6)
    fallen = [i.frame for i in infos if i.fallen]
    assert not fallen, f"fell at frame {fallen[0]}"
    texts = overlay_texts(infos[-1], {"heading_deg": 0.0, "run": True}, 10.0, "op3", True,
                          loop.tracker.assist_cap_bw)
    assert _overlay_value(texts, "speed cap") == f"{0.9 * scale:.2f} m/s, walk only (limiting)"
    humanoid = dict(vars(infos[-1]), speed_cap=None, run_allowed=True, capped=False)
    from artimo.sim.live.loop import FrameInfo

    assert _overlay_value(overlay_texts(FrameInfo(**humanoid), {"heading_deg": 0.0, "run": False}, 10.0,
                                        "humanoid", True), "speed cap") == ""


@pytest.mark.data
def test_the_op3_plays_a_real_walk_through_turns_and_stops_without_falling(bandai_files):
    # the play-through's walking moves on a real walk (mocap playback): walk, a 90 degree stick turn,
    # a strafe asked with a facing, a stop, backwards; 12 s, limited by the default cap
    from artimo.motion import BANDAI, read_bvh
    from artimo.sim.live.loop import LiveConfig, LiveLoop, PlaybackSource

    path = next((f for f in bandai_files if f.name == "dataset-2_walk_normal_001.bvh"), None)
    if path is None:
        pytest.fail("dataset-2_walk_normal_001.bvh is not in the shared data")
    loop = LiveLoop(PlaybackSource(read_bvh(path), BANDAI), LiveConfig(robot="op3", reset_after_fall_s=0.0))
    controls = ([Control()] * 15 + [Control(stick=(0.0, 1.0))] * 75 + [Control(stick=(0.0, 1.0), heading=1.57)] * 60
                + [Control(stick=(1.0, 0.0), facing=0.0, run=True)] * 75 + [Control()] * 45
                + [Control(stick=(0.0, -1.0))] * 90)
    infos = [loop.step(c) for c in controls]
    fallen = [i.frame for i in infos if i.fallen]
    assert not fallen, f"fell at frame {fallen[0]}"
    assert np.mean([i.assist_bw for i in infos]) < 0.1  # body weights (the cap is 0.3)
    assert all(i.gait != "run" for i in infos)
    cap = LiveConfig().op3_speed.max_speed * float(loop.retargeter.scale)
    assert max(math.hypot(*i.commanded_velocity[:2]) for i in infos) <= cap + 1e-9
    # it went where it was sent: the last second's motion along the last command
    late = np.mean([i.measured_velocity[:2] for i in infos[-30:]], axis=0)
    cmd = infos[-1].commanded_velocity[:2]
    assert late @ cmd > 0.3 * np.linalg.norm(cmd) ** 2, (late, cmd)

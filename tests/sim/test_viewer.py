"""The ``artimo play`` viewer app with a stand-in for MuJoCo's passive viewer (the real one: test_play.py)."""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "policy"))

from _prepare_synth import walking_motion

from artimo.motion import BANDAI
from artimo.sim.live.input_devices import KEYMAP, CommandState
from artimo.sim.live.loop import LiveConfig, LiveLoop, PlaybackSource
from artimo.sim.live.viewer import GhostConfig, PlayApp, ViewerUnavailable, check_display, draw_ghost


@pytest.fixture(scope="module")
def walk():
    return walking_motion(seconds=2.0, swing_deg=20.0)


class FakeViewer:
    """What PlayApp uses of ``mujoco.viewer.Handle``; presses keys through the callback as frames sync."""

    def __init__(self, model, data, key_callback, keys_at):
        self.model, self.data, self.key_callback = model, data, key_callback
        self.cam = mujoco.MjvCamera()
        self.user_scn = mujoco.MjvScene(model, maxgeom=1000)
        self.texts = []
        self.syncs = 0
        self.keys_at = dict(keys_at)
        self._lock = threading.Lock()
        self.closed = False
        self.close_after: int | None = None  # syncs, then the window closes (as a user would)

    def lock(self):
        return self._lock

    def set_texts(self, texts):
        assert not self._lock.locked(), "set_texts takes the viewer's lock itself: never call it under lock()"
        self.texts = texts

    def sync(self):
        assert not self._lock.locked()
        self.syncs += 1
        for key in self.keys_at.pop(self.syncs, ()):
            self.key_callback(key)
        if self.close_after is not None and self.syncs >= self.close_after:
            self.closed = True

    def is_running(self):
        return not self.closed

    def close(self):
        self.closed = True


def test_ghost_is_the_reference_shifted_beside_the_body(walk):
    loop = LiveLoop(PlaybackSource(walk, BANDAI))
    model = loop.model
    scene = mujoco.MjvScene(model, maxgeom=500)
    ghost = mujoco.MjData(model)
    q = loop.reference_qpos.copy()
    n = draw_ghost(scene, model, ghost, q, GhostConfig(offset=(1.0, 0.0, 0.0)))
    body_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] > 0]
    assert n == len(body_geoms) == scene.ngeom
    d = mujoco.MjData(model)
    d.qpos[:] = q
    mujoco.mj_kinematics(model, d)
    for k, g in enumerate(body_geoms):
        np.testing.assert_allclose(scene.geoms[k].pos, d.geom_xpos[g] + [1.0, 0.0, 0.0], atol=1e-5)
        assert scene.geoms[k].rgba[3] < 1.0  # translucent


class PacedClock:
    """The app's pacing clock: fake time that moves only by ``sleep`` (so every frame takes exactly its
    period, however busy the host), each ``sleep`` also sleeping that long for real (the display thread
    gets the time it would have)."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += dt
        time.sleep(dt)


def test_app_runs_paced_with_keys_telemetry_and_overlay(walk, tmp_path):
    loop = LiveLoop(PlaybackSource(walk, BANDAI), LiveConfig(clips_dir=str(tmp_path / "clips")))
    state = CommandState(())
    code = {b.key: b.keycode for b in KEYMAP}
    keys = {2: [code["Up"], code["Up"], code["Up"], code["Up"]], 3: [code["F9"]]}
    made = {}

    def launch(model, data, key_callback, show_left_ui, show_right_ui):
        made["viewer"] = FakeViewer(model, data, key_callback, keys)
        return made["viewer"]

    tele = tmp_path / "t.jsonl"
    clock = PacedClock()
    app = PlayApp(loop, state, telemetry=tele, launch=launch, clock=clock, sleep=clock.sleep)
    frames = app.run(max_seconds=2.0)
    viewer = made["viewer"]
    assert viewer.closed
    # 2 s at 30 fps on the pacing clock: 60 frames, or 61 when the summed periods fall a rounding error
    # short of 2 s (was: 25 <= frames <= 62 on the wall clock, which depends on load)
    assert frames in (60, 61)
    rows = [json.loads(line) for line in tele.read_text().splitlines()]
    assert len(rows) == frames
    assert rows[-1]["commanded_velocity"] == pytest.approx([0.0, -1.2, 0.0])
    assert rows[-1]["measured_velocity"][1] < -0.4  # moving along the command
    assert {"generator", "retarget", "physics", "sync", "frame"} <= set(rows[-1]["timings_ms"])
    # paced at the frame rate: every frame one period after the last (was: 0.9/30 < median gap < 1.5/30
    # of wall time, which a busy machine stretches)
    np.testing.assert_allclose(np.diff([r["t"] for r in rows]), 1 / 30, atol=1e-4)
    # the recording started by F9 was stopped and written when the app closed
    assert rows[-1]["recording"].startswith("on")
    assert loop.last_clip is not None and (loop.last_clip / "filtered.bvh").exists()
    # camera follows the body; the overlay shows the state and the key map
    assert viewer.cam.lookat[1] < -0.3
    left, right = viewer.texts[0], viewer.texts[1]
    assert "command" in left[2] and "1.20 m/s" in left[3] and "recording" in left[2]
    assert "F9" in right[2] and "record on/off" in right[3]
    assert viewer.user_scn.ngeom > 10  # the ghost


def test_no_display_is_reported_with_the_way_out(monkeypatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("the DISPLAY check is Linux's")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ViewerUnavailable, match="no display.*artimo record"):
        check_display()


def test_a_viewer_that_fails_to_open_is_reported(walk):
    loop = LiveLoop(PlaybackSource(walk, BANDAI))

    def launch(*args, **kw):
        raise RuntimeError("GLFW: failed to create window")

    with pytest.raises(ViewerUnavailable, match="could not open.*artimo record"):
        PlayApp(loop, CommandState(()), launch=launch).run(max_seconds=0.1)


def test_assist_bar_is_scaled_to_the_cap():
    from artimo.sim.live.viewer import assist_bar

    assert assist_bar(0.15, 0.3) == "0.15 bw [#####-----] of 0.30"
    assert assist_bar(0.6, 0.3).count("#") == 10  # over the cap: full, not longer
    assert assist_bar(0.0, 0.3) == "0.00 bw [----------] of 0.30"
    assert "strict" in assist_bar(0.0, 0.0)


def test_f10_turns_the_camera_behind_the_heading_and_f8_hides_the_ghost(walk, tmp_path):
    loop = LiveLoop(PlaybackSource(walk, BANDAI), LiveConfig(clips_dir=str(tmp_path / "clips")))
    state = CommandState(())
    code = {b.key: b.keycode for b in KEYMAP}
    # F10 at sync 2, then heading +90 deg (4 x 22.5); F8 at sync 30
    keys = {2: [code["F10"], code["Up"], code["Left"], code["Left"], code["Left"], code["Left"]], 30: [code["F8"]]}
    made = {}

    def launch(model, data, key_callback, show_left_ui, show_right_ui):
        made["viewer"] = FakeViewer(model, data, key_callback, keys)
        made["viewer"].close_after = 45  # counted in syncs, which a busy machine may skip frames of
        return made["viewer"]

    tele = tmp_path / "t.jsonl"
    clock = PacedClock()
    app = PlayApp(loop, state, telemetry=tele, launch=launch, clock=clock, sleep=clock.sleep)
    app.run(max_frames=100_000)  # a hang limit: the viewer closes after 45 syncs
    viewer = made["viewer"]
    rows = [json.loads(line) for line in tele.read_text().splitlines()]
    assert rows[0]["view"] == {"follow": False, "ghost": True, "camera_azimuth_deg": 135.0}
    assert rows[-1]["view"]["follow"] is True and rows[-1]["view"]["ghost"] is False
    # heading +90 deg: looking along it is azimuth 0 (heading 0 is -y, azimuth -90); 15 % per sync
    # from 135 deg: after n syncs 135 * 0.85**n, within 5 deg after 21; here about 40 followed
    assert viewer.syncs == 45
    assert abs(viewer.cam.azimuth) < 5.0, viewer.cam.azimuth
    assert viewer.user_scn.ngeom == 0  # F8: no ghost
    left = viewer.texts[0]
    assert "look-ahead" in left[2] and "view" in left[2]
    assert "camera follows the heading, ghost off" in left[3] and "] of 0.30" in left[3]
    # the look-ahead and the latency it adds, in the telemetry and the overlay (LiveConfig's: none)
    assert rows[-1]["lookahead_frames"] == 0 and rows[-1]["lookahead_ms"] == 0.0
    assert "0 frames (+0 ms to respond)" in left[3]


def test_extra_characters_walk_their_scripts_beside_the_player(tmp_path):
    # issue 25: a few extra characters driven by scripts, advanced in one batched call (the crowd)
    from artimo.control.script import parse_control_script
    from artimo.policy.runtime.crowd import load_crowd
    from artimo.policy.runtime.generate import GenerateConfig, default_checkpoint, load_controller
    from artimo.sim.live.extras import ExtraCharacters
    from artimo.sim.live.loop import ControllerSource

    if not default_checkpoint().exists():
        pytest.fail(f"the shipped model is missing at {default_checkpoint()}")
    loop = LiveLoop(ControllerSource(load_controller(GenerateConfig())), LiveConfig(clips_dir=str(tmp_path)))
    walk = parse_control_script({"segments": [{"duration": 10.0, "stick": [0, 1]}]}, "walk")
    stand = parse_control_script({"segments": [{"duration": 10.0}]}, "stand")
    extras = ExtraCharacters(load_crowd(GenerateConfig(backend="torch"), 2), loop.humanoid, [walk, stand],
                             lift=loop.lift)
    made = {}

    def launch(model, data, key_callback, show_left_ui, show_right_ui):
        made["viewer"] = FakeViewer(model, data, key_callback, {})
        made["viewer"].close_after = 45
        return made["viewer"]

    tele = tmp_path / "t.jsonl"
    clock = PacedClock()
    app = PlayApp(loop, CommandState(loop.source.styles), telemetry=tele, launch=launch, clock=clock,
                  sleep=clock.sleep, extras=extras)
    app.run(max_frames=100_000)  # a hang limit: the viewer closes after 45 syncs
    rows = [json.loads(line) for line in tele.read_text().splitlines()]
    first, last = np.array(rows[0]["extras"]), np.array(rows[-1]["extras"])
    assert first.shape == (2, 2)
    np.testing.assert_allclose(first[:, 0], [-1.5, -3.0], atol=0.2)  # placed beside the player
    walked, stood = np.linalg.norm(last - first, axis=1)
    frames = len(rows)
    assert walked > 0.4 * 1.2 * (frames / 30.0) and stood < 0.2, (walked, stood, frames)  # 1.2 m/s commanded
    assert all("extras" in r["timings_ms"] for r in rows[1:])
    model = loop.model
    body_geoms = sum(1 for g in range(model.ngeom) if model.geom_bodyid[g] > 0)
    assert made["viewer"].user_scn.ngeom == 3 * body_geoms  # the ghost and the two extras


def test_extras_need_the_generator_and_the_viewer(tmp_path, capsys):
    from _prepare_synth import write_take

    from artimo.cli import main

    bvh = write_take(tmp_path / "walk.bvh", seconds=1.0)
    script = tmp_path / "s.json"
    script.write_text(json.dumps({"segments": [{"duration": 1.0}]}))
    assert main(["play", "--bvh", str(bvh), "--extra", str(script)]) == 1
    assert "--extra needs the viewer with the generator" in capsys.readouterr().err

"""``artimo play --headless --control SCRIPT --out DIR``: the live loop itself, driven by a control script.

The folder must hold what the live body did (not a re-tracked clip): the filtered BVH's root is the
simulated root of ``states.npz``, the telemetry has one row per frame with the script's control, and
the ``live`` summary in ``metrics.json`` agrees with the telemetry.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "policy"))

from _prepare_synth import write_take

from artimo.cli import main
from artimo.motion import read_bvh

KEYS = {"frame", "t", "control", "commanded_velocity", "reference_velocity", "measured_velocity",
        "assist_bw", "fallen", "diverged", "reset", "resets", "timings_ms", "lookahead_frames"}


def _script(path: Path, segments: list[dict]) -> Path:
    path.write_text(json.dumps({"version": 1, "segments": segments}))
    return path


def _rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_headless_playback_writes_the_live_bodys_clip_and_telemetry(tmp_path, capsys):
    bvh = write_take(tmp_path / "walk.bvh", seconds=2.0, swing_deg=20.0)
    script = _script(tmp_path / "s.json", [{"duration": 0.5}, {"duration": 1.5, "stick": [0, 1]},
                                            {"duration": 1.0, "stick": [1, 0]}])
    out = tmp_path / "session"
    assert main(["play", "--headless", "--bvh", str(bvh), "--control", str(script), "--out", str(out),
                 "--lookahead", "1"]) == 0
    assert {"reference.bvh", "filtered.bvh", "states.npz", "metrics.json", "config.json", "telemetry.jsonl",
            "live_config.json"} <= {p.name for p in out.iterdir()}
    rows = _rows(out / "telemetry.jsonl")
    assert len(rows) == 90 and [r["frame"] for r in rows] == list(range(90))  # 3 s at 30 fps
    assert KEYS <= set(rows[0])
    assert rows[10]["control"]["stick"] == [0.0, 0.0] and rows[30]["control"]["stick"] == [0.0, 1.0]
    assert rows[80]["control"]["stick"] == [1.0, 0.0]
    assert rows[30]["t"] == pytest.approx(31 / 30, abs=1e-4)  # rounded to 0.1 ms
    # the stick forward walks along heading 0 (-y in the z-up world), then sideways, as commanded
    walk = np.median([r["measured_velocity"] for r in rows[45:60]], axis=0)
    assert walk[1] < -0.3 and abs(walk[0]) < 0.25, walk
    cmd = np.array(rows[85]["commanded_velocity"][:2])
    assert abs(cmd[1]) < 1e-6 and abs(cmd[0]) > 1.0  # sideways: along x
    side = np.median([r["measured_velocity"] for r in rows[80:90]], axis=0)[:2]
    assert side @ cmd > 0.4 * cmd @ cmd, (side, cmd)
    metrics = json.loads((out / "metrics.json").read_text())
    live = metrics["live"]
    assert live["frames"] == 90 and live["falls"] == sum(
        r["fallen"] and (i == 0 or not rows[i - 1]["fallen"]) for i, r in enumerate(rows))
    assert live["diverged_frames"] == sum(r["diverged"] for r in rows) == 0
    assert live["assist_bw_mean"] == pytest.approx(np.mean([r["assist_bw"] for r in rows]), abs=1e-3)
    assert metrics["frames"] == 91  # the settled start plus one frame per step
    # filtered.bvh is the live body: its root (y-up, file units) is states.npz's simulated root (z-up, m)
    states = np.load(out / "states.npz")
    filtered = read_bvh(out / "filtered.bvh")
    hips = filtered.skeleton.index("Hips")
    _, p = filtered.global_transforms()
    q = states["qpos"]
    lift = metrics["ground_shift_mm"] / 1e3
    sim_root = np.stack([q[:, 0], q[:, 2] - lift, -q[:, 1]], axis=1)  # z-up (x, y, z) -> y-up (x, z, -y)
    np.testing.assert_allclose(p[:, hips], sim_root, atol=2e-4)
    reference = read_bvh(out / "reference.bvh")
    assert reference.num_frames == filtered.num_frames == 91
    # reference.bvh holds the poses the body tracked, frame for frame (the source ran a frame ahead)
    _, pr = reference.global_transforms()
    r = states["reference_qpos"]
    ref_root = np.stack([r[:, 0], r[:, 2] - lift, -r[:, 1]], axis=1)
    np.testing.assert_allclose(pr[:, hips], ref_root, atol=2e-4)
    assert rows[-1]["lookahead_frames"] == live["lookahead_frames"] == 1
    printed = capsys.readouterr().out
    assert "frames (3.0 s)" in printed and "look-ahead 1 frames (+33 ms)" in printed


def test_headless_needs_out_and_the_viewer_refuses_a_control_script(tmp_path, capsys):
    bvh = write_take(tmp_path / "walk.bvh", seconds=1.0)
    assert main(["play", "--headless", "--bvh", str(bvh)]) == 1
    assert "--headless needs --out" in capsys.readouterr().err
    assert main(["play", "--bvh", str(bvh), "--control", str(tmp_path / "x.json")]) == 1
    assert "go with --headless" in capsys.readouterr().err


def test_headless_refuses_a_style_the_model_does_not_know(tmp_path, capsys):
    script = _script(tmp_path / "s.json", [{"duration": 1.0, "stick": [0, 1], "styles": {"zombie": 1.0}}])
    assert main(["play", "--headless", "--control", str(script), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "zombie" in err and "normal" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_headless_generator_session_stands_walks_and_runs_without_falling(tmp_path):
    script = _script(tmp_path / "s.json", [{"duration": 1.0, "styles": {"normal": 1.0}},
                                            {"duration": 3.0, "stick": [0, 1]},
                                            {"duration": 3.0, "stick": [0, 1], "run": True}, {"duration": 2.0}])
    out = tmp_path / "session"
    assert main(["play", "--headless", "--control", str(script), "--out", str(out)]) == 0
    rows = _rows(out / "telemetry.jsonl")
    assert len(rows) == 270
    assert not any(r["fallen"] or r["diverged"] or r["reset"] for r in rows)
    speed = [math.hypot(*r["measured_velocity"][:2]) for r in rows]
    assert 0.8 < np.median(speed[90:120]) < 1.6  # walking (1.2 m/s commanded)
    assert np.median(speed[190:210]) > 2.0  # running (2.8 m/s commanded)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["live"]["falls"] == 0 and metrics["live"]["diverged_frames"] == 0
    # the clip metrics judge tracking as `artimo record` does (a mean body error over 0.5 m is a failure):
    # the streamed reference does not wait for a body that lags it, so they may count one here; both are kept
    assert metrics["metric_frames"] >= 150 and metrics["mpjpe_global_mm"] < 100

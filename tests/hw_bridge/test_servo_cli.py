"""`artimo servo` end to end: --mock and --emulate on a synthetic clip, errors, and SIGTERM/Ctrl-C
against a subprocess streaming to the emulator over its pseudo-terminal."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from _servo_harness import PacedClock

from artimo.cli import main
from artimo.hw_bridge import Emulator, EmulatorConfig, example_calibration_path, load_calibration, write_clip


@pytest.fixture(scope="module")
def clip_dir(tmp_path_factory):
    names = load_calibration(example_calibration_path()).names
    t = np.arange(45) / 30.0
    targets = 0.05 * np.sin(2 * np.pi * t)[:, None] * np.ones((1, len(names)))
    targets[3:, 12:14] = 3.0  # knees far beyond their limits after the first frames: must be clamped
    path = tmp_path_factory.mktemp("clip")
    write_clip(path, names, targets, fps=30.0)
    return path


@pytest.fixture
def paced(monkeypatch):
    """`artimo servo`'s streamer on a :class:`PacedClock` (from the monotonic clock's present, so that a
    live producer's time stamps are comparable): its cycle count is the stream's duration times its rate,
    however busy the host."""
    import artimo.hw_bridge

    class PacedStreamer(artimo.hw_bridge.Streamer):
        def __init__(self, *args, on_cycle=None) -> None:
            clock = PacedClock(time.monotonic())
            super().__init__(*args, clock=clock, sleep=clock.sleep, on_cycle=on_cycle)

    monkeypatch.setattr(artimo.hw_bridge, "Streamer", PacedStreamer)


@pytest.mark.parametrize("bus", ["--mock", "--emulate"])
def test_streams_a_clip_and_writes_stats(clip_dir, tmp_path, capsys, paced, bus):
    stats = tmp_path / "stats.json"
    rc = main(
        [
            "servo",
            bus,
            "--source",
            str(clip_dir),
            "--duration",
            "0.6",
            "--ramp-velocity",
            "3",
            "--watchdog",
            "2",  # the servos' longest (2.54 s): a loaded machine pausing the test must not trip it
            "--no-progress",
            "--stats",
            str(stats),
        ]
    )
    assert rc == 0
    out = json.loads(stats.read_text())
    s = out["summary"]
    # 0.6 s at 100 Hz on the streamer's clock: 60 cycles, none late (was: cycles >= 20 on the wall clock,
    # which a busy host did not reach: 15)
    assert s["cycles"] == 60 and s["overruns"] == 0 and s["stop_reason"] == "duration reached"
    assert set(s["limit_clamps"]) == {"r_knee", "l_knee"}
    assert out["config"]["rate_hz"] == 100.0
    assert json.loads(capsys.readouterr().out)["cycles"] == s["cycles"]


def test_live_source_says_what_is_missing(capsys, monkeypatch, tmp_path):
    # issue 23 wired the trained controller: without --live-bvh it runs (the test below); what is
    # missing is then the model, when none is shipped and no --live-checkpoint is given
    import artimo.policy.runtime.generate as generate

    monkeypatch.setattr(generate, "default_checkpoint", lambda: tmp_path / "none.safetensors")
    assert main(["servo", "--mock", "--source", "live", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "no trained model is shipped" in err and "--live-checkpoint" in err and "--live-bvh" in err


def test_clip_missing_calibrated_joints_is_an_error(tmp_path, capsys):
    write_clip(tmp_path, ["r_sho_pitch", "l_sho_pitch"], np.zeros((3, 2)), 30.0)
    assert main(["servo", "--mock", "--source", str(tmp_path), "--no-progress"]) == 1
    assert "lack calibrated joints" in capsys.readouterr().err


def test_bad_calibration_is_an_error_naming_the_file(tmp_path, clip_dir, capsys):
    bad = tmp_path / "cal.json"
    bad.write_text('{"joints": [{"name": "a", "id": 1, "sign": 1, "zero_offset": 0, "min": -1, "max": 9}]}')
    assert (
        main(["servo", "--mock", "--calibration", str(bad), "--source", str(clip_dir), "--no-progress"]) == 1
    )
    assert "cal.json" in capsys.readouterr().err


def test_no_answer_on_a_port_is_a_clear_fault(clip_dir, capsys):
    with Emulator(EmulatorConfig(ids=(1, 2))) as emu:  # the wrong servos on the bus
        assert main(["servo", "--port", emu.port, "--source", str(clip_dir), "--no-progress"]) == 1
        assert "--port needs --calibration" in capsys.readouterr().err
        assert (
            main(
                [
                    "servo",
                    "--port",
                    emu.port,
                    "--calibration",
                    str(example_calibration_path()),
                    "--source",
                    str(clip_dir),
                    "--no-progress",
                ]
            )
            == 1
        )
    assert "do not answer" in capsys.readouterr().err


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
# 128 + the signal, as a shell reports it (SIGTERM was 130 before issue 23; SIGHUP, a closed terminal or
# SSH session, used to kill the process with torque on)
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130), (signal.SIGHUP, 129)])
def test_signal_turns_torque_off_on_the_servos(clip_dir, sig, code):
    ids = tuple(range(1, 21))
    with Emulator(EmulatorConfig(ids=ids)) as emu:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "artimo.cli",
                "servo",
                "--port",
                emu.port,
                "--calibration",
                str(example_calibration_path()),
                "--source",
                str(clip_dir),
                "--loop",
                "--rx-timeout-ms",
                "30",
                "--min-rx-timeout-ms",
                "1000",  # a hang limit: the emulator's pings and replies came late at a load average of 10
                "--watchdog",
                "2",  # as above: also the streamer's own host-stall limit, on the real clock here
                "--no-progress",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            # as from a terminal: a shell's background job (e.g. CI under `nohup ... &`) ignores SIGINT,
            # which its children inherit, and Python then installs no KeyboardInterrupt handler
            preexec_fn=_default_sigint,  # noqa: PLW1509 (a signal reset, no locks taken in the child)
        )
        try:
            deadline = time.monotonic() + 30
            while not all(emu.servo(i).get("torque_enable") for i in ids):
                assert proc.poll() is None, proc.communicate()
                assert time.monotonic() < deadline, "torque never came on"
                time.sleep(0.02)
            time.sleep(0.2)
            os.kill(proc.pid, sig)
            _, err = proc.communicate(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == code, err
        assert "torque off" in err
        assert not any(emu.servo(i).get("torque_enable") for i in ids)
        assert not any(emu.servo(i).get("bus_watchdog") for i in ids)  # cleared: the next host is free


@pytest.mark.slow
@pytest.mark.data
def test_live_source_streams_the_live_op3_simulation(bandai_files, tmp_path, paced):
    pytest.importorskip("artimo.sim.live.loop", reason="the live simulation pipeline is not in this build")
    bvh = next((f for f in bandai_files if "walk" in f.name), bandai_files[0])
    stats = tmp_path / "stats.json"
    rc = main(
        [
            "servo",
            "--mock",
            "--source",
            "live",
            "--live-bvh",
            str(bvh),
            "--duration",
            "2",
            "--no-progress",
            "--stale-after",
            "0.5",
            "--torque-off-after",
            "2",
            "--ramp-velocity",
            "2",
            "--stats",
            str(stats),
        ]
    )
    assert rc == 0
    s = json.loads(stats.read_text())["summary"]
    # 2 s at 100 Hz on the streamer's clock (was: cycles > 100 on the wall clock, which a busy host may
    # not reach); the producer, the live simulation, runs on real time beside it
    assert s["stop_reason"] == "duration reached" and s["cycles"] == 200
    assert s["ramp_cycles"] < s["cycles"] and s["held_cycles"] < s["cycles"] / 4


def test_a_missing_serial_port_is_reported_once_without_the_errno_repeated(clip_dir, capsys, caplog):
    from artimo.hw_bridge import example_calibration_path

    missing = "/dev/ttyARTIMO_NONE"
    assert main(["servo", "--port", missing, "--calibration", str(example_calibration_path()), "--source",
                 str(clip_dir), "--no-progress"]) == 1
    said = capsys.readouterr().err + caplog.text
    assert said.count("cannot open serial port") == 1, said
    assert f"cannot open serial port {missing}: No such file or directory" in said
    assert "Errno" not in said and said.count(missing) == 1


@pytest.mark.slow
def test_live_source_streams_the_trained_controller(tmp_path, caplog):
    """--source live without --live-bvh: the shipped generator drives the live OP3 simulation (as
    `artimo play --robot op3` does) and its actuator commands stream to the servos. Limits that only a
    hang reaches (stale 5 s, torque off 10 s, watchdog 2 s): on a loaded host the producer is slow."""
    from artimo.policy.runtime.generate import default_checkpoint

    if not default_checkpoint().exists():
        pytest.skip("no shipped model in this build (scripts/ship_model.py builds it)")
    stats = tmp_path / "stats.json"
    with caplog.at_level(logging.INFO):
        rc = main(
            [
                "servo", "--mock", "--source", "live", "--duration", "3", "--no-progress",
                "--stale-after", "5", "--torque-off-after", "10", "--watchdog", "2", "--stats", str(stats),
            ]
        )  # fmt: skip
    assert rc == 0
    s = json.loads(stats.read_text())["summary"]
    assert s["stop_reason"] == "duration reached" and s["ramp_cycles"] < s["cycles"]
    assert s["max_tracking_error_rad"] < 0.4  # the mock servos followed (the tracking fault's threshold)
    assert any("live OP3 simulation of the trained controller" in r.getMessage() for r in caplog.records)

"""`artimo record` / `generate` refuse bad inputs and a missing renderer before any expensive work.

Each refusal is checked for its message (what was given, what to do), for nothing written, and for the
expensive stages not entered: the controller loader (ONNX export), the physics and the renderer are
replaced by functions that fail the test if called, and no progress bar appears on stderr.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

from artimo.cli import main
from artimo.sim.recording.render import check_renderer as REAL_CHECK_RENDERER

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "policy"))


def _never(stage: str):
    def fail(*args, **kwargs):
        raise AssertionError(f"the {stage} stage was entered before the inputs were checked")

    return fail


@pytest.fixture()
def guarded(monkeypatch):
    """The expensive stages, replaced by functions that fail the test."""
    import importlib

    generate = importlib.import_module("artimo.policy.runtime.generate")
    recording = importlib.import_module("artimo.sim.recording.recorder")
    render = importlib.import_module("artimo.sim.recording.render")

    monkeypatch.setattr(generate, "load_controller", _never("ONNX export / controller"))
    monkeypatch.setattr(recording, "simulate_clip", _never("physics"))
    monkeypatch.setattr(recording, "write_clip", _never("writing"))
    monkeypatch.setattr(render, "render_frames", _never("render"))
    monkeypatch.setattr(render, "check_renderer", lambda: None)  # a renderer "opens" unless a test says not


def _refused(capsys, args: list[str], *needles: str) -> str:
    assert main(args) == 1
    cap = capsys.readouterr()
    for needle in needles:
        assert needle in cap.err, f"{needle!r} not in {cap.err!r}"
    assert not re.search(r"\d+%\|", cap.err), f"a progress bar was shown before the refusal: {cap.err!r}"
    return cap.err


def test_unknown_style_is_refused_before_the_onnx_export_listing_the_known_ones(tmp_path, capsys, guarded):
    script = tmp_path / "s.json"
    script.write_text(json.dumps({"segments": [{"duration": 1, "styles": {"eldery": 1.0}}]}))
    err = _refused(capsys, ["record", "--control", str(script), "--out", str(tmp_path / "clip")],
                   "'eldery' unknown to the model", "'elderly'", str(script))
    assert "segments[0].styles" in err
    assert not (tmp_path / "clip").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]


def test_missing_checkpoint_is_refused_naming_the_path(tmp_path, capsys, guarded):
    missing = tmp_path / "nonexistent"
    err = _refused(capsys, ["record", "--checkpoint", str(missing), "--out", str(tmp_path / "clip")],
                   f"--checkpoint {missing}: model not found")
    assert "ship_model" not in err  # a path was given: no hint about building the shipped model
    assert not (tmp_path / "clip").exists()


def test_invalid_control_script_is_refused_naming_file_segment_and_key(tmp_path, capsys, guarded):
    script = tmp_path / "s.json"
    script.write_text(json.dumps({"segments": [{"duration": 1}, {"duration": 2, "sped": 1}]}))
    _refused(capsys, ["record", "--control", str(script), "--out", str(tmp_path / "clip")],
             f"{script}: segments[1]: unknown keys ['sped']")
    assert not (tmp_path / "clip").exists()


def test_unwritable_output_is_refused(tmp_path, capsys, guarded):
    afile = tmp_path / "a_file"
    afile.write_text("x")
    _refused(capsys, ["record", "--out", str(afile)], f"--out {afile}: exists and is not a folder")
    _refused(capsys, ["record", "--out", str(afile / "clip")], f"{afile} is not a folder")
    assert afile.read_text() == "x"


def test_no_renderer_is_refused_before_the_physics_saying_what_to_do(tmp_path, capsys, guarded, monkeypatch):
    import mujoco

    def no_gl(*args, **kwargs):
        raise mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    from artimo.sim.recording import render

    monkeypatch.setattr(render, "check_renderer", REAL_CHECK_RENDERER)
    _refused(capsys, ["record", "--out", str(tmp_path / "clip")],
             "cannot open an offscreen renderer", "gladLoadGL error", "MUJOCO_GL=egl", "--no-video")
    assert not (tmp_path / "clip").exists()


def test_bad_video_size_and_seconds_are_refused(tmp_path, capsys, guarded):
    _refused(capsys, ["record", "--video-size", "640by480", "--out", str(tmp_path / "c")],
             "video size '640by480': expected WIDTHxHEIGHT")
    _refused(capsys, ["record", "--seconds", "-1", "--out", str(tmp_path / "c")], "--seconds -1: expected a positive")
    _refused(capsys, ["record", "--start", "50", "--no-video", "--out", str(tmp_path / "c")],
             "--start 50: the control script lasts only 20 s")
    assert not (tmp_path / "c").exists()


def test_generate_refuses_before_the_onnx_export(tmp_path, capsys, guarded):
    script = tmp_path / "s.json"
    script.write_text(json.dumps({"segments": [{"duration": 1, "styles": {"eldery": 1.0}}]}))
    _refused(capsys, ["generate", "--control", str(script), "--out", str(tmp_path / "x.bvh")], "'eldery' unknown")
    _refused(capsys, ["generate", "--checkpoint", "/nonexistent", "--out", str(tmp_path / "x.bvh")],
             "--checkpoint /nonexistent: model not found")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]


def test_seconds_cuts_generation_and_frames_and_durations_agree(tmp_path, capsys, caplog):
    """A 3 s script recorded with --seconds 1: 1 s is generated (31 frames), and every count agrees."""
    import logging

    from _controller_oracle import tiny_checkpoint

    ckpt = tiny_checkpoint(tmp_path / "ckpt")
    script = tmp_path / "s.json"
    script.write_text(json.dumps({"segments": [{"duration": 3.0, "stick": [0, 1]}]}))
    out = tmp_path / "clip"
    with caplog.at_level(logging.INFO, logger="artimo"):
        rc = main(["record", "--control", str(script), "--checkpoint", str(ckpt), "--seconds", "1",
                   "--no-video", "--out", str(out)])
    assert "generating 1.00 s (31 frames at 30 fps)" in caplog.text  # not the script's 3 s
    m = json.loads((out / "metrics.json").read_text())
    assert rc == (3 if m["fall"] else 0)  # the untrained model's motion may topple the humanoid: exit status 3
    assert m["frames"] == 31 and m["duration_s"] == pytest.approx(1.0)
    assert "31 frames (1.00 s)" in capsys.readouterr().out
    from artimo.motion import read_bvh

    ref = read_bvh(out / "reference.bvh")
    assert ref.num_frames == 31 and ref.duration == pytest.approx(1.0)
    gen = tmp_path / "g.bvh"
    assert main(["generate", "--control", str(script), "--checkpoint", str(ckpt), "--out", str(gen),
                 "--no-progress"]) == 0
    gm = json.loads(gen.with_suffix(".metrics.json").read_text())
    assert gm["frames"] == 91 and gm["duration_s"] == pytest.approx(3.0) and read_bvh(gen).num_frames == 91

"""The clip folder: every file, valid metrics, filtered.bvh in the same skeleton, atomicity, resampling."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from sim_factory import standing_motion, tiny_skeleton

from artimo.config import load_config
from artimo.errors import ControlError
from artimo.motion import read_bvh, write_bvh
from artimo.sim.recording import recorder as recording
from artimo.sim.recording.generated import motion_from_control_script
from artimo.sim.recording.recorder import RecordConfig, record_clip
from artimo.sim.tracking.presets import RECORD_TRACK

NO_VIDEO = RecordConfig(video=False)


def _walkish(frames: int = 45, fps: float = 30.0):
    """The tiny skeleton standing while swaying its arms (a reachable, balanced reference)."""
    m = standing_motion(tiny_skeleton(), frames=frames, fps=fps)
    t = np.arange(frames) / fps
    ang = 0.4 * np.sin(2 * np.pi * t)
    for j in (5, 7):  # arms about x
        m.rotations[:, j] = np.stack([np.cos(ang / 2), np.sin(ang / 2), 0 * t, 0 * t], axis=1)
    return m


def test_clip_folder_has_all_files_and_valid_metrics(tmp_path) -> None:
    out = tmp_path / "clip"
    metrics = record_clip(_walkish(), out, NO_VIDEO)
    files = sorted(p.name for p in out.iterdir())
    assert files == sorted(["reference.bvh", "filtered.bvh", "states.npz", "metrics.json", "config.json"])
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk == metrics
    for key in ("mpjpe_global_mm", "mpjpe_local_mm", "skating_reference_mm", "skating_filtered_mm",
                "sole_corner_skating_simulation_mm",
                "penetration_mean_mm", "floating_mean_mm", "jitter_jerk_rad_s3", "assist_force_mean_bw",
                "assist_force_p95_bw", "real_time_factor", "fall", "survival"):
        assert key in metrics
    assert metrics["frames"] == 45 and not metrics["fall"] and metrics["video"] is False
    assert 0 <= metrics["mpjpe_global_mm"] < 60
    assert metrics["assist_force_p95_bw"] <= RECORD_TRACK.assist.max_force + 1e-9
    states = np.load(out / "states.npz")
    assert states["qpos"].shape[0] == 45 and states["assist"].shape == (45, 6)
    assert states["contacts"].dtype == bool and states["contacts"].shape == (45, 4)
    cfg = load_config(RecordConfig, out / "config.json")
    assert cfg == NO_VIDEO
    # filtered.bvh: the same skeleton, and its FK equals the simulated bodies (y-up, file floor level)
    ref = read_bvh(out / "reference.bvh")
    filt = read_bvh(out / "filtered.bvh")
    assert filt.skeleton.names == ref.skeleton.names and filt.num_frames == 45
    from artimo.sim.humanoid.model import Y_UP_TO_MJ, build_humanoid
    from artimo.sim.humanoid.reference import body_summary

    h = build_humanoid(filt.skeleton, feet=("FootL", "ToeL", "FootR", "ToeR"))
    q = states["qpos"].copy()
    q[:, 2] -= metrics["ground_shift_mm"] / 1e3
    joints, _, _ = body_summary(h, q)
    np.testing.assert_allclose(filt.positions()[:, h.simulated], joints @ Y_UP_TO_MJ, atol=2e-4)


def test_metrics_skating_is_the_measure_of_the_written_files(tmp_path) -> None:
    """metrics.json's foot skating equals the weighted measure recomputed from reference.bvh and filtered.bvh."""
    from artimo.motion import motion_foot_skating

    out = tmp_path / "clip"
    m = _walkish(60)
    m.translations[:, 0, 0] += 0.004 * np.arange(60)  # the whole body slides 4 mm/frame: the reference skates
    metrics = record_clip(m, out, NO_VIDEO)
    joints = tuple(metrics["skating_joints"])
    assert joints == ("FootL", "ToeL", "FootR", "ToeR")  # found from the structure (no profile), ankle/toe per leg
    ref = motion_foot_skating(read_bvh(out / "reference.bvh"), joints)
    filt = motion_foot_skating(read_bvh(out / "filtered.bvh"), joints)
    assert metrics["skating_reference_mm"] == pytest.approx(ref["overall"], abs=0.02)
    assert metrics["skating_filtered_mm"] == pytest.approx(filt["overall"], abs=0.02)
    assert metrics["skating_reference_mm"] > 1.0
    for j in joints:
        assert metrics["skating_joints"][j]["filtered_mm"] == pytest.approx(filt[j], abs=0.02)
    assert metrics["skating_ankles_reference_mm"] == pytest.approx(0.5 * (ref["FootL"] + ref["FootR"]), abs=0.02)
    assert metrics["skating_toes_filtered_mm"] == pytest.approx(0.5 * (filt["ToeL"] + filt["ToeR"]), abs=0.02)
    assert metrics["skating_ratio_filtered_over_reference"] == pytest.approx(
        metrics["skating_filtered_mm"] / metrics["skating_reference_mm"])


def test_crash_mid_recording_leaves_no_files(tmp_path, monkeypatch) -> None:
    out = tmp_path / "clip"
    real = recording.write_video

    def boom(*a, **k):
        raise RuntimeError("renderer crashed")

    monkeypatch.setattr(recording, "write_video", boom)
    with pytest.raises(RuntimeError, match="renderer crashed"):
        record_clip(_walkish(20), out, RecordConfig(video=True))
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no staging folder left behind
    monkeypatch.setattr(recording, "write_video", real)

    def stop(f):
        if f == 10:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        record_clip(_walkish(20), out, NO_VIDEO, on_frame=stop)
    assert list(tmp_path.iterdir()) == []


def test_rerecording_replaces_files_in_an_existing_folder(tmp_path) -> None:
    out = tmp_path / "clip"
    record_clip(_walkish(20), out, NO_VIDEO)
    (out / "notes.txt").write_text("mine")
    m2 = record_clip(_walkish(30), out, NO_VIDEO)
    assert m2["frames"] == 30 and (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "metrics.json").read_text())["frames"] == 30


def test_clip_at_another_frame_rate_is_resampled_with_a_note(tmp_path) -> None:
    m = _walkish(61, fps=60.0)
    metrics = record_clip(m, tmp_path / "c", NO_VIDEO)
    assert metrics["fps"] == 30.0 and metrics["frames"] == 31
    assert any("resampled from 60 fps to 30 fps" in n for n in metrics["notes"])


def test_control_script_records_generated_motion(tmp_path) -> None:
    """``artimo record --control`` runs the real controller (a tiny checkpoint) and tracks its clip."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "policy"))
    from _controller_oracle import tiny_checkpoint

    from artimo.cli import main

    ckpt = tiny_checkpoint(tmp_path / "ckpt")
    script = tmp_path / "script.json"
    script.write_text(json.dumps({"segments": [{"duration": 1.0, "stick": [0, 1]}]}))
    m = motion_from_control_script(script, checkpoint=ckpt)
    assert m.num_frames == 31 and m.fps == 30.0 and np.all(np.isfinite(m.translations))
    out = tmp_path / "clip"
    rc = main(["record", "--control", str(script), "--checkpoint", str(ckpt), "--out", str(out), "--no-video"])
    assert {"reference.bvh", "filtered.bvh", "states.npz", "metrics.json", "config.json"} <= {
        p.name for p in out.iterdir()
    }
    # the untrained model's motion may topple the humanoid: the clip is written either way, and a fall
    # is exit status 3 (`artimo record --help`)
    assert rc == (3 if json.loads((out / "metrics.json").read_text())["fall"] else 0)
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["fit_soles"] is False and cfg["humanoid"]["elliptic_cone"] is False  # generated feet slide
    with pytest.raises(ControlError, match="not found"):
        motion_from_control_script(tmp_path / "missing.json")


def test_cli_record_writes_a_clip(tmp_path, capsys) -> None:
    from artimo.cli import main

    bvh = tmp_path / "tiny.bvh"
    write_bvh(bvh, dataclasses.replace(_walkish(30), scale=0.01))
    rc = main(["record", "--bvh", str(bvh), "--out", str(tmp_path / "clip"), "--no-video", "--profile", "bandai"])
    assert rc == 1  # the tiny skeleton is not a Bandai one: a clear error, no clip
    assert "does not fit the skeleton" in capsys.readouterr().err
    assert not (tmp_path / "clip").exists()
    rc = main(["record", "--bvh", str(bvh), "--out", str(tmp_path / "clip"), "--no-video"])
    assert rc == 0
    assert (tmp_path / "clip" / "metrics.json").exists()
    assert "no fall" in capsys.readouterr().out
    cfg = json.loads((tmp_path / "clip" / "config.json").read_text())
    assert cfg["fit_soles"] is True and cfg["humanoid"]["elliptic_cone"] is True  # a mocap clip: MOCAP_HUMANOID
    rc = main(["record", "--bvh", str(bvh), "--out", str(tmp_path / "clip2"), "--no-video", "--no-fit-soles"])
    assert rc == 0 and json.loads((tmp_path / "clip2" / "config.json").read_text())["fit_soles"] is False


def test_cli_robot_op3_without_the_module_is_a_clear_error(tmp_path, capsys, monkeypatch) -> None:
    import sys

    from artimo.cli import main

    bvh = tmp_path / "tiny.bvh"
    write_bvh(bvh, dataclasses.replace(_walkish(10), scale=0.01))
    import artimo.sim.op3

    monkeypatch.setitem(sys.modules, "artimo.sim.op3.clip", None)  # as if the OP3 module were missing
    monkeypatch.delattr(artimo.sim.op3, "clip", raising=False)
    rc = main(["record", "--bvh", str(bvh), "--out", str(tmp_path / "clip"), "--no-video", "--robot", "op3"])
    assert rc == 1
    assert "--robot op3 needs artimo.sim.op3.clip" in capsys.readouterr().err
    assert not (tmp_path / "clip").exists()

"""Every fall is said: the OP3's fall criterion, `artimo record`'s summary line and exit status, the fall
record in op3.npz, and `artimo servo --source` refusing a clip whose simulation fell (issue 21, part 3)."""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from artimo.cli import main
from artimo.config import config_from_dict, config_to_dict
from artimo.errors import ServoError
from artimo.hw_bridge.sources import ClipSource, write_clip
from artimo.motion import BANDAI, Motion, Skeleton, read_bvh, write_bvh
from artimo.sim.op3.clip import Op3TrackConfig, track_op3
from artimo.sim.op3.fall import Op3FallConfig, fall_summary, fallen_bodies, op3_fall

ROOT6 = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
ZXY = ("Zrotation", "Xrotation", "Yrotation")


def _bandai_upright() -> Skeleton:
    """A skeleton with the Bandai profile's joint names standing upright in its rest pose (y up, metres,
    facing +z), so that a motion of it retargets onto the OP3 without real data."""
    spec = [("Hips", -1, (0.0, 0.95, 0.0)), ("Spine", 0, (0.0, 0.12, 0.0)), ("Chest", 1, (0.0, 0.18, 0.0)),
            ("Neck", 2, (0.0, 0.2, 0.0)), ("Head", 3, (0.0, 0.1, 0.0))]
    for s, x in (("L", 1), ("R", -1)):
        n = len(spec)
        spec += [(f"UpperArm_{s}", 2, (0.18 * x, 0.15, 0.0)), (f"LowerArm_{s}", n, (0.0, -0.28, 0.0)),
                 (f"Hand_{s}", n + 1, (0.0, -0.25, 0.0))]
    for s, x in (("L", 1), ("R", -1)):
        n = len(spec)
        spec += [(f"UpperLeg_{s}", 0, (0.09 * x, -0.05, 0.0)), (f"LowerLeg_{s}", n, (0.0, -0.41, 0.0)),
                 (f"Foot_{s}", n + 1, (0.0, -0.41, 0.0)), (f"Toes_{s}", n + 2, (0.0, -0.05, 0.13))]
    return Skeleton(names=tuple(s[0] for s in spec), parents=tuple(s[1] for s in spec),
                    offsets=np.array([s[2] for s in spec]), channels=tuple(ROOT6 if i == 0 else ZXY
                                                                           for i in range(len(spec))),
                    end_sites=((4, (0.0, 0.1, 0.0)),))


def _glide(speed: float, frames: int = 31) -> Motion:
    """The upright skeleton standing still while its root glides forward at ``speed`` m/s: the humanoid
    (bigger, stiffer assist) keeps up at 2 m/s, the OP3 is pulled over forward."""
    sk = _bandai_upright()
    rot = np.zeros((frames, sk.num_joints, 4))
    rot[..., 0] = 1.0
    tr = np.tile(sk.offsets, (frames, 1, 1)).astype(float)
    tr[:, 0, 2] += speed * np.arange(frames) / 30.0
    return Motion(sk, rot, tr, 30.0, 0.01, f"glide {speed} m/s")


def _npz(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


# -- the criterion ---------------------------------------------------------------------------------------
def test_op3_fall_finds_the_first_frame_of_either_criterion_and_a_divergence():
    ref = np.full(10, 0.5)
    head = np.full(10, 0.5)
    base = np.zeros(10)
    assert op3_fall(head, ref, base, 30.0) == {"fell": False, "fall_frame": None, "fall_time_s": None,
                                               "fall_cause": None, "fall_head_ratio": None,
                                               "fall_base_error_mm": None}
    head[6:] = 0.2  # 40% of the reference's, below the 50% line from frame 6
    m = op3_fall(head, ref, base, 30.0)
    assert m["fell"] and m["fall_frame"] == 6 and m["fall_time_s"] == pytest.approx(0.2)
    assert m["fall_cause"] == "head" and m["fall_head_ratio"] == pytest.approx(0.4)
    assert m["fall_base_error_mm"] == 0.0
    base[4:] = 0.6  # 0.6 m off from frame 4: earlier, so that is the fall
    m = op3_fall(head, ref, base, 30.0)
    assert (m["fall_frame"], m["fall_cause"], m["fall_base_error_mm"]) == (4, "base_error", pytest.approx(600.0))
    base[:] = 0.0
    base[6] = 0.7
    assert op3_fall(head, ref, base, 30.0)["fall_cause"] == "head, base_error"
    # a stricter criterion: head below 90% of the reference's, base more than 0.1 m off
    strict = Op3FallConfig(head_ratio=0.9, base_error=0.1)
    head2 = np.full(10, 0.5)
    head2[3] = 0.44
    assert op3_fall(head2, ref, np.zeros(10), 30.0)["fell"] is False
    assert op3_fall(head2, ref, np.zeros(10), 30.0, strict)["fall_frame"] == 3
    # a divergence before the criterion's frame is the fall
    m = op3_fall(head, ref, base, 10.0, diverged_frame=2)
    assert (m["fall_frame"], m["fall_time_s"], m["fall_cause"]) == (2, pytest.approx(0.2), "diverged")
    assert m["fall_head_ratio"] is None


def test_fall_summary_names_every_body():
    none = {"fall": False}
    assert fall_summary(none) == "humanoid: no fall" and fallen_bodies(none) == []
    op3 = {"fell": True, "fall_time_s": 0.7333, "fall_cause": "head", "fall_head_ratio": 0.31,
           "fall_base_error_mm": 675.4}
    m = {"fall": False, "op3": op3}
    assert fall_summary(m) == ("humanoid: no fall; op3: fell at 0.73 s (head at 31% of the reference's height, "
                               "base error 675 mm)")
    assert fallen_bodies(m) == ["op3"]
    both = {"fall": True, "fall_time_s": 1.5, "fall_frame": 45, "diverged": True, "diverged_frame": 45,
            "op3": {"fell": True, "fall_time_s": 0.2, "fall_cause": "diverged"}}
    assert fall_summary(both) == ("humanoid: fell at 1.50 s (the simulation diverged); "
                                  "op3: fell at 0.20 s (the simulation diverged)")
    assert fallen_bodies(both) == ["humanoid", "op3"]
    assert fall_summary({"fall": False, "op3": {"simulated": False}}) == "humanoid: no fall"  # retarget only


def test_track_op3_fall_matches_the_head_heights_of_its_own_simulation():
    """The fall frame, recomputed from the simulated positions with MuJoCo: the first frame whose head
    is below half the reference's (the base stays within 0.5 m here)."""
    result = track_op3(_glide(2.0), BANDAI, Op3TrackConfig())
    from artimo.sim.op3.model import build_op3_model

    model = build_op3_model()
    data = mujoco.MjData(model)
    head = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "head")

    def head_z(qpos: np.ndarray) -> np.ndarray:
        out = []
        for q in qpos:
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            out.append(data.site_xpos[head, 2])
        return np.array(out)

    low = np.flatnonzero(head_z(result.qpos) < 0.5 * head_z(result.reference_qpos))
    assert low.size and result.metrics["fall_frame"] == int(low[0])
    assert result.metrics["fell"] and result.fallen and result.metrics["fall_cause"] == "head"
    assert result.metrics["fall_time_s"] == pytest.approx(low[0] / 30.0)
    assert np.linalg.norm(result.qpos[low[0], :3] - result.reference_qpos[low[0], :3]) < 0.5
    # standing still, it does not fall
    still = track_op3(_glide(0.0), BANDAI, Op3TrackConfig())
    assert not still.fallen and still.metrics["fall_frame"] is None


def test_a_diverged_op3_simulation_is_a_fall_not_an_error(monkeypatch):
    import artimo.sim.op3.tracking as tracking

    real_step, calls = mujoco.mj_step, [0]

    def blow_up(model, data):  # the 5th frame's physics (16 steps a frame at 30 fps) goes non-finite
        real_step(model, data)
        calls[0] += 1
        if calls[0] > 4 * 16 + 3:
            data.qpos[0] = np.nan

    monkeypatch.setattr(tracking.mujoco, "mj_step", blow_up)
    result = track_op3(_glide(0.0, frames=10), BANDAI, Op3TrackConfig())
    m = result.metrics
    assert (m["fell"], m["fall_frame"], m["fall_cause"]) == (True, 5, "diverged")
    assert np.isfinite(result.qpos).all()
    np.testing.assert_array_equal(result.qpos[5:], np.broadcast_to(result.qpos[4], (5, result.qpos.shape[1])))


# -- artimo record and artimo servo, end to end ----------------------------------------------------------
def test_record_says_the_op3_fell_exits_3_and_servo_refuses_the_clip(tmp_path, capsys):
    bvh = tmp_path / "glide.bvh"
    write_bvh(bvh, _glide(2.0))
    out = tmp_path / "clip"
    rc = main(["record", "--bvh", str(bvh), "--out", str(out), "--no-video", "--robot", "op3"])
    cap = capsys.readouterr()
    metrics = json.loads((out / "metrics.json").read_text())
    op3 = metrics["op3"]
    assert rc == 3, cap.out + cap.err
    assert not metrics["fall"] and op3["fell"]  # the case: the humanoid stands, the OP3 falls
    t = op3["fall_time_s"]
    assert 0.3 < t < 1.0 and op3["fall_frame"] == round(t * 30)
    assert f"humanoid: no fall; op3: fell at {t:.2f} s (head at " in cap.out
    assert f"base error {op3['fall_base_error_mm']:.0f} mm)" in cap.out
    assert "op3 fell; the clip is written (exit status 3)" in cap.err
    assert {"reference.bvh", "filtered.bvh", "states.npz", "metrics.json", "config.json", "op3.npz"} == {
        p.name for p in out.iterdir()}
    z = _npz(out / "op3.npz")
    assert bool(z["fallen"]) and bool(z["simulated"]) and float(z["fall_time_s"]) == pytest.approx(t)
    assert int(z["fall_frame"]) == op3["fall_frame"] and str(z["fall_cause"]) == op3["fall_cause"]
    assert json.loads(str(z["fall_config"])) == config_to_dict(Op3FallConfig())
    assert config_from_dict(Op3TrackConfig, json.loads(str(z["config"]))) == Op3TrackConfig()
    # artimo servo refuses it, naming the file and the time, before any bus is opened
    rc = main(["servo", "--mock", "--source", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 1
    assert f"{out / 'op3.npz'}: recorded from an OP3 simulation that fell at {t:.2f} s" in err
    assert "--allow-fallen" in err
    with pytest.raises(ServoError, match="fell at"):
        ClipSource(out)
    # unless told to
    rc = main(["servo", "--mock", "--source", str(out), "--allow-fallen", "--duration", "0.05",
               "--ramp-velocity", "3", "--no-progress"])
    assert rc == 0


def test_record_without_a_fall_exits_0_and_servo_streams_it(tmp_path, capsys):
    bvh = tmp_path / "still.bvh"
    write_bvh(bvh, _glide(0.0))
    out = tmp_path / "clip"
    rc = main(["record", "--bvh", str(bvh), "--out", str(out), "--no-video", "--robot", "op3"])
    cap = capsys.readouterr()
    assert rc == 0, cap.out + cap.err
    assert "humanoid: no fall; op3: no fall" in cap.out and "fell" not in cap.err
    z = _npz(out / "op3.npz")
    assert not bool(z["fallen"]) and np.isnan(z["fall_time_s"]) and int(z["fall_frame"]) == -1
    source = ClipSource(out)
    assert not source.fallen and source.fall_time_s is None
    # and the humanoid alone, without --robot: its summary names only the humanoid
    assert main(["record", "--bvh", str(bvh), "--out", str(tmp_path / "h"), "--no-video"]) == 0
    assert "; humanoid: no fall" in capsys.readouterr().out


def test_record_exits_3_when_the_humanoid_falls(tmp_path, capsys):
    bvh = tmp_path / "fast.bvh"
    write_bvh(bvh, _glide(4.0))
    rc = main(["record", "--bvh", str(bvh), "--out", str(tmp_path / "clip"), "--no-video"])
    m = json.loads((tmp_path / "clip" / "metrics.json").read_text())
    cap = capsys.readouterr()
    assert rc == 3 and m["fall"]
    assert f"humanoid: fell at {m['fall_time_s']:.2f} s" in cap.out and "humanoid fell" in cap.err


def test_clip_source_on_files_that_say_nothing_or_that_a_simulation_fell(tmp_path, caplog):
    names, targets = ("a", "b"), np.zeros((4, 2))
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    np.savez(legacy / "op3.npz", joint_names=np.array(names), targets=targets, fps=np.float64(30.0))
    with caplog.at_level(logging.WARNING, logger="artimo.hw_bridge.sources"):
        assert not ClipSource(legacy).fallen
    assert "does not say whether its simulation fell" in caplog.text
    fell = tmp_path / "fell"
    fell.mkdir()
    write_clip(fell, names, targets, 30.0, fall_time_s=1.25)
    with pytest.raises(ServoError, match=re.escape(f"{fell / 'op3.npz'}: recorded from an OP3 simulation that "
                                                   "fell at 1.25 s")):
        ClipSource(fell)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="artimo.hw_bridge.sources"):
        src = ClipSource(fell, allow_fallen=True)
    assert src.fallen and src.fall_time_s == 1.25 and "fell at 1.25 s (--allow-fallen)" in caplog.text
    write_clip(tmp_path, names, targets, 30.0)
    assert not ClipSource(tmp_path).fallen


def test_help_documents_the_exit_status_and_the_override(capsys):
    with pytest.raises(SystemExit):
        main(["record", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "Exit status: 0 the clip is written and nothing fell; 3 the clip is written and a body fell" in text
    with pytest.raises(SystemExit):
        main(["servo", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--allow-fallen" in text and "refused" in text


# -- real data -------------------------------------------------------------------------------------------
def test_record_of_a_real_run_says_the_op3_fell(bandai_files, tmp_path, capsys):
    """The issue's take: on a run the OP3 falls within a second (measured at 0.60 s on run_active_001)."""
    path = next(f for f in bandai_files if f.name.startswith("dataset-2_run_"))
    assert read_bvh(path).fps == 30.0
    out = tmp_path / "run"
    rc = main(["record", "--bvh", str(path), "--seconds", "1", "--out", str(out), "--no-video", "--robot", "op3"])
    cap = capsys.readouterr()
    op3 = json.loads((out / "metrics.json").read_text())["op3"]
    assert rc == 3 and op3["fell"], cap.out
    assert f"op3: fell at {op3['fall_time_s']:.2f} s" in cap.out
    assert bool(_npz(out / "op3.npz")["fallen"])
    assert main(["servo", "--mock", "--source", str(out), "--no-progress"]) == 1

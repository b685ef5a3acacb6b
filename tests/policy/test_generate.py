"""``artimo generate``: a clip from a control script, readable by an independent BVH reader."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _controller_oracle import tiny_checkpoint

from artimo.cli import main
from artimo.motion import read_bvh
from artimo.policy.runtime.character import read_character
from artimo.policy.runtime.generate import GenerateConfig, default_checkpoint, generate, motion_from_script

SCRIPT = {"segments": [{"duration": 0.5, "styles": {"normal": 1.0}}, {"duration": 1.0, "stick": [0, 1], "turn_deg": 45},
                       {"duration": 0.5, "stick": [1, 0], "styles": {"happy": 0.5, "tired": 0.5}}]}


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return tiny_checkpoint(tmp_path_factory.mktemp("ckpt"))


@pytest.fixture()
def script(tmp_path):
    path = tmp_path / "script.json"
    path.write_text(json.dumps(SCRIPT))
    return path


def test_generate_cli_writes_a_bvh_that_bvhio_reads(tmp_path, ckpt, script):
    bvhio = pytest.importorskip("bvhio")
    out = tmp_path / "clips" / "clip.bvh"
    assert (
        main(["generate", "--control", str(script), "--out", str(out), "--checkpoint", str(ckpt), "--no-progress"]) == 0
    )
    motion = read_bvh(out)
    assert motion.num_frames == 61 and motion.fps == pytest.approx(30.0)
    ch = read_character(ckpt)
    assert motion.skeleton.names == ch.skeleton.names
    ours = motion.positions() / motion.scale
    root = bvhio.readAsHierarchy(str(out))
    for frame in (0, 30, 60):
        root.loadPose(frame)
        for name in ("Toes_L", "Hand_R", "Head"):
            got = np.array(root.filter(name)[0].PositionWorld)
            np.testing.assert_allclose(got, ours[frame, motion.skeleton.index(name)], atol=2e-3)
    cfg = json.loads(out.with_suffix(".config.json").read_text())
    assert cfg["checkpoint"] == str(ckpt) and cfg["controller"]["seed"] == 0
    metrics = json.loads(out.with_suffix(".metrics.json").read_text())
    assert metrics["frames"] == 61 and metrics["bone_length_error_mm"] < 1e-6
    # the summary's skating is the measure of artimo record, recomputed here from the written file
    from artimo.motion import motion_foot_skating

    skate = motion_foot_skating(motion, ch.profile.contact_joints)
    assert metrics["skating_mm_per_frame"] == pytest.approx(skate["overall"], abs=0.02)
    assert set(metrics["skating_joints_mm_per_frame"]) == set(ch.profile.contact_joints)


def test_generate_is_reproducible_and_the_record_hook_works(tmp_path, ckpt, script):
    a = generate(GenerateConfig(control=str(script), checkpoint=str(ckpt))).motion()
    b = motion_from_script(script, ckpt)
    np.testing.assert_array_equal(a.rotations, b.rotations)
    np.testing.assert_array_equal(a.translations, b.translations)


def test_generate_errors_are_clear(tmp_path, ckpt, script, capsys):
    missing = tmp_path / "none.safetensors"
    assert main(["generate", "--out", str(tmp_path / "x.bvh"), "--checkpoint", str(missing), "--no-progress"]) == 1
    assert "model not found" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"segments": [{"duration": 1, "styles": {"angry": 1}}]}))
    assert main(["generate", "--control", str(bad), "--out", str(tmp_path / "y.bvh"), "--checkpoint", str(ckpt),
                 "--no-progress"]) == 1
    assert "style 'angry' unknown to the model" in capsys.readouterr().err
    assert not (tmp_path / "y.bvh").exists()


def test_shipped_model_generates_if_present(tmp_path):
    if not default_checkpoint().exists():
        pytest.skip("no shipped model in this tree (built by scripts/ship_model.py)")
    from artimo.control.script import default_control_script

    rollout = generate(GenerateConfig(control=str(default_control_script())))
    motion = rollout.motion()
    assert motion.num_frames == 601
    # as `artimo generate` writes it (rotation order auto): no Euler channel swings at gimbal lock
    # (in the skeleton's ZXY the Hips jumped 45-79 degrees in 18 frames facing +-90 degrees of yaw)
    from artimo.motion import BVHConfig, format_bvh, parse_bvh

    text = format_bvh(motion, BVHConfig(rotation_order="auto"))
    rows = text.split("Frame Time:", 1)[1].splitlines()[1:]
    cols = np.array([[float(v) for v in r.split()] for r in rows if r.strip()])
    back = parse_bvh(text.encode())
    rot = [c for c, name in enumerate(n for ch in back.skeleton.channels for n in ch) if name.endswith("rotation")]
    assert int((np.abs(np.diff(cols[:, rot], axis=0)) > 45).sum()) == 0


@pytest.mark.parametrize("kind", ["transformer", "moe"])
def test_traced_network_matches_eager(tmp_path, kind):
    from artimo.policy.models.checkpoint import load_generator
    from artimo.policy.runtime.generate import TorchNetwork

    g, lay, _ = load_generator(tiny_checkpoint(tmp_path, kind=kind, weight_scale=1.0))
    traced, eager = TorchNetwork(g, seed=5), TorchNetwork(g, seed=5, jit=False)
    assert traced.module is not g  # tracing worked
    x = np.random.default_rng(0).standard_normal(lay.x.size).astype(np.float32)
    for _ in range(3):  # same latent draws from the same seed
        np.testing.assert_allclose(traced(x), eager(x), atol=1e-5)
    if g.latent_size:
        assert not np.allclose(traced(x), TorchNetwork(g, seed=5, stochastic=False)(x))


def test_checkpoint_without_character_needs_one(tmp_path, script, capsys):
    from artimo.motion import write_bvh
    from artimo.policy.models.checkpoint import export_generator

    ckpt = tiny_checkpoint(tmp_path)
    bare = export_generator(ckpt, tmp_path / "bare.safetensors")  # drops the character metadata
    assert read_character(bare) is None
    out = tmp_path / "clip.bvh"
    args = ["generate", "--control", str(script), "--out", str(out), "--checkpoint", str(bare), "--no-progress"]
    assert main(args) == 1
    assert "stores no character" in capsys.readouterr().err
    take = write_bvh(tmp_path / "take.bvh", read_character(ckpt).motion())
    assert main([*args, "--character", str(take), "--profile", "bandai"]) == 0
    assert read_bvh(out).num_frames == 61

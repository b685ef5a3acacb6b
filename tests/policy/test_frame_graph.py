"""The one-call controller frame (ControllerFrame, its ONNX export, CrowdController) against the Python controller."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from _controller_oracle import tiny_checkpoint
from safetensors.numpy import load_file

from artimo.cli import main
from artimo.control.command import Control
from artimo.control.script import default_control_script, load_control_script
from artimo.errors import ControlError
from artimo.policy.models.checkpoint import load_generator
from artimo.policy.runtime.character import read_character
from artimo.policy.runtime.controller import Controller, ControllerConfig
from artimo.policy.runtime.controller_export import write_controller_bundle
from artimo.policy.runtime.crowd import (
    CrowdController,
    OnnxFrame,
    TorchFrame,
    check_controller_parity,
    load_crowd,
    pack_controls,
)
from artimo.policy.runtime.frame_graph import ControllerFrame
from artimo.policy.runtime.frame_state import StateLayout
from artimo.policy.runtime.generate import GenerateConfig, default_checkpoint, generate
from artimo.policy.runtime.onnx_export import OnnxNetwork, export_onnx_model

SHIPPED = default_checkpoint()
needs_model = pytest.mark.skipif(not SHIPPED.exists(), reason="no shipped model in this tree (scripts/ship_model.py)")


def _bundle(ckpt, folder, config: ControllerConfig | None = None):
    """(Python controller on the ONNX network, the exported frame's files)."""
    config = config or ControllerConfig(style_mixing="labels")  # the graph's mixing
    g, lay, norm = load_generator(ckpt)
    net = export_onnx_model(g, lay, norm, folder / "network.onnx", normalized=True)
    ctl = Controller(OnnxNetwork(net, seed=config.seed), lay, norm, read_character(ckpt), config)
    return ctl, write_controller_bundle(ControllerFrame(ctl, g), ctl, folder / "controller.onnx"), net


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    if not SHIPPED.exists():
        pytest.skip("no shipped model in this tree (scripts/ship_model.py)")
    return _bundle(SHIPPED, tmp_path_factory.mktemp("frame"))


def _script_controls(seconds: float) -> list[Control]:
    one = list(load_control_script(default_control_script()).controls(30.0))
    return [one[i % len(one)] for i in range(round(seconds * 30))]


@needs_model
def test_graph_follows_the_python_controller_for_60_s(shipped):
    ctl, files, _ = shipped
    worst = check_controller_parity(files["onnx"], ctl, _script_controls(60.0))
    assert worst["positions_m"] < 1e-4 and worst["local"] < 1e-4 and worst["yaw_rad"] < 1e-4
    assert worst["x"] < 1e-4 and worst["contacts"] < 1e-4


@needs_model
def test_parity_check_sees_a_graph_of_other_settings(shipped, tmp_path):
    ctl, _, _ = shipped
    g, _, _ = load_generator(SHIPPED)
    other = Controller(ctl.network, ctl.layout, ctl.norm, ctl.character,
                       ControllerConfig(pose_blend=0.8, style_mixing="labels"))
    path = write_controller_bundle(ControllerFrame(other, g), other, tmp_path / "other.onnx")["onnx"]
    worst = check_controller_parity(path, ctl, _script_controls(1.0))
    assert worst["positions_m"] > 1e-3


def _controls(frame: int, styles: tuple[str, ...] = ("elderly", "active", "feminine")) -> list[Control]:
    """Three characters: a walk with the default style, a run turning, a strafe facing away, mixed styles."""
    return [
        Control(stick=(0.0, 1.0)) if frame > 5 else Control(),
        Control(stick=(0.0, 1.0), run=True, heading=0.02 * frame, styles={styles[0]: 1.0}),
        Control(velocity=(0.8, 0.2), facing=2.5, styles={styles[1]: 0.5, styles[2]: 0.5}),
    ]


@needs_model
def test_a_batch_matches_each_characters_own_run(shipped):
    ctl, files, net = shipped
    crowd = CrowdController(OnnxFrame(files["onnx"]), ctl, 3)
    singles = [Controller(OnnxNetwork(net), ctl.layout, ctl.norm, ctl.character, ctl.config) for _ in range(3)]
    for t in range(90):
        now = crowd.step(_controls(t))
        for i, single in enumerate(singles):
            p = single.step(_controls(t)[i])
            np.testing.assert_allclose(now.positions[i], p.positions, atol=1e-4)
            np.testing.assert_allclose(now.local[i], p.local, atol=1e-4)
            np.testing.assert_allclose(now.translations[i], p.translations, atol=1e-6)
            assert abs(now.yaw[i] - p.root_yaw) < 1e-4
    ends = crowd.poses.root
    assert np.linalg.norm(ends[0] - ends[1]) > 1.0  # the characters went their own ways


def test_latent_draws_follow_each_characters_seed(tmp_path):
    ckpt = tiny_checkpoint(tmp_path, kind="moe")  # latent 32 (LMNI does not export to ONNX)
    ctl, files, net = _bundle(ckpt, tmp_path)
    runner = OnnxFrame(files["onnx"])
    assert runner.latent > 0
    crowd = CrowdController(runner, ctl, 2, seeds=[3, 7], latent=runner.latent)
    singles = [Controller(OnnxNetwork(net, seed=s), ctl.layout, ctl.norm, ctl.character, ctl.config) for s in (3, 7)]
    control = Control(stick=(0.3, 0.8))
    for _ in range(15):
        now = crowd.step([control, control])
        for i, single in enumerate(singles):
            np.testing.assert_allclose(now.positions[i], single.step(control).positions, atol=1e-6)
    assert np.abs(now.positions[0] - now.positions[1]).max() > 1e-6  # same control, other seed: other pose


def test_torch_module_and_onnx_graph_agree(tmp_path):
    ckpt = tiny_checkpoint(tmp_path)
    ctl, files, _ = _bundle(ckpt, tmp_path)
    g, _, _ = load_generator(ckpt)
    a = CrowdController(OnnxFrame(files["onnx"]), ctl, 2)
    b = CrowdController(TorchFrame(ControllerFrame(ctl, g)), ctl, 2)
    for t in range(20):
        pa, pb = a.step(_controls(t, ctl.styles)[1:]), b.step(_controls(t, ctl.styles)[1:])
        np.testing.assert_allclose(pa.positions, pb.positions, atol=1e-6)  # float32 networks: 1e-8 apart
    np.testing.assert_allclose(a.state, b.state, atol=1e-5)


def test_a_non_finite_character_stops_the_crowd_and_nothing_is_applied(tmp_path):
    ckpt = tiny_checkpoint(tmp_path)
    ctl, files, _ = _bundle(ckpt, tmp_path)
    crowd = CrowdController(OnnxFrame(files["onnx"]), ctl, 3)
    a, _ = StateLayout.of(ctl).slices()["joints"]
    crowd.state[1, a] = np.nan  # the hips' x of character 1
    before = crowd.state.copy()
    with pytest.raises(ControlError, match=r"characters \[1\] became non-finite"):
        crowd.step([Control()] * 3)
    np.testing.assert_array_equal(np.isnan(crowd.state), np.isnan(before))
    np.testing.assert_array_equal(np.nan_to_num(crowd.state), np.nan_to_num(before))
    with pytest.raises(ControlError, match="2 controls for 3 characters"):
        crowd.step([Control()] * 2)


def test_state_layout_round_trip_and_the_bundle_describes_the_graph(tmp_path):
    ckpt = tiny_checkpoint(tmp_path)
    ctl, files, _ = _bundle(ckpt, tmp_path)
    lay = StateLayout.of(ctl)
    ctl.reset()
    ctl.run([Control(stick=(0.0, 1.0))] * 5)  # a state that is not the start
    fields = lay.controller_state(ctl)
    back = lay.unpack(lay.pack(fields, 2))
    for name, value in fields.items():
        np.testing.assert_array_equal(back[name][1], value)
    np.testing.assert_array_equal(back["root"][0], ctl.root)
    assert back["yaw"][0] == ctl.yaw
    root, yaw, pos = lay.pose_fields(lay.pack(fields, 2))  # the crowd's fast path reads the same values
    np.testing.assert_array_equal(root[1], ctl.root)
    np.testing.assert_array_equal(pos[1], ctl.pos)
    assert yaw[1] == ctl.yaw
    desc = json.loads(files["json"].read_text())
    session = ort.InferenceSession(str(files["onnx"]), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == list(desc["inputs"])
    assert [o.name for o in session.get_outputs()] == list(desc["outputs"])
    assert desc["inputs"]["state"]["shape"] == ["n", lay.size]
    assert desc["control"][-1] == {"name": "styles", "start": 8, "stop": 8 + len(ctl.styles)}
    ctl.reset()
    start = load_file(str(files["state"]))
    np.testing.assert_array_equal(start["state"], lay.pack(lay.controller_state(ctl), 1))
    hist = next(g for g in desc["state"] if g["group"] == "hist")
    block = start["state"][0, hist["start"] : hist["stop"]].reshape(hist["shape"])
    c0, c1 = hist["columns"]["h_pos"]
    np.testing.assert_array_equal(block[-1, c0:c1], ctl.root)  # an engine reads the root like this
    meta = {p.key: p.value for p in onnx.load(str(files["onnx"])).metadata_props}
    assert json.loads(meta["artimo.controller"])["styles"] == list(ctl.styles)


def test_packed_controls_resolve_like_the_controller(tmp_path):
    ckpt = tiny_checkpoint(tmp_path)
    ctl, _, _ = _bundle(ckpt, tmp_path)
    c = pack_controls([Control(stick=(0.0, 0.5), heading=np.pi / 2), Control(velocity=(0.0, 2.0), facing=0.0)], ctl)
    np.testing.assert_allclose(c[0, :4], [0.6, 0.0, 0.0, 0.6], atol=1e-12)  # half a walk stick toward +X
    assert c[0, 7] == 0.0 and c[0, 8 + ctl.styles.index(ctl.default_style)] == 1.0
    np.testing.assert_allclose(c[1, :8], [0.0, 0.0, 2.0, 2.0, 0.0, 0.0, 1.0, 1.0], atol=1e-12)


@needs_model
def test_load_crowd_runs_scripts_like_generate(tmp_path):
    a = tmp_path / "a.json"
    a.write_text(json.dumps({"version": 1, "segments": [{"duration": 1.5, "stick": [0, 1], "run": True,
                                                         "styles": {"elderly": 1.0}}, {"duration": 0.5}]}))
    b = tmp_path / "b.json"
    b.write_text(json.dumps({"version": 1, "segments": [{"duration": 1.0, "stick": [1, 0]}]}))
    crowd = load_crowd(GenerateConfig(), 2)
    rollouts = crowd.run([load_control_script(a), load_control_script(b)])
    for path, ro in zip((a, b), rollouts, strict=True):
        ref = generate(GenerateConfig(control=str(path)))
        assert len(ro.poses) == len(ref.poses)
        np.testing.assert_allclose(ro.array("positions"), ref.array("positions"), atol=1e-4)
    assert len(rollouts[0].poses) == 61 and len(rollouts[1].poses) == 31


def test_cli_generate_writes_one_clip_per_script_and_export_checks_the_graph(tmp_path):
    ckpt = tiny_checkpoint(tmp_path)
    a = tmp_path / "a.json"
    a.write_text(json.dumps({"version": 1, "segments": [{"duration": 0.5, "stick": [0, 1]}]}))
    b = tmp_path / "b.json"
    b.write_text(json.dumps({"version": 1, "segments": [{"duration": 1.0, "stick": [0, -1]}]}))
    out = tmp_path / "clips" / "c.bvh"
    assert main(["generate", "--checkpoint", str(ckpt), "--control", str(a), "--control", str(b), "--out", str(out),
                 "--no-progress", "--seed", "4"]) == 0
    for i, frames in ((0, 16), (1, 31)):
        clip = out.with_name(f"c_{i}.bvh")
        assert json.loads(clip.with_suffix(".metrics.json").read_text())["frames"] == frames
        cfg = json.loads(clip.with_suffix(".config.json").read_text())
        assert cfg["controller"]["seed"] == 4 + i and cfg["control"] == str((a, b)[i])
    onnx_out = tmp_path / "ctl.onnx"
    assert main(["export-onnx", "--checkpoint", str(ckpt), "--controller", "--out", str(onnx_out),
                 "--check-seconds", "1"]) == 0
    assert onnx_out.exists() and onnx_out.with_suffix(".json").exists()
    assert main(["export-onnx", "--checkpoint", str(ckpt), "--controller", "--out", str(onnx_out),
                 "--check-seconds", "1", "--tolerance", "-1"]) == 1
    assert not onnx_out.exists() and not onnx_out.with_suffix(".state.safetensors").exists()


def test_crowd_refuses_bad_sizes(tmp_path):
    ckpt = tiny_checkpoint(tmp_path)
    ctl, files, _ = _bundle(ckpt, tmp_path)
    with pytest.raises(ControlError, match="at least one character"):
        CrowdController(OnnxFrame(files["onnx"]), ctl, 0)
    with pytest.raises(ControlError, match="3 characters but 2 seeds"):
        CrowdController(OnnxFrame(files["onnx"]), ctl, 3, seeds=[1, 2])
    crowd = CrowdController(OnnxFrame(files["onnx"]), ctl, 2)
    with pytest.raises(ControlError, match="controls of shape"):
        crowd.step_packed(np.zeros((2, 3)))
    assert dataclasses.is_dataclass(crowd.poses)


def test_frame_ops_float64_atan2_and_yaw_rotations_match_numpy():
    import torch

    from artimo.policy.data.root import vectors_from_root_frame, vectors_to_root_frame
    from artimo.policy.runtime.frame_ops import atan2, homogeneous, yaw_matrix

    rng = np.random.default_rng(3)
    yx = rng.normal(size=(2000, 2)) * 10.0 ** rng.uniform(-6, 3, size=(2000, 1))
    yx = np.concatenate([yx, [[0.0, -2.0], [-0.0, -2.0], [1e-9, -1.0], [-1e-9, -1.0], [3.0, 0.0], [-3.0, 0.0],
                              [0.0, 5.0], [0.0, 0.0]]])  # the negative X axis from both sides, axes, zero
    got = atan2(torch.from_numpy(yx))[:, 0].numpy()
    want = np.arctan2(yx[:, 0], yx[:, 1])
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-15)  # float32 half angle + one Newton step
    yaw = rng.uniform(-np.pi, np.pi, size=5)
    sc = torch.from_numpy(np.stack([np.sin(yaw), np.cos(yaw)], -1)[:, None])  # (N, 1, 2)
    v = rng.normal(size=(5, 7, 3))
    into = (torch.from_numpy(v) @ yaw_matrix(sc)).numpy()
    np.testing.assert_allclose(into, vectors_to_root_frame(v, yaw[:, None]), atol=1e-14)
    root = rng.normal(size=(5, 1, 3))
    rows = torch.from_numpy(np.concatenate([v, np.ones((5, 7, 1))], -1))  # positions: w = 1
    out = (rows @ homogeneous(yaw_matrix(sc, transpose=True), torch.from_numpy(root))).numpy()
    np.testing.assert_allclose(out, vectors_from_root_frame(v, yaw[:, None]) + root, atol=1e-14)

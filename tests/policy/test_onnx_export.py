"""ONNX export: onnxruntime parity with PyTorch, metadata, the controller on onnxruntime, the CLI."""

from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
from _controller_oracle import tiny_checkpoint

from artimo.cli import main
from artimo.control.command import Control
from artimo.control.script import default_control_script, load_control_script
from artimo.errors import ControlError
from artimo.policy.models.checkpoint import load_generator
from artimo.policy.runtime.character import read_character
from artimo.policy.runtime.command_ramp import CommandRamp
from artimo.policy.runtime.controller import BlendCurve, Controller, ControllerConfig
from artimo.policy.runtime.generate import GenerateConfig, default_checkpoint, load_controller
from artimo.policy.runtime.onnx_export import OnnxNetwork, check_parity, export_onnx_model, quantize_int8


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return tiny_checkpoint(tmp_path_factory.mktemp("onnx"), weight_scale=1.0)


@pytest.mark.parametrize("normalized", [False, True])
def test_parity_with_pytorch(tmp_path, ckpt, normalized):
    g, lay, norm = load_generator(ckpt)
    path = export_onnx_model(g, lay, norm, tmp_path / "g.onnx", normalized=normalized)
    diff = check_parity(g, norm, path, normalized=normalized, samples=32)
    assert diff <= 1e-4
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert json.loads(meta["artimo.layout"])["y"]["size"] == lay.y.size
    assert json.loads(meta["artimo.normalized"]) is normalized
    # batch axis is dynamic, and a corrupted weight would be caught by the parity check
    net = OnnxNetwork(path)
    x = norm.x_mean if not normalized else np.zeros(lay.x.size, np.float32)
    assert net(x).shape == (lay.y.size,)
    model = onnx.load(str(path))
    w = max(model.graph.initializer, key=lambda t: np.prod(t.dims))
    arr = onnx.numpy_helper.to_array(w).copy()
    arr.flat[0] += 1.0
    w.CopyFrom(onnx.numpy_helper.from_array(arr, w.name))
    onnx.save(model, str(tmp_path / "bad.onnx"))
    assert check_parity(g, norm, tmp_path / "bad.onnx", normalized=normalized, samples=32) > 1e-3


def test_controller_on_onnxruntime_matches_torch(ckpt):
    torch_ctl = load_controller(GenerateConfig(checkpoint=str(ckpt), backend="torch"))
    onnx_ctl = load_controller(GenerateConfig(checkpoint=str(ckpt)))  # onnx is the default
    assert isinstance(onnx_ctl.network, OnnxNetwork) and not isinstance(torch_ctl.network, OnnxNetwork)
    controls = [Control(stick=(0.3, 0.8))] * 15
    a = torch_ctl.run(controls).array("positions")
    b = onnx_ctl.run(controls).array("positions")
    np.testing.assert_allclose(a, b, atol=1e-3)


def _weight_bytes(path) -> int:
    return sum(onnx.numpy_helper.to_array(t).nbytes for t in onnx.load(str(path)).graph.initializer)


def test_int8_copy_has_a_quarter_of_the_weights_and_stays_close(tmp_path, ckpt):
    g, layout, norm = load_generator(ckpt)
    f32 = export_onnx_model(g, layout, norm, tmp_path / "f32.onnx", normalized=True)
    i8 = quantize_int8(f32, tmp_path / "i8.onnx")
    assert _weight_bytes(i8) < 0.35 * _weight_bytes(f32)
    x = np.random.default_rng(0).standard_normal((64, layout.x.size)).astype(np.float32)
    a, b = OnnxNetwork(f32).session.run(None, {"x": x})[0], OnnxNetwork(i8).session.run(None, {"x": x})[0]
    err = np.abs(a - b)
    assert 0 < err.mean() < 0.05 * a.std() and err.max() < 0.5 * a.std()  # close, but not the same numbers
    # the random-weight model is chaotic, and its int8 and float32 rollouts part a little faster on the defaults
    # of issue 22 item 4 (0.051 m after 15 frames), so the bound is kept on the settings it was set on: LMP's
    # curves, no command ramp (the shipped model on the default script: int8 / float32 distance 0.9989 on the
    # defaults, 0.9998 on these settings)
    lmp = ControllerConfig(position=BlendCurve(0.5), direction=BlendCurve(0.6), velocity=BlendCurve(0.7),
                           actions=BlendCurve(0.7), command_ramp=CommandRamp())
    ctl = load_controller(GenerateConfig(checkpoint=str(ckpt), backend="onnx-int8", controller=lmp))
    ref = load_controller(GenerateConfig(checkpoint=str(ckpt), controller=lmp))
    controls = [Control(stick=(0.3, 0.8))] * 15
    d = np.linalg.norm(ctl.run(controls).array("positions") - ref.run(controls).array("positions"), axis=-1)
    assert d.max() < 0.05  # m


def _one_matmul(path, w: np.ndarray):
    """A float model ``y = x @ w`` (x: (B, K), w: (K, N))."""
    k, n = w.shape
    graph = onnx.helper.make_graph(
        [onnx.helper.make_node("MatMul", ["x", "w"], ["y"], name="mm")], "mm",
        [onnx.helper.make_tensor_value_info("x", onnx.TensorProto.FLOAT, ["batch", k])],
        [onnx.helper.make_tensor_value_info("y", onnx.TensorProto.FLOAT, ["batch", n])],
        [onnx.numpy_helper.from_array(w.astype(np.float32), "w")])
    onnx.save(onnx.helper.make_model(graph, opset_imports=[onnx.helper.make_opsetid("", 17)]), str(path))
    return path


def test_int8_products_are_exact_on_every_cpu(tmp_path):
    """The int8 engine's integer sums are exact, so its numbers do not depend on the instruction set.

    Activations at the top of the 8-bit range times weights at both ends of theirs, 256 terms per
    output: a kernel that sums pairs of products in 16 bits (U8S8 on AVX2 or AVX-512 without VNNI:
    2 * 255 * 127 > 32767) saturates here. The expected output is computed from the quantized
    model's own integers (ONNX DynamicQuantizeLinear, per-channel weights) in int64.
    """
    rng = np.random.default_rng(1)
    w = rng.choice([-1.0, 1.0], size=(256, 32)) * rng.uniform(0.5, 2.0, size=32)  # (K, N)
    i8 = quantize_int8(_one_matmul(tmp_path / "mm.onnx", w), tmp_path / "mm8.onnx")
    arrays = {t.name: onnx.numpy_helper.to_array(t) for t in onnx.load(str(i8)).graph.initializer}
    (qw,) = [a for a in arrays.values() if a.shape == w.shape]
    (sw,) = [a for a in arrays.values() if a.dtype == np.float32 and a.shape == (32,)]
    (zw,) = [a for a in arrays.values() if a.dtype == qw.dtype and a.shape == (32,)]
    assert qw.dtype == np.uint8  # U8U8: unsigned weights
    x = (rng.uniform(size=(8, 256)) < 0.9).astype(np.float32)  # (B, K) in {0, 1}: quantized to 0 or 255
    x[:, 0] = 1.0
    got = OnnxNetwork(i8).session.run(None, {"x": x})[0]
    sx = np.float32(1.0) / np.float32(255.0)  # DynamicQuantizeLinear: (max(x, 0) - min(x, 0)) / 255, zero point 0
    qx = np.clip(np.rint(x / sx), 0, 255).astype(np.int64)
    acc = qx @ (qw.astype(np.int64) - zw.astype(np.int64))  # (B, N) exact
    want = acc * (np.float64(sx) * sw.astype(np.float64))
    assert np.abs(acc).max() > 2 * 32767  # sums that a 16-bit intermediate cannot hold
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-4)
    assert (np.abs(got - x @ w) <= x @ np.abs(w) / 127.0).all()  # and it is x @ w, within a weight step per term


def test_int8_small_matrices_stay_float32(tmp_path):
    w = np.random.default_rng(2).standard_normal((12, 48))  # 576 weights < INT8_MIN_WEIGHTS
    i8 = quantize_int8(_one_matmul(tmp_path / "small.onnx", w), tmp_path / "small8.onnx")
    assert [n.op_type for n in onnx.load(str(i8)).graph.node] == ["MatMul"]
    x = np.random.default_rng(3).standard_normal((4, 12)).astype(np.float32)
    np.testing.assert_allclose(OnnxNetwork(i8).session.run(None, {"x": x})[0], x @ w, rtol=1e-5, atol=1e-5)


# Measured on the shipped model over the 600 states of a float32 rollout of the default control
# script, one call each as in the controller (docs/tuning-int8.md): mean 0.0032, max 0.041
# (normalized outputs). The bounds are 1.5x these: the integer products are exact on every CPU
# (test above), so another CPU changes only float32's last bits before an activation is rounded
# to its 8-bit grid. (The former U8S8 scheme gives mean 0.027 on an AVX2-only CPU.)
SHIPPED_INT8_MEAN_ERROR, SHIPPED_INT8_MAX_ERROR = 1.5 * 0.0032, 1.5 * 0.041


def test_int8_on_the_shipped_model_stays_within_the_measured_error(tmp_path):
    g, layout, norm = load_generator(default_checkpoint())
    f32 = export_onnx_model(g, layout, norm, tmp_path / "f32.onnx", normalized=True)
    i8 = quantize_int8(f32, tmp_path / "i8.onnx")
    assert _weight_bytes(i8) < 0.26 * _weight_bytes(f32)  # 2.25 of 8.8 MB
    net32, net8 = OnnxNetwork(f32), OnnxNetwork(i8)
    states = []

    def recording(x):
        states.append(np.array(x, np.float32))
        return net32(x)

    ctl = Controller(recording, layout, norm, read_character(default_checkpoint()))
    ctl.run(load_control_script(default_control_script()).controls(ctl.fps))
    x = np.stack(states)  # (600, dx): the states a float32 rollout visits
    err = np.abs(np.stack([net8(v) for v in x]) - np.stack([net32(v) for v in x]))  # batch 1, as the controller
    assert 0 < err.mean() <= SHIPPED_INT8_MEAN_ERROR <= 0.01, err.mean()  # 0.01: issue 18's goal
    assert err.max() <= SHIPPED_INT8_MAX_ERROR, err.max()


def test_unknown_backend_is_refused(ckpt):
    with pytest.raises(ControlError, match="onnx-int8"):
        load_controller(GenerateConfig(checkpoint=str(ckpt), backend="tensorrt"))


def test_export_cli(tmp_path, ckpt, capsys):
    out = tmp_path / "m.onnx"
    assert main(["export-onnx", "--checkpoint", str(ckpt), "--out", str(out)]) == 0
    assert out.is_file()
    assert main(["export-onnx", "--checkpoint", str(tmp_path / "missing"), "--out", str(tmp_path / "n.onnx")]) == 1
    assert "not found" in capsys.readouterr().err

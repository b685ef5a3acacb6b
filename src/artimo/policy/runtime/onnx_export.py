"""ONNX export of a generator, for game engines (the paper's demo ran in Unity) and onnxruntime.

The exported graph maps the raw condition ``x (B, dx)`` (and, for the latent models, ``z (B,
latent)``) to the raw output ``y (B, dy)``: the normalization statistics are folded into the graph,
so an engine only assembles X from the layout and reads Y back. With ``normalized=True`` the graph
is the bare network (normalized in, normalized out), which the run-time controller uses. The layout
JSON, the normalization flag and the model kind are stored in the model's metadata
(``metadata_props``: ``artimo.layout``, ``artimo.normalized``, ``artimo.model``).

Export uses PyTorch's TorchScript-based exporter (``dynamo=False``; opset 17), which needs no extra
package. :func:`check_parity` compares onnxruntime against PyTorch on random conditions.
"""

from __future__ import annotations

import json
import logging
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from artimo import __version__
from artimo.atomic import atomic_path
from artimo.errors import CheckpointError
from artimo.policy.data.layout import Layout
from artimo.policy.data.normalization import Normalization
from artimo.policy.models.generator import Generator

__all__ = ["INT8_MIN_WEIGHTS", "OPSET", "NormalizedGenerator", "OnnxNetwork", "check_parity", "export_onnx",
           "export_onnx_model", "quantize_int8"]

log = logging.getLogger(__name__)

OPSET = 17


class NormalizedGenerator(nn.Module):
    """``y = denormalize(G(normalize(x), z))``: the generator on raw features.

    Args:
        generator: the network (eval mode).
        norm: the checkpoint's statistics.
    """

    x_mean: torch.Tensor  # (dx,) buffers from the normalization statistics
    x_std: torch.Tensor
    y_mean: torch.Tensor  # (dy,)
    y_std: torch.Tensor

    def __init__(self, generator: Generator, norm: Normalization) -> None:
        super().__init__()
        self.generator = generator
        for name, value in norm.to_arrays().items():
            self.register_buffer(name, torch.from_numpy(np.asarray(value, np.float32)))

    def forward(self, x: torch.Tensor, z: torch.Tensor | None = None) -> torch.Tensor:
        xn = (x - self.x_mean) / self.x_std  # (B, dx)
        return self.generator(xn, z) * self.y_std + self.y_mean  # (B, dy)


def export_onnx_model(
    generator: Generator, layout: Layout, norm: Normalization, path: str | Path, *, normalized: bool = False
) -> Path:
    """Export ``generator`` to the ONNX file ``path`` (atomic); returns the path.

    Args:
        generator: the model (put in eval mode; dropout off, latent given as input ``z``).
        layout, norm: the checkpoint's layout and statistics (stored / folded in).
        normalized: export the bare network (normalized in and out) instead of raw features.
    """
    import onnx

    generator = generator.eval()
    module: nn.Module = generator if normalized else NormalizedGenerator(generator, norm).eval()
    x = torch.from_numpy(np.asarray(norm.x_mean, np.float32))[None]  # (1, dx)
    args: tuple = (x,)
    names = ["x"]
    axes = {"x": {0: "batch"}, "y": {0: "batch"}}
    if generator.latent_size:
        args = (x, torch.zeros(1, generator.latent_size))
        names.append("z")
        axes["z"] = {0: "batch"}
    path = Path(path)
    with atomic_path(path) as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(module, args, str(tmp), dynamo=False, input_names=names, output_names=["y"],
                          dynamic_axes=axes, opset_version=OPSET)
        model = onnx.load(str(tmp))
        meta = {"artimo.layout": layout.to_json(), "artimo.normalized": json.dumps(normalized),
                "artimo.model": type(generator).__name__, "artimo.version": __version__}
        for key, value in meta.items():
            entry = model.metadata_props.add()
            entry.key, entry.value = key, value
        onnx.checker.check_model(model)
        onnx.save(model, str(tmp))
    log.info("exported %s to %s", type(generator).__name__, path)
    return path


def export_onnx(checkpoint: str | Path, path: str | Path, *, normalized: bool = False) -> Path:
    """Export the generator of a checkpoint file or run folder (see :func:`export_onnx_model`)."""
    from artimo.policy.models.checkpoint import load_generator

    generator, layout, norm = load_generator(checkpoint)
    return export_onnx_model(generator, layout, norm, path, normalized=normalized)


#: MatMul / Gemm weights with fewer elements stay float32 in :func:`quantize_int8` (see there).
INT8_MIN_WEIGHTS = 4096


def quantize_int8(src: str | Path, dst: str | Path, min_weights: int = INT8_MIN_WEIGHTS) -> Path:
    """Write an int8 copy of the ONNX model ``src`` to ``dst`` (atomic); returns ``dst``.

    onnxruntime's dynamic quantization in its U8U8 form: the constant weights of every MatMul and
    Gemm with at least ``min_weights`` elements become *unsigned* 8-bit with one scale and zero
    point per output channel, and the activations are quantized to unsigned 8-bit per call. The
    integer products are then exact on every CPU: onnxruntime's U8U8 kernels widen both operands
    to 16 bits and accumulate in 32 bits (``VPMADDWD``; VNNI and ARM dot products are exact too),
    unlike the U8S8 form (signed weights), whose AVX2 / AVX-512 (non-VNNI) kernel sums pairs of
    products in saturating 16-bit arithmetic (``VPMADDUBSW``), so that its result depends on the
    instruction set. Smaller matrices (the shipped transformer's 12-wide token layers: 0.4 % of
    its weights) stay float32: quantizing them saves no memory and changes the motion more (foot
    skating over 60 s: +2.0 % of float32's against +0.3 %).

    On the shipped model, over the 2400 states of a float32 rollout of the default control script
    (20 s, and 60 s of it looped), one call each as in the controller, the normalized outputs differ
    from float32 by 0.0032 on average and 0.043 at most (the former U8S8 scheme: 0.027 and 0.52 on
    an AVX2-only CPU); the activations are quantized per call, so one call on a batch errs more
    (0.0048). The weights take a quarter of the bytes (8.8 MB -> 2.25 MB) and a batch-1 call about
    half float32's time on one thread. Walk speed and distance stay within 0.1 % and foot skating
    within 1.6 % of float32's on the script and on 60 s (benchmarks/results/controller.json,
    ``int8``); docs/tuning-int8.md compares the schemes measured (U8S8, ``reduce_range``, static QDQ
    with signed activations, weight-only DequantizeLinear, 8-bit MatMulNBits).

    Args:
        src, dst: the float32 model and the int8 copy to write.
        min_weights: smallest weight matrix (elements) that is quantized.
    """
    import onnx
    from onnxruntime.quantization import QuantType, quantize_dynamic

    model = onnx.load(str(src))
    products = [n for n in model.graph.node if n.op_type in ("MatMul", "Gemm")]
    if any(not n.name for n in products):
        raise CheckpointError(f"{src}: a MatMul/Gemm node has no name; cannot choose which to quantize")
    sizes = {t.name: int(np.prod(t.dims)) for t in model.graph.initializer}
    small = [n.name for n in products if sizes.get(n.input[1], min_weights) < min_weights]
    dst = Path(dst)
    with atomic_path(dst) as tmp:
        quantize_dynamic(str(src), str(tmp), weight_type=QuantType.QUInt8, per_channel=True,
                         op_types_to_quantize=["MatMul", "Gemm"], nodes_to_exclude=small,
                         extra_options={"MatMulConstBOnly": True})
    log.info("quantized %s to int8 (U8U8, %d small matrices kept float32) in %s", src, len(small), dst)
    return dst


def _session(path: str | Path, threads: int):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types
        raise CheckpointError(f"{path}: onnxruntime cannot load this model ({exc})") from exc


class OnnxNetwork:
    """An exported network as a controller network (onnxruntime, CPU).

    Args:
        path: the ``.onnx`` file (``normalized=True`` for the controller, which normalizes itself).
        seed: seed of the per-frame latent draws (latent models).
        stochastic: draw ``z ~ N(0, 1)`` each frame (latent models); else ``z = 0``.
        variation: scale of the draws (``z ~ N(0, variation^2)``).
        hold: draw once, on the first call, and reuse that draw on every later call.
        threads: onnxruntime intra-op threads (1: the real-time setting).
    """

    def __init__(self, path: str | Path, seed: int = 0, stochastic: bool = True, threads: int = 1,
                 variation: float = 1.0, hold: bool = False) -> None:
        self.variation = float(variation)
        self.hold = hold
        self._held: np.ndarray | None = None
        self.session = _session(path, threads)
        inputs = {i.name: i for i in self.session.get_inputs()}
        self.latent = int(inputs["z"].shape[1]) if "z" in inputs else 0
        self.rng = np.random.default_rng(seed)
        self.stochastic = stochastic

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """``x (dx,)`` -> ``y (dy,)``, or a batch ``(B, dx)`` -> ``(B, dy)`` (one latent draw shared by the rows)."""
        xb = np.ascontiguousarray(x, dtype=np.float32).reshape(-1, np.shape(x)[-1])  # (B, dx)
        feed = {"x": xb}
        if self.latent:
            if self._held is not None:
                z = self._held
            else:
                z = (self.rng.standard_normal((1, self.latent)) * self.variation if self.stochastic
                     else np.zeros((1, self.latent)))
                self._held = z if self.hold and self.stochastic else None
            feed["z"] = np.repeat(z.astype(np.float32), len(xb), axis=0)
        return self.session.run(None, feed)[0].reshape(*np.shape(x)[:-1], -1)  # (dy,) or (B, dy)


def check_parity(generator: Generator, norm: Normalization, path: str | Path, *, normalized: bool = False,
                 samples: int = 64, seed: int = 0) -> float:
    """Max absolute difference between PyTorch and onnxruntime outputs on random conditions.

    Conditions are drawn around the data, ``x = mean + std * N(0, 1)`` (or ``N(0, 1)`` normalized);
    latent models get random ``z`` too.
    """
    rng = np.random.default_rng(seed)
    dx = norm.x_mean.shape[0]
    x = rng.standard_normal((samples, dx)).astype(np.float32)
    if not normalized:
        x = (norm.x_mean + norm.x_std * x).astype(np.float32)
    feed = {"x": x}
    z = None
    if generator.latent_size:
        z = rng.standard_normal((samples, generator.latent_size)).astype(np.float32)
        feed["z"] = z
    module = generator.eval() if normalized else NormalizedGenerator(generator, norm).eval()
    with torch.inference_mode():
        ref = module(torch.from_numpy(x), None if z is None else torch.from_numpy(z)).numpy()
    got = _session(path, 1).run(None, feed)[0]
    return float(np.abs(got - ref).max())

"""The ``why`` section of benchmarks/crowd.py: where a one-call frame's time goes, and its lower bounds.

Counted from the ONNX graphs (no timing): the network's FLOPs per character and weight bytes (every
MatMul/Gemm, shapes by ONNX shape inference at batch 1), and the node counts by op type of the
exported frame graph and of the graph onnxruntime runs after its fusions. Measured in the same run
on one thread (thread CPU time, median of repeats): onnxruntime's float32 GEMM at the head's shapes
(batch 1, 64 and 256: the compute rate it reaches), the head alone (its three Gemm layers with the
real weights), and numpy's single-thread read bandwidth over the weights' bytes. From these: lower
bounds on the network's time, set against the goals and the measured non-network time.
"""

from __future__ import annotations

import collections
import time
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch
from onnx import helper, numpy_helper
from torch import nn

__all__ = ["NullNetwork", "why"]


class NullNetwork(nn.Module):
    """A stand-in network of one Slice (output ``dy`` zeros, normalized): the frame graph's own cost."""

    def __init__(self, dy: int) -> None:
        super().__init__()
        self.register_buffer("zero", torch.zeros(dy), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x[:, :1] * 0.0 + self.zero


def _session(model, opt_path: Path | None = None, level=ort.GraphOptimizationLevel.ORT_ENABLE_ALL):
    o = ort.SessionOptions()
    o.intra_op_num_threads, o.inter_op_num_threads = 1, 1
    o.execution_mode, o.graph_optimization_level, o.log_severity_level = ort.ExecutionMode.ORT_SEQUENTIAL, level, 3
    if opt_path is not None:
        o.optimized_model_filepath = str(opt_path)
    return ort.InferenceSession(model, o, providers=["CPUExecutionProvider"])


def _cpu_ms(fn, reps: int, warm: int = 5) -> float:
    for _ in range(warm):
        fn()
    ts = []
    for _ in range(reps):
        c = time.thread_time()
        fn()
        ts.append(time.thread_time() - c)
    return float(np.median(ts) * 1e3)


def network_counts(path: Path) -> dict:
    """FLOPs per character and float32 weight bytes of every MatMul/Gemm (head: the dense layers).

    The shapes are those onnxruntime sees at batch 1 (one profiled run without graph optimization,
    so that the nodes keep their exported names).
    """
    import json

    o = ort.SessionOptions()
    o.intra_op_num_threads, o.enable_profiling, o.log_severity_level = 1, True, 3
    o.profile_file_prefix = str(path.with_suffix(""))
    o.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    s = ort.InferenceSession(str(path), o, providers=["CPUExecutionProvider"])
    feed = {i.name: np.zeros([1 if isinstance(d, str) else d for d in i.shape], np.float32) for i in s.get_inputs()}
    s.run(None, feed)
    profile = Path(s.end_profiling())
    events = json.loads(profile.read_text())
    profile.unlink()
    model = onnx.load(str(path))
    nodes = {n.name: n for n in model.graph.node if n.op_type in ("MatMul", "Gemm")}
    inits = {t.name: list(t.dims) for t in model.graph.initializer}
    flops, weights, seen = collections.Counter(), collections.Counter(), set()
    for e in events:
        name = e["name"].removesuffix("_kernel_time")
        if e.get("cat") != "Node" or name not in nodes or name in seen:
            continue
        seen.add(name)
        node, shapes = nodes[name], [list(next(iter(x.values()))) for x in e["args"]["input_type_shape"]]
        a = shapes[0]
        b = shapes[1] if len(shapes) > 1 and node.input[1] not in inits else inits[node.input[1]]
        if node.op_type == "Gemm":
            t = {at.name: at.i for at in node.attribute}
            rows, k = (a[1], a[0]) if t.get("transA") else (a[0], a[1])
            n = b[0] if t.get("transB") else b[1]
        else:
            k, n = a[-1], b[-1]
            rows = int(np.prod(a[:-1])) if len(b) == 2 else int(np.prod(np.broadcast_shapes(a[:-2], b[:-2]))) * a[-2]
        part = "head" if "/head/" in name else "trunk"
        flops[part] += 2 * rows * k * n
        if node.input[1] in inits:
            weights[part] += 4 * k * n
    return {"flops_per_character": dict(flops), "flops_total": sum(flops.values()),
            "weight_bytes_float32": dict(weights), "weight_bytes_total": sum(weights.values())}


def graph_ops(path: Path, tmp: Path) -> dict:
    """Node counts by op type, exported and as onnxruntime runs it (extended fusions), network vs the rest."""
    out = {}
    opt = tmp / "optimized.onnx"
    _session(str(path), opt, ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED)
    for tag, p in (("exported", path), ("optimized", opt)):
        nodes = [n for n in onnx.load(str(p)).graph.node if n.op_type != "Constant"]
        net = [n for n in nodes if "/generator/" in n.name or "token" in n.name or n.op_type == "BiasGelu"]
        out[tag] = {"nodes": len(nodes), "network_nodes": len(net), "other_nodes": len(nodes) - len(net),
                    "network_ops": dict(collections.Counter(n.op_type for n in net).most_common()),
                    "other_ops": dict(collections.Counter(n.op_type for n in nodes if n not in net).most_common())}
    ops = out["optimized"]["network_ops"]
    out["fused"] = {"attention": sum(ops.get(k, 0) for k in ("Attention", "MultiHeadAttention")),
                    "layer_norm": sum(ops.get(k, 0) for k in ("LayerNormalization", "SkipLayerNormalization")),
                    "gelu": sum(ops.get(k, 0) for k in ("BiasGelu", "Gelu", "FastGelu")),
                    "matmul_with_scale_or_activation": ops.get("FusedMatMul", 0) + ops.get("FusedGemm", 0)}
    return out


def _matmul_model(weights: list[tuple[np.ndarray, np.ndarray]]) -> bytes:
    """``x -> Gemm -> Elu -> ... -> Gemm`` (the head: ELU between the layers) with the given weights."""
    nodes, inits, prev = [], [], "x"
    for i, (w, b) in enumerate(weights):
        inits += [numpy_helper.from_array(w, f"w{i}"), numpy_helper.from_array(b, f"b{i}")]
        nodes.append(helper.make_node("Gemm", [prev, f"w{i}", f"b{i}"], [f"g{i}"]))
        prev = f"g{i}"
        if i < len(weights) - 1:
            nodes.append(helper.make_node("Elu", [prev], [f"e{i}"]))
            prev = f"e{i}"
    graph = helper.make_graph(nodes, "head", [helper.make_tensor_value_info("x", onnx.TensorProto.FLOAT, ["n", None])],
                              [helper.make_tensor_value_info(prev, onnx.TensorProto.FLOAT, None)], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    return model.SerializeToString()


def _head_weights(path: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """The dense layers' ``(K, N)`` weights and biases, in order (from the network's Gemm nodes)."""
    model = onnx.load(str(path))
    inits = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}
    out = []
    for node in model.graph.node:
        if node.op_type == "Gemm" and "/head/" in node.name:
            w = inits[node.input[1]]
            if any(at.name == "transB" and at.i for at in node.attribute):
                w = w.T
            out.append((np.ascontiguousarray(w, np.float32), inits[node.input[2]].astype(np.float32)))
    return out


def gemm_rates(path: Path) -> dict:
    """onnxruntime's float32 GEMM rate (GFLOP/s) per head layer at batch 1, 64, 256; the head alone (ms)."""
    head = _head_weights(path)
    rates: dict = {}
    for i, (w, b) in enumerate(head):
        s = _session(_matmul_model([(w, b)]))
        for n in (1, 64, 256):
            x = np.random.default_rng(0).standard_normal((n, w.shape[0])).astype(np.float32)
            ms = _cpu_ms(lambda s=s, x=x: s.run(None, {"x": x}), 40 if n < 256 else 15)
            rates[f"layer{i}_{w.shape[0]}x{w.shape[1]}_n{n}_gflops"] = 2 * n * w.size / ms / 1e6
    s = _session(_matmul_model(head))
    head_ms = {}
    for n in (1, 64):
        x = np.random.default_rng(0).standard_normal((n, head[0][0].shape[0])).astype(np.float32)
        head_ms[f"n{n}_cpu_ms"] = _cpu_ms(lambda s=s, x=x: s.run(None, {"x": x}), 200 if n == 1 else 30)
    return {"gemm_gflops": rates, "head_alone": head_ms, "head_weight_bytes": int(sum(4 * w.size for w, _ in head))}


def read_bandwidth() -> dict:
    """numpy's single-thread read rate (GB/s, a sum) over 256 MB: the weights' rate if they were not in cache."""
    a = np.ones((256 << 20) // 4, np.float32)
    return {"memory_256MB_gbs": a.nbytes / _cpu_ms(a.sum, 8) / 1e6}


def why(net: Path, graph: Path, tmp: Path, results: dict) -> dict:
    """The ``why`` section (see the module docstring) from the exported network, frame graph and results."""
    counts = network_counts(net)
    rates, bw = gemm_rates(net), read_bandwidth()
    g = rates["gemm_gflops"]
    best = max(g.values())
    at64 = [v for k, v in g.items() if k.endswith("_n64_gflops")]
    fl, wb = counts["flops_total"], counts["weight_bytes_total"]
    head1 = rates["head_alone"]["n1_cpu_ms"]
    bounds = {"n1_compute_ms": fl / best / 1e6, "n1_head_alone_ms": head1,
              "n1_head_weight_read_gbs": rates["head_weight_bytes"] / head1 / 1e6,
              "n1_weights_from_memory_ms": wb / bw["memory_256MB_gbs"] / 1e6,
              "n64_compute_ms_at_head_rate": 64 * fl / float(np.mean(at64)) / 1e6,
              "n64_compute_ms_at_best_rate": 64 * fl / best / 1e6}
    measured = {}
    for n in ("n1", "n8", "n64"):
        r = results.get(n)
        if r:
            one, net_ms = r["one_call_float32"]["cpu_p50_ms"], r["network_float32"]["cpu_p50_ms"]
            measured[n] = {"one_call_float32_cpu_ms": one, "network_float32_cpu_ms": net_ms,
                           "network_int8_cpu_ms": r["network_int8"]["cpu_p50_ms"],
                           "frame_graph_alone_cpu_ms": r["frame_graph_alone"]["cpu_p50_ms"],
                           "network_then_frame_alone_cpu_ms": r["network_then_frame_graph_alone"]["cpu_p50_ms"],
                           "non_network_cpu_ms": one - net_ms}
            size = int(n[1:])
            measured[n]["network_float32_per_character_us"] = 1e3 * measured[n]["network_float32_cpu_ms"] / size
    ops = graph_ops(graph, tmp)
    return {"network": counts, "graph_ops": ops, "gemm": rates, "read_bandwidth": bw,
            "network_lower_bound_ms": bounds, "measured": measured,
            "statement": _statement(bounds, measured, rates, counts, ops)}


def _statement(bounds: dict, m: dict, rates: dict, counts: dict, ops: dict) -> list[str]:
    """The goals against the measured parts and the bounds, in words (numbers from this run)."""
    out = []
    other = ops["optimized"]["other_nodes"]
    if "n1" in m:
        a = m["n1"]
        floor = a["network_float32_cpu_ms"] + a["frame_graph_alone_cpu_ms"]
        out.append(
            f"goal 1 (p50 <= 0.5 ms): the float32 network alone takes {a['network_float32_cpu_ms']:.3f} ms CPU "
            f"(int8 {a['network_int8_cpu_ms']:.3f}); its dense head alone {bounds['n1_head_alone_ms']:.3f} ms, a "
            f"GEMV that reads {rates['head_weight_bytes'] / 1e6:.1f} MB of weights per frame at "
            f"{bounds['n1_head_weight_read_gbs']:.0f} GB/s (from cache; from memory, at numpy's single-thread read "
            f"rate here, {bounds['n1_weights_from_memory_ms']:.3f} ms); its FLOPs at the best GEMM rate measured need "
            f"{bounds['n1_compute_ms']:.3f} ms; the rest of the network is its 12-wide token blocks, node by node. "
            f"The frame graph alone (null network, {other} non-network nodes as onnxruntime runs them) costs "
            f"{a['frame_graph_alone_cpu_ms']:.3f} ms ({1e3 * a['frame_graph_alone_cpu_ms'] / other:.2f} us a node); "
            f"network + frame graph alone = {floor:.3f} ms {'>' if floor > 0.5 else '<='} 0.5 ms. The one call "
            f"measured {a['one_call_float32_cpu_ms']:.3f} ms; the network and the frame graph alone called one "
            f"after the other, {a['network_then_frame_alone_cpu_ms']:.3f} ms" + (
                ": what the one call costs above the sum is the two parts evicting each other's data and code "
                "from the caches, not the graph." if a["network_then_frame_alone_cpu_ms"]
                >= 0.9 * a["one_call_float32_cpu_ms"] else "."))
    if "n64" in m:
        a = m["n64"]
        head = rates["head_alone"]["n64_cpu_ms"]
        share = counts["flops_per_character"].get("trunk", 0) / counts["flops_total"]
        out.append(
            f"goal 2 (64 characters <= 5 ms): the network alone takes {a['network_float32_cpu_ms']:.2f} ms at batch 64 "
            f"({a['network_float32_per_character_us']:.0f} us a character). {counts['flops_total'] / 1e6:.2f} MFLOP a "
            f"character at onnxruntime's measured GEMM rate at the head's shapes need >= "
            f"{bounds['n64_compute_ms_at_head_rate']:.2f} ms (>= {bounds['n64_compute_ms_at_best_rate']:.2f} ms at "
            f"the best rate measured). The head alone runs at that rate ({head:.2f} ms); the token blocks, "
            f"{100 * share:.0f} % of the FLOPs, take the other {a['network_float32_cpu_ms'] - head:.2f} ms "
            f"(layer norm, GELU, softmax and 53 x 53 attention products on 12-wide tokens); the frame graph alone "
            f"adds {a['frame_graph_alone_cpu_ms']:.2f} ms (one call measured: {a['one_call_float32_cpu_ms']:.2f} ms).")
    return out

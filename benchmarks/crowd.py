"""One call per frame and crowds (issue 25, goals 1 and 2): the controller frame graph against the Python controller.

Measured on one thread (``torch.set_num_threads(1)``, onnxruntime ``intra_op_num_threads=1``), in the
same process, timed round-robin in blocks so that load on a shared machine hits every case alike:

- **baseline**: the Python :class:`~artimo.policy.runtime.controller.Controller` frame with the
  onnxruntime network (``Controller.step``: control, features, network, reading), one controller per
  character, stepped one after the other (N = 1, 8, 64);
- **one call**: :class:`~artimo.policy.runtime.crowd.CrowdController` with the exported frame graph
  (:mod:`~artimo.policy.runtime.controller_export`), float32 and int8 network, one ``session.run``
  for all N characters per frame (``step``: the controls resolved and packed in Python, then the
  call); ``step_packed`` (controls already packed, as an engine feeds them) too;
- **network alone** at batch N (float32, int8): the floor of the one-call frame;
- **frame graph alone**: the exported frame with a null network (one Slice in its place), ``step_packed``:
  what the graph's non-network part (control, features, reading, packing) costs; and the network
  alone then the frame graph alone, as two calls one after the other (their cache interplay).

A ``why`` section states, measured in the same run, why a goal is not met: the network's FLOPs per
character and weight bytes counted from its ONNX graph (every MatMul/Gemm, shapes by ONNX shape
inference at batch 1), onnxruntime's own single-thread float32 GEMM throughput at the head's shapes
and batch 64, the head alone (its three Gemm layers, real weights) at batch 1 and 64, this CPU's
single-thread read bandwidth (numpy sum over the weights' size), the lower bounds these imply for
the network, and the measured non-network time; plus the node counts by op type of the exported
graph and of the one onnxruntime runs after its fusions (which of attention, layer norm and GELU it fuses).

Per case: wall-clock p50/p99 per frame (ms) and the thread CPU time per frame (ms, p50), and
ratios baseline / one call. The load average is recorded at start and end: on a shared, loaded
machine wall times (p99 above all) include waiting for a core; the CPU times are the better
measure there, and a quiet machine should be used for the goal's wall-clock numbers.

Goals: one frame p50 <= 0.5 ms and p99 <= 1 ms (N = 1); 64 characters <= 5 ms a frame.

Usage: ``python benchmarks/crowd.py [--frames 600] [--block 25]`` (the shipped model).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from _common import machine_info, write_result
from artimo.control.command import Control
from artimo.policy.models.checkpoint import load_generator
from artimo.policy.runtime.character import read_character
from artimo.policy.runtime.controller import Controller, ControllerConfig
from artimo.policy.runtime.controller_export import export_controller_onnx
from artimo.policy.runtime.crowd import CrowdController, OnnxFrame, pack_controls
from artimo.policy.runtime.frame_graph import ControllerFrame
from artimo.policy.runtime.generate import default_checkpoint
from artimo.policy.runtime.onnx_export import OnnxNetwork, _session, export_onnx_model, quantize_int8
from crowd_why import NullNetwork, why


def _controls(n: int, t: int) -> list[Control]:
    """N characters walking and running in different directions and styles (changing over time)."""
    styles = ("normal", "elderly", "active", "feminine")
    return [Control(stick=(np.sin(0.3 * i), np.cos(0.3 * i)), run=i % 3 == 0, heading=0.01 * t,
                    styles={styles[i % len(styles)]: 1.0}) for i in range(n)]


def _stats(wall: list[float], cpu: list[float]) -> dict[str, float]:
    w, c = np.asarray(wall) * 1e3, np.asarray(cpu) * 1e3
    return {"p50_ms": float(np.percentile(w, 50)), "p99_ms": float(np.percentile(w, 99)),
            "cpu_p50_ms": float(np.percentile(c, 50)), "cpu_mean_ms": float(c.mean()), "frames": len(w)}


def _round_robin(cases: dict, frames: int, block: int, resets: dict) -> dict[str, dict[str, float]]:
    wall: dict[str, list[float]] = {k: [] for k in cases}
    cpu: dict[str, list[float]] = {k: [] for k in cases}
    for fn in cases.values():
        for t in range(5):
            fn(t)
    done = 0
    while done < frames:
        for reset in resets.values():
            reset()
        for name, fn in cases.items():
            for t in range(block):
                c0, w0 = time.thread_time(), time.perf_counter()
                fn(t)
                wall[name].append(time.perf_counter() - w0)
                cpu[name].append(time.thread_time() - c0)
        done += block
    return {k: _stats(wall[k], cpu[k]) for k in cases}


#: the frame graph's style mixing (and so the single controllers' it is compared with)
LABELS = ControllerConfig(style_mixing="labels")


def _measure(n: int, frames: int, block: int, nets: dict, graphs: dict, ctl_args: tuple) -> dict:
    """The cases for N characters."""
    singles = [Controller(nets["float32"], *ctl_args) for _ in range(n)]
    crowds = {k: CrowdController(OnnxFrame(p), singles[0], n) for k, p in graphs.items() if k != "null"}
    frame_only = CrowdController(OnnxFrame(graphs["null"]), singles[0], n)
    ctl = {t: _controls(n, t) for t in range(block)}
    packed = {t: pack_controls(ctl[t], singles[0]) for t in range(block)}
    x = np.zeros((n, ctl_args[0].x.size), np.float32)
    sessions = {k: _session(p, 1) for k, p in nets["paths"].items()}

    def python_frame(t: int) -> None:
        for c, s in zip(ctl[t], singles, strict=True):
            s.step(c)

    cases = {"baseline_python": python_frame}
    for k, crowd in crowds.items():
        cases[f"one_call_{k}"] = lambda t, c=crowd: c.step(ctl[t])
        cases[f"one_call_{k}_packed"] = lambda t, c=crowd: c.step_packed(packed[t])
    for k, s in sessions.items():
        cases[f"network_{k}"] = lambda t, s=s: s.run(None, {"x": x})
    cases["frame_graph_alone"] = lambda t: frame_only.step_packed(packed[t])
    net32 = sessions["float32"]
    cases["network_then_frame_graph_alone"] = lambda t: (net32.run(None, {"x": x}), frame_only.step_packed(packed[t]))
    resets = {f"single{i}": s.reset for i, s in enumerate(singles)}
    resets.update({k: c.reset for k, c in crowds.items()})
    resets["frame_only"] = frame_only.reset
    res = _round_robin(cases, frames, block, resets)
    base = res["baseline_python"]
    for k in crowds:
        for suffix in ("", "_packed"):
            r = res[f"one_call_{k}{suffix}"]
            r["speedup_p50_vs_baseline"] = base["p50_ms"] / r["p50_ms"]
            r["speedup_cpu_vs_baseline"] = base["cpu_p50_ms"] / r["cpu_p50_ms"]
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=600, help="frames per case at N = 1 (fewer for larger N)")
    ap.add_argument("--block", type=int, default=25)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 8, 64])
    args = ap.parse_args()
    torch.set_num_threads(1)
    ckpt = default_checkpoint()
    g, lay, norm = load_generator(ckpt)
    ch = read_character(ckpt)
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        net = export_onnx_model(g, lay, norm, t / "net.onnx", normalized=True)
        net8 = quantize_int8(net, t / "net.int8.onnx")
        ref = Controller(OnnxNetwork(net), lay, norm, ch, LABELS)
        graph = export_controller_onnx(ControllerFrame(ref, g), ref, t / "ctl.onnx")
        null = export_controller_onnx(ControllerFrame(ref, NullNetwork(lay.y.size)), ref, t / "ctl.null.onnx")
        graphs = {"float32": graph, "int8": quantize_int8(graph, t / "ctl.int8.onnx"), "null": null}
        nets = {"float32": OnnxNetwork(net), "paths": {"float32": net, "int8": net8}}
        results = {}
        for n in args.sizes:
            frames = max(args.block, args.frames // max(1, n // 4)) if n > 1 else args.frames
            results[f"n{n}"] = _measure(n, frames, args.block, nets, graphs, (lay, norm, ch, LABELS))
            print(n, {k: round(v["cpu_p50_ms"], 3) for k, v in results[f"n{n}"].items()}, flush=True)
        explained = why(net, graph, t, results)
    n1, big = results.get("n1", {}), results.get("n64", {})
    goals = {}
    for k in ("float32", "int8"):
        if n1:
            r = n1[f"one_call_{k}"]
            goals[f"goal1_{k}"] = {"p50_ms": r["p50_ms"], "p99_ms": r["p99_ms"], "cpu_p50_ms": r["cpu_p50_ms"],
                                   "met_wall": r["p50_ms"] <= 0.5 and r["p99_ms"] <= 1.0,
                                   "met_cpu": r["cpu_p50_ms"] <= 0.5}
        if big:
            r = big[f"one_call_{k}"]
            goals[f"goal2_{k}_64"] = {"p50_ms": r["p50_ms"], "cpu_p50_ms": r["cpu_p50_ms"],
                                      "network_alone_cpu_p50_ms": big[f"network_{k}"]["cpu_p50_ms"],
                                      "met_wall": r["p50_ms"] <= 5.0, "met_cpu": r["cpu_p50_ms"] <= 5.0}
    out = {
        "benchmark": "crowd",
        "machine": machine_info(threads=1, packages=("numpy", "torch", "onnxruntime")),
        "loadavg_start": load0, "loadavg_end": os.getloadavg(),
        "note": "shared machine: wall times include waiting for a core when the load average exceeds the cores; "
                "cpu_* are thread CPU times per frame. Rerun on a quiet machine for the goals' wall-clock numbers: "
                "python benchmarks/crowd.py",
        "goals": goals,
        "why": explained,
        "results": results,
    }
    print(write_result("crowd", out))


if __name__ == "__main__":
    main()

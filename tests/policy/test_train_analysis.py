"""The FLOP count of benchmarks/train_step.py's analysis (benchmarks/_train_analysis.py) on known shapes."""

from __future__ import annotations

import sys
from pathlib import Path

import torch
import torch.nn.functional as F
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import _train_analysis as ta  # noqa: E402


def _step(layer: torch.nn.Linear, x: torch.Tensor) -> None:
    q = layer(x).view(2, 1, 4, 6)  # (B, H, N, D)
    F.scaled_dot_product_attention(q, q, q).sum().backward()


def test_step_flops_counts_matmuls_and_attention_by_hand():
    torch.manual_seed(0)
    layer, x = torch.nn.Linear(7, 6), torch.randn(8, 7, requires_grad=True)
    rec = ta.record_matmuls(lambda: _step(layer, x))
    flops = ta.step_flops(rec)
    # the linear (8 x 7) @ (7 x 6): forward, input gradient and weight gradient, 2 m k n each
    assert round(flops["matmul_gflop"] * 1e9) == 3 * 2 * 8 * 7 * 6
    assert flops["matmul_calls"] == 3
    # attention on (B=2, H=1, N=4, D=6): 4 B H N^2 D forward, twice that backward
    assert flops["attention_calls"] == 2
    assert round(flops["attention_gflop"] * 1e9) == (4 + 8) * 2 * 1 * 16 * 6
    counter = FlopCounterMode(display=False)
    with counter:
        _step(layer, x)
    mm = sum(v for k, v in counter.get_flop_counts()["Global"].items() if "mm" in str(k))
    assert round(flops["matmul_gflop"] * 1e9) == mm  # torch's own counter agrees on the matmuls


def test_replay_covers_every_recorded_layout():
    layer, x = torch.nn.Linear(7, 6), torch.randn(8, 7, requires_grad=True)
    rec = ta.record_matmuls(lambda: _step(layer, x))
    replay = ta.replay_matmuls(rec, repeats=1)
    assert replay["distinct_layouts"] == 3  # addmm forward, mm (6 x 8)-transposed, mm weight gradient
    assert sum(r["calls"] for r in replay["slowest_by_cpu"]) == 3
    assert replay["sum_ms_cpu"] > 0

"""Where a training step's time goes: FLOPs, the matmul peak, and a by-op profile (for train_step.py).

- :func:`record_matmuls` runs one step under a dispatch mode and records every matmul (``mm``, ``addmm``,
  ``bmm``) with its operand shapes and strides, and every CPU flash-attention call; :func:`step_flops`
  counts their FLOPs (``2 m k n`` per matmul; attention ``4 B N^2 D`` forward and twice that backward,
  the textbook count without the flash kernel's recomputation).
- :func:`matmul_peak` times a large square ``torch.mm`` (the machine's float32 peak on these threads)
  and :func:`replay_matmuls` replays the step's own matmuls, each at its recorded shape and layout,
  in isolation: their summed time is the step's matmul floor (what the step would take if everything
  else were free).
- :func:`op_profile` is ``torch.profiler``'s by-op table of a few steps: the top ops by self CPU time
  with their share of the total.

Each timing is the median of repeats, in wall time and in process CPU time (all threads).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import torch
from torch.utils._python_dispatch import TorchDispatchMode

_MM = {"aten.mm.default", "aten.addmm.default", "aten.bmm.default"}
_SDPA = {"aten._scaled_dot_product_flash_attention_for_cpu.default"}
_SDPA_BWD = {"aten._scaled_dot_product_flash_attention_for_cpu_backward.default"}


class _Recorder(TorchDispatchMode):
    """Records matmul operand layouts and attention shapes of everything run under it."""

    def __init__(self) -> None:
        super().__init__()
        self.matmuls: list[tuple[str, list[tuple[tuple[int, ...], tuple[int, ...]]]]] = []
        self.attention: list[tuple[str, tuple[int, ...]]] = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):  # noqa: ANN001, ANN204
        name = str(func)
        if name in _MM:
            ts = [a for a in args if isinstance(a, torch.Tensor)]
            self.matmuls.append((name, [(tuple(t.shape), tuple(t.stride())) for t in ts]))
        elif name in _SDPA or name in _SDPA_BWD:
            self.attention.append(("fwd" if name in _SDPA else "bwd", tuple(args[0].shape)))
        return func(*args, **(kwargs or {}))


def record_matmuls(step: Callable[[], Any]) -> _Recorder:
    """Run ``step`` once (eager modules) and return the recorded matmuls and attention calls."""
    rec = _Recorder()
    with rec:
        step()
    return rec


def _mm_flops(name: str, shapes: list[tuple[tuple[int, ...], tuple[int, ...]]]) -> int:
    a, b = shapes[-2][0], shapes[-1][0]  # addmm's first tensor is the bias
    if name == "aten.bmm.default":
        return 2 * a[0] * a[1] * a[2] * b[2]
    return 2 * a[0] * a[1] * b[1]


def step_flops(rec: _Recorder) -> dict[str, float]:
    """FLOPs of the recorded step, split into matmuls and attention (GFLOP)."""
    mm = sum(_mm_flops(n, s) for n, s in rec.matmuls)
    att = 0
    for kind, shape in rec.attention:  # q (B, H, N, D)
        b, h, n, d = shape
        att += (4 if kind == "fwd" else 8) * b * h * n * n * d
    return {"matmul_gflop": mm / 1e9, "attention_gflop": att / 1e9, "total_gflop": (mm + att) / 1e9,
            "matmul_calls": len(rec.matmuls), "attention_calls": len(rec.attention)}


def _median_time(fn: Callable[[], Any], repeats: int) -> tuple[float, float]:
    fn()
    walls, cpus = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    walls.sort()
    cpus.sort()
    return walls[len(walls) // 2], cpus[len(cpus) // 2]


def matmul_peak(size: int = 1536, repeats: int = 15) -> dict[str, float]:
    """float32 ``torch.mm`` of two ``size x size`` matrices: GFLOP/s per wall second and per CPU second."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    wall, cpu = _median_time(lambda: torch.mm(a, b), repeats)
    flop = 2 * size**3
    return {"size": size, "gflops_wall": flop / wall / 1e9, "gflops_per_cpu_s": flop / cpu / 1e9,
            "threads": torch.get_num_threads()}


def _operand(shape: tuple[int, ...], stride: tuple[int, ...]) -> torch.Tensor:
    return torch.empty_strided(shape, stride).normal_()


def replay_matmuls(rec: _Recorder, repeats: int = 5) -> dict[str, Any]:
    """Each recorded matmul alone at its shape and layout: summed time, GFLOP/s and the five slowest."""
    by_layout: dict[tuple, int] = {}
    for name, shapes in rec.matmuls:
        key = (name, tuple(shapes))
        by_layout[key] = by_layout.get(key, 0) + 1
    rows = []
    total_wall = total_cpu = 0.0
    for (name, shapes), count in by_layout.items():
        ops = [_operand(s, st) for s, st in shapes]
        fn = {"aten.mm.default": torch.mm, "aten.bmm.default": torch.bmm}.get(name, torch.addmm)
        wall, cpu = _median_time(lambda fn=fn, ops=ops: fn(*ops), repeats)
        flop = _mm_flops(name, list(shapes))
        total_wall += count * wall
        total_cpu += count * cpu
        rows.append({"op": name.split(".")[1], "shapes": [list(s) for s, _ in shapes],
                     "transposed": [st[-1] != 1 for _, st in shapes], "calls": count,
                     "ms_each": 1e3 * wall, "cpu_ms_each": 1e3 * cpu, "gflops": flop / wall / 1e9,
                     "gflops_per_cpu_s": flop / cpu / 1e9})
    rows.sort(key=lambda r: -r["cpu_ms_each"] * r["calls"])
    flop = sum(_mm_flops(n, s) for n, s in rec.matmuls)
    return {"sum_ms_wall": 1e3 * total_wall, "sum_ms_cpu": 1e3 * total_cpu, "gflops_wall": flop / total_wall / 1e9,
            "gflops_per_cpu_s": flop / total_cpu / 1e9, "distinct_layouts": len(rows),
            "slowest_by_cpu": rows[:6]}


def op_profile(step: Callable[[], Any], steps: int = 5, top: int = 10) -> dict[str, Any]:
    """``torch.profiler`` (CPU) over ``steps`` steps: the ``top`` ops by self CPU time, ms per step and %."""
    from torch.profiler import ProfilerActivity, profile

    step()
    t = time.perf_counter()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            step()
    wall = time.perf_counter() - t
    events = [e for e in prof.key_averages() if e.self_cpu_time_total > 0]
    total = sum(e.self_cpu_time_total for e in events)
    events.sort(key=lambda e: -e.self_cpu_time_total)
    rows = [{"op": e.key[:70], "self_ms_per_step": e.self_cpu_time_total / 1e3 / steps,
             "percent": 100.0 * e.self_cpu_time_total / total, "calls_per_step": e.count / steps} for e in events[:top]]
    return {"profiled_step_ms_wall": 1e3 * wall / steps, "self_cpu_ms_per_step": total / 1e3 / steps,
            "note": "self CPU time of the calling thread per op (the profiler adds its own overhead); "
            "'CompiledFxGraph' rows are inductor's fused kernels", "top": rows}


def analyse(eager_step: Callable[[], Any], compiled_step: Callable[[], Any] | None, timings: dict[str, dict],
            batch: int, goal: float = 3000.0) -> dict[str, Any]:
    """FLOPs, peak, matmul floor, by-op profiles and each timed variant's fraction of the peak.

    ``timings`` are :func:`train_step.measure`'s rows of the transformer GAN variants (``median_ms``,
    ``cpu_ms``); the fractions are added to those rows in place.
    """
    rec = record_matmuls(eager_step)
    flops = step_flops(rec)
    peak = matmul_peak()
    replay = replay_matmuls(rec)
    for r in timings.values():
        r["gflops_wall"] = flops["total_gflop"] / (r["median_ms"] / 1e3)
        r["fraction_of_mm_peak_wall"] = r["gflops_wall"] / peak["gflops_wall"]
        r["gflops_per_cpu_s"] = flops["total_gflop"] / (r["cpu_ms"] / 1e3)
        r["fraction_of_mm_peak_per_cpu_s"] = r["gflops_per_cpu_s"] / peak["gflops_per_cpu_s"]
    floor_ms = replay["sum_ms_wall"]
    profiles = {"eager": op_profile(eager_step)}
    if compiled_step is not None:
        profiles["compiled"] = op_profile(compiled_step)
    return {
        "flops_per_step": flops,
        "matmul_peak": peak,
        "matmul_replay": replay,
        "matmul_floor": {
            "ms": floor_ms,
            "samples_per_s_if_all_else_free": batch / (floor_ms / 1e3),
            "cpu_ms": replay["sum_ms_cpu"],
            "samples_per_cpu_s_if_all_else_free": batch / (replay["sum_ms_cpu"] / 1e3),
            "samples_per_s_at_mm_peak": batch / (flops["total_gflop"] / peak["gflops_wall"]),
            "samples_per_cpu_s_at_mm_peak": batch / (flops["total_gflop"] / peak["gflops_per_cpu_s"]),
            "goal_samples_per_s": goal,
            "goal_step_ms": 1e3 * batch / goal,
            "gflops_needed_for_goal": flops["total_gflop"] * goal / batch,
            "note": "ms, cpu_ms: the step's own matmuls, each alone at its recorded shape and layout, summed "
            "(wall, process CPU); *_at_mm_peak: every FLOP of the step at the large square mm's rate; "
            "on T threads the goal needs goal / T samples per CPU-second",
        },
        "profiles": profiles,
    }


def trajectory(make_a: Callable[[], Callable[[], Any]], make_b: Callable[[], Callable[[], Any]],
               steps: int) -> dict[str, Any]:
    """Losses of ``steps`` GAN steps of two freshly built paths from the same seeds, compared.

    ``make_*`` build a step function returning :class:`GANLosses` (same initial weights); the global
    RNG is reseeded before each run, so data order and dropout draws are the same.
    """
    runs = []
    for make in (make_a, make_b):
        fn = make()
        torch.manual_seed(1)
        runs.append(torch.stack([fn().stack() for _ in range(steps)]))  # (steps, 6)
    a, b = runs
    diff = (a - b).abs()
    return {"steps": steps, "bitwise_equal": bool(torch.equal(a, b)), "max_abs_diff": float(diff.max()),
            "max_rel_diff": float((diff / a.abs().clamp_min(1e-6)).max()),
            "final_losses_a": a[-1].tolist(), "final_losses_b": b[-1].tolist(),
            "columns": ["loss_g", "loss_adv", "loss_rec", "loss_d", "d_real", "d_fake"]}

"""Speed of one full training step (discriminator + generator updates) of every model, and peak memory.

Each model runs at its paper batch size (128; 64 for MoE) on the real prepared data if it exists
(``prepared/bandai.npz``; else 8192 synthetic samples with the shipped model's layout, dx 618, dy 479:
enough for timing), in a fresh subprocess
so that the peak resident memory (``ru_maxrss``) belongs to that model alone. For the transformer, the
optimisations are measured against the naive loop in the same run, one at a time, so that their
ratios mean something on a shared machine:

- ``naive``: manual attention (softmax(QK^T/sqrt d) V), a DataLoader over a TensorDataset, two
  discriminator forwards per D step, discriminator weight gradients computed in the G step,
  ``zero_grad(set_to_none=False)``;
- ``+sdpa``: fused ``F.scaled_dot_product_attention`` (4-D single head: the CPU flash kernel);
- ``+fused_adam``: ``torch.optim.Adam(fused=True)`` (one kernel instead of a loop over tensors);
- ``+index``: batches by ``index_select`` from in-memory normalized tensors (no DataLoader);
- ``+fused_d``: real and fake through D in one batch, D frozen during the G backward, set_to_none
  (this is :class:`artimo.policy.training.steps.GANStep`, what the trainer runs);
- ``+compile``: ``torch.compile`` of generator and discriminator (if it works offline; the default);
- ``explicit``: attention as ``softmax(q k^T / sqrt D) v`` spelled out (the model's own training path
  since this variant won; replaces ``sdpa``), eager and compiled (the trainer's default);
- ``+static``: ``torch.compile(dynamic=False)``: D's second batch size (B after 2B) gets its own
  static graph instead of a symbolic-batch recompile (tried; see docs/tuning.md#training-speed).

Variants and models are timed round-robin in one process (see :func:`measure`); memory is measured
per model in a fresh subprocess. Then (``_train_analysis``) where the time goes: the step's FLOPs
counted from its recorded matmuls, the float32 matmul peak on these threads, the step's own matmuls
replayed alone (its matmul floor), the top ops of a ``torch.profiler`` run (eager and compiled), each
variant's fraction of the peak, and the losses of 200 eager steps with SDPA and explicit attention.
Usage: ``python benchmarks/train_step.py --threads 2 [--rounds 6] [--models transformer,...] [--no-compile]``
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

SHIPPED = ROOT / "src" / "artimo" / "data" / "models" / "transformer.safetensors"
PAPER_BATCH = {"transformer": 128, "moe": 64, "lmni": 128, "hybrid": 128, "regression": 64}


def _data():
    """The prepared Bandai set if present, else 8192 synthetic samples with its layout (the shipped model's)."""
    from artimo.policy.data.dataset import load_dataset
    from artimo.policy.models.checkpoint import read_checkpoint
    from artimo.policy.models.synthetic import synthetic_dataset

    real = ROOT / "prepared" / "bandai.npz"
    if real.exists():
        ds = load_dataset(real)
        return ds, str(real)
    layout = read_checkpoint(SHIPPED).layout
    return synthetic_dataset(8192, layout), "synthetic, 8192 samples, with the shipped model's layout (timing only)"


def _batch_source(flags: set[str], data, b: int):
    """A function returning the next ``(x, y)`` batch of ``b``: by index_select ("index") or a DataLoader."""
    import torch

    n = len(data.x)
    if "index" in flags:
        state = {"i": 0, "perm": torch.randperm(n)}

        def batch():
            i = state["i"]
            if (i + 1) * b > n:
                state["i"], state["perm"], i = 0, torch.randperm(n), 0
            state["i"] += 1
            idx = state["perm"][i * b : (i + 1) * b]
            return data.x.index_select(0, idx), data.y.index_select(0, idx)
    else:
        loader = torch.utils.data.DataLoader(
            torch.utils.data.TensorDataset(data.x, data.y), batch_size=b, shuffle=True, drop_last=True
        )
        it = {"it": iter(loader)}

        def batch():
            try:
                return next(it["it"])
            except StopIteration:
                it["it"] = iter(loader)
                return next(it["it"])
    return batch


class _Case:
    """One model in one variant: its own modules, optimizers, data path and step function."""

    def __init__(self, model: str, flags: set[str], data, layout) -> None:
        import types

        import torch
        import torch.nn.functional as F

        from _attention import manual_attention, sdpa_attention
        from artimo.policy.models.discriminator import Discriminator, DiscriminatorConfig
        from artimo.policy.models.registry import ModelConfig, build_generator
        from artimo.policy.models.transformer import SelfAttention
        from artimo.policy.training.steps import GANStep, RegressionStep

        torch.manual_seed(0)
        b = self.batch = PAPER_BATCH[model]
        g = build_generator(ModelConfig(kind=model), layout)
        if "explicit" not in flags:  # the model's own training attention is the explicit formula
            for m in g.modules():
                if isinstance(m, SelfAttention):
                    patch = sdpa_attention if "sdpa" in flags else manual_attention
                    m.forward = types.MethodType(patch, m)
        fused = "fused_adam" in flags
        opt_g = torch.optim.Adam(g.parameters(), lr=1e-4, fused=fused)
        d = Discriminator(DiscriminatorConfig(), layout) if model != "regression" else None
        opt_d = torch.optim.Adam(d.parameters(), lr=1e-5, fused=fused) if d is not None else None
        self.params = (sum(p.numel() for p in g.parameters()), sum(p.numel() for p in d.parameters()) if d else 0)
        latent = g.latent_size
        if "compile" in flags:  # "static": dynamic=False, no symbolic batch for D's 2B and B calls
            g = torch.compile(g, dynamic=False if "static" in flags else None)
            d = torch.compile(d, dynamic=False if "static" in flags else None)
        batch = _batch_source(flags, data, b)

        if model == "regression":
            step = RegressionStep(g, opt_g)

            def fn():
                x, y = batch()
                step(x, y)
        elif "fused_d" in flags:
            step = GANStep(g, d, opt_g, opt_d)

            def fn():
                x, y = batch()
                return step(x, y, torch.randn(b, latent) if latent else None)
        else:
            ones, zeros = torch.ones(b), torch.zeros(b)

            def fn():  # the textbook DCGAN loop
                x, y = batch()
                y_fake = g(x, torch.randn(b, latent) if latent else None)
                opt_d.zero_grad(set_to_none=False)
                loss_d = F.binary_cross_entropy_with_logits(d(x, y), ones) + F.binary_cross_entropy_with_logits(
                    d(x, y_fake.detach()), zeros
                )
                loss_d.backward()
                opt_d.step()
                opt_g.zero_grad(set_to_none=False)
                F.binary_cross_entropy_with_logits(d(x, y_fake), ones).backward()
                opt_g.step()

        def g_only():  # generator-only MSE step (the 90 ms reference)
            x, y = batch()
            loss = F.mse_loss(g(x, None), y)
            opt_g.zero_grad(set_to_none=True)
            loss.backward()
            opt_g.step()

        self.fn, self.g_only = fn, g_only
        self.times: list[float] = []


def measure(cases: dict, rounds: int, per_round: int, warmup: int) -> dict:
    """Round-robin timing: every round runs ``per_round`` steps of each case, so load drifts hit all alike."""
    for case in cases.values():
        t = time.perf_counter()
        for _ in range(warmup):
            case.fn()
        case.warmup_s = time.perf_counter() - t
    for case in cases.values():
        case.cpu = []
    for _ in range(rounds):
        for case in cases.values():
            for _ in range(per_round):
                t, c = time.perf_counter(), time.process_time()
                case.fn()
                case.times.append(time.perf_counter() - t)
                case.cpu.append(time.process_time() - c)
    out = {}
    for key, case in cases.items():
        ts = sorted(case.times)
        med = ts[len(ts) // 2]
        cpu = sorted(case.cpu)[len(case.cpu) // 2]
        out[key] = {"batch": case.batch, "median_ms": 1e3 * med, "p10_ms": 1e3 * ts[len(ts) // 10],
                    "p90_ms": 1e3 * ts[(9 * len(ts)) // 10], "samples_per_s": case.batch / med,
                    "samples_per_s_p10_time": case.batch / ts[len(ts) // 10], "warmup_s": case.warmup_s,
                    "cpu_ms": 1e3 * cpu, "samples_per_cpu_s": case.batch / cpu,
                    "generator_params": case.params[0], "discriminator_params": case.params[1]}
    return out


def _rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return float(line.split()[1]) / 1024
    return float("nan")


def memory_worker(model: str, steps: int) -> dict:
    """In a fresh process: peak resident memory of ``steps`` default training steps of ``model``.

    The data is a 4096-sample synthetic set with the real layout (the shipped model's), so that
    loading 1 GB of samples does not set the peak; add the in-memory data (X and Y as float32,
    normalized train + validation) to get a training process's total.
    """
    import torch

    from artimo.policy.models.checkpoint import read_checkpoint
    from artimo.policy.models.synthetic import synthetic_dataset
    from artimo.policy.training.train import TrainData

    layout = read_checkpoint(SHIPPED).layout
    data = TrainData.from_dataset(synthetic_dataset(4096, layout))
    base = _rss_mib()
    case = _Case(model, DEFAULT_FLAGS, data, layout)
    for _ in range(steps):
        case.fn()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"model": model, "peak_rss_mib": peak, "rss_before_model_mib": base, "model_training_mib": peak - base,
            "threads": torch.get_num_threads()}


DEFAULT_FLAGS = {"explicit", "fused_adam", "index", "fused_d"}


def _memory(args) -> dict:
    memory = {}
    for m in args.models.split(","):
        cmd = [sys.executable, __file__, "--memory-worker", m, "--warmup", "5", "--threads", str(args.threads)]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        memory[m] = (
            json.loads(proc.stdout.strip().splitlines()[-1]) if proc.returncode == 0 else {"error": proc.stderr[-500:]}
        )
    return memory


def _remeasure_memory(args, name: str) -> None:
    """--memory-only: measure memory again into the existing result ``name``."""
    from _common import RESULTS, write_result

    result = json.loads((RESULTS / f"{name}.json").read_text())
    result["memory"] = _memory(args)
    for key, r in result["timings"].items():
        r.pop("peak_rss_mib", None)
        name_m = "transformer" if key == f"transformer/{EAGER_EXPLICIT}" else key.split("/")[0]
        if key.endswith("/default") or key == f"transformer/{EAGER_EXPLICIT}":
            r["model_training_mib"] = result["memory"].get(name_m, {}).get("model_training_mib")
    print(json.dumps(result["memory"], indent=1))
    write_result(name, result)


def _add_speedups(timings: dict) -> None:
    """Each transformer variant's speed-up against the naive one and against the variant before it."""
    naive = timings["transformer/naive"]["median_ms"]
    prev = None
    for key, r in timings.items():
        if key.startswith("transformer/"):
            r["speedup_vs_naive"] = naive / r["median_ms"]
            if prev is not None:
                r["speedup_vs_previous"] = prev / r["median_ms"]
            prev = r["median_ms"]


COMPILED = "sdpa+fused_adam+index+fused_d+compile"
STATIC = "sdpa+fused_adam+index+fused_d+compile+static"  # tried: compile(dynamic=False)
EAGER_EXPLICIT = "fused_adam+index+fused_d+explicit"  # the model's explicit attention formula, no SDPA
DEFAULT_PATH = "fused_adam+index+fused_d+explicit+compile"


def _args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--per-round", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--models", default="transformer,moe,lmni,hybrid,regression")
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--no-analysis", action="store_true", help="skip FLOPs, matmul peak and by-op profiles")
    ap.add_argument("--check-steps", type=int, default=200,
                    help="GAN steps with SDPA and with explicit attention compared loss by loss (0: skip)")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--memory-worker", metavar="MODEL", help=argparse.SUPPRESS)
    ap.add_argument("--memory-only", action="store_true", help="only (re)measure memory, into the existing result")
    return ap.parse_args()


def _g_only(case: _Case, steps: int) -> dict:
    ts = []
    for _ in range(steps):
        t = time.perf_counter()
        case.g_only()
        ts.append(time.perf_counter() - t)
    ts.sort()
    return {"batch": 128, "median_ms": 1e3 * ts[len(ts) // 2], "samples_per_s": 128 / ts[len(ts) // 2]}


def _print(timings: dict, g_only: dict) -> None:
    for key, r in timings.items():
        print(
            f"{key:50s} {r['median_ms']:7.1f} ms {r['samples_per_s']:7.0f} samples/s"
            f" {r['samples_per_cpu_s']:7.0f} /cpu-s"
            + (f"  x{r['speedup_vs_naive']:.2f} vs naive" if "speedup_vs_naive" in r else "")
            + (f"  {100 * r['fraction_of_mm_peak_per_cpu_s']:.0f}% of mm peak/cpu-s" if "gflops_wall" in r else ""),
            flush=True,
        )
    print(f"transformer generator-only step {g_only['median_ms']:.1f} ms {g_only['samples_per_s']:.0f} samples/s")


def _analysis(args, cases: dict, timings: dict, data, layout) -> dict:
    """FLOPs, matmul peak and floor, by-op profiles; loss trajectories of the default and static compile."""
    import _train_analysis as ta

    out: dict = {}
    if not args.no_analysis:
        gan = {k: r for k, r in timings.items() if k.startswith("transformer/") and "naive" not in k}
        compiled = cases.get(f"transformer/{DEFAULT_PATH}")
        out = ta.analyse(cases[f"transformer/{EAGER_EXPLICIT}"].fn,
                         compiled.fn if compiled else None, gan, 128)
    if args.check_steps:  # eager both: the same dropout draws from the global RNG
        out["trajectory_sdpa_vs_explicit_attention"] = ta.trajectory(
            lambda: _Case("transformer", {"sdpa", "fused_adam", "index", "fused_d"}, data, layout).fn,
            lambda: _Case("transformer", set(EAGER_EXPLICIT.split("+")), data, layout).fn, args.check_steps)
    return out


def main() -> None:
    args = _args()
    if args.memory_worker:
        if args.threads:
            import torch

            torch.set_num_threads(args.threads)
        print(json.dumps(memory_worker(args.memory_worker, args.warmup)))
        return
    import torch

    from _common import machine_info, write_result
    from artimo.policy.training.train import TrainData

    if args.threads:
        torch.set_num_threads(args.threads)
    name = "train_step" if not args.threads else f"train_step_threads{args.threads}"
    if args.memory_only:
        _remeasure_memory(args, name)
        return
    info = machine_info(threads=torch.get_num_threads(), packages=("numpy", "torch"))
    ds, source = _data()
    data = TrainData.from_dataset(ds)
    chain = ["naive", "sdpa", "sdpa+fused_adam", "sdpa+fused_adam+index", "sdpa+fused_adam+index+fused_d"]
    if not args.no_compile:
        chain += [COMPILED, STATIC, DEFAULT_PATH]
    chain.insert(5, EAGER_EXPLICIT)
    cases = {f"transformer/{v}": _Case("transformer", set(v.split("+")), data, ds.layout) for v in chain}
    for m in args.models.split(","):
        if m != "transformer":
            cases[f"{m}/default"] = _Case(m, DEFAULT_FLAGS, data, ds.layout)
    timings = measure(cases, args.rounds, args.per_round, args.warmup)
    g_only = _g_only(cases[f"transformer/{EAGER_EXPLICIT}"], args.rounds * args.per_round)
    _add_speedups(timings)
    analysis = _analysis(args, cases, timings, data, ds.layout)
    memory = _memory(args)
    for key, r in timings.items():
        model = "transformer" if key == f"transformer/{EAGER_EXPLICIT}" else key.split("/")[0]
        if key.endswith("/default") or key == f"transformer/{EAGER_EXPLICIT}":
            r["model_training_mib"] = memory.get(model, {}).get("model_training_mib")
    _print(timings, g_only)
    result = {
        "cpu_note": "cpu_ms is process CPU time per step (all threads); "
        "samples_per_cpu_s barely depends on machine load",
        "what": "median time of one full training step (D update + G update; MSE update for regression) "
        "at the paper batch size",
        "data": source,
        "dx": ds.layout.x.size,
        "dy": ds.layout.y.size,
        "train_samples": len(data.x),
        "machine": info,
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", "(unset: libgomp spins, then sleeps)"),
        "loadavg_at_end": os.getloadavg(),
        "rounds": args.rounds,
        "steps_per_round": args.per_round,
        "timings": timings,
        "transformer_generator_only_step": g_only,
        "analysis": analysis,
        "memory": memory,
        "default_path": DEFAULT_PATH,
        "default_path_note": "the variant artimo train runs by default (--no-compile: sdpa+fused_adam+index+fused_d)",
    }
    path = write_result(name, result)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

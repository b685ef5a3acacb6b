"""Style mixing of the shipped model, every method in one run: labels (the paper's), outputs, rollouts.

Issue 22's goal 3: for each of the 21 style pairs at 25 / 50 / 75 %, speed, cadence, stride, arm swing and
trunk lean lie between the two parents' and move monotonically from one to the other (at least 18 of 21
pairs for all five). Runs :func:`artimo.policy.evaluation.style_mixing.style_mixing` (what ``artimo evaluate
--quality`` and ``benchmarks/style_fidelity.py`` report) once per
:attr:`~artimo.policy.runtime.controller.ControllerConfig.style_mixing`:

- ``labels``, the baseline: the mix's weights are the style channels of the network's input, one call;
- ``outputs``: one batched call per frame with one row per style of the mix (each its one-hot label on
  every key, the same state), the normalized outputs blended with the weights and read as one output;
- ``rollouts``: one rollout per style of the mix (each that style alone, its own state and speed),
  registered in time by their phases, their root-relative poses blended
  (:mod:`artimo.policy.runtime.style_blend`).

Every clip is a full-stick straight walk of 10 s (the last 6 s measured). Counts are given with the strict
margin (5 % of the parents' gap) and with the noise-aware one (at least the measure's noise floor: the
largest range of a statistic over walks of one pure style 9 to 11 s long). The pure styles are the same
clips in every method (a single style is the labels call either way), which the run checks.

No dataset is needed. Usage::

    python benchmarks/style_mixing.py [--checkpoint CKPT] [--methods labels outputs]

writes ``benchmarks/results/style_mixing.json`` and ``benchmarks/results/style_mixing.png`` (per pair, each
statistic along parent a, 25, 50, 75 %, parent b, both methods).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from _common import RESULTS, machine_info, write_result
from artimo.policy.evaluation.gait_stats import GAIT_STATS, GaitJoints
from artimo.policy.evaluation.style_fidelity import controller_generate
from artimo.policy.evaluation.style_mixing import MixingConfig, style_mixing
from artimo.policy.models.checkpoint import load_generator
from artimo.policy.runtime.character import read_character
from artimo.policy.runtime.controller_config import STYLE_MIXING
from artimo.policy.runtime.generate import default_checkpoint

UNITS = {"speed_m_s": "m/s", "cadence_steps_min": "steps/min", "stride_m": "m", "arm_swing_m": "m",
         "trunk_lean_deg": "deg"}


def plot(results: dict[str, dict[str, Any]], weights: tuple[float, ...], path: Path) -> None:
    """Per pair (rows) and statistic (columns), the values along parent a, the mixes, parent b per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(results)
    pairs = list(results[methods[0]]["pairs"])
    fig, axes = plt.subplots(len(pairs), len(GAIT_STATS), figsize=(13, 1.55 * len(pairs)), squeeze=False)
    xs = [0.0, *weights, 1.0]
    styles = {"labels": dict(color="0.55", ls="--", marker="o", ms=3),
              "outputs": dict(color="C1", ls=":", marker="s", ms=3), "rollouts": dict(color="C0", marker="o", ms=3)}
    for i, pair in enumerate(pairs):
        a, b = pair.split("+")
        for j, stat in enumerate(GAIT_STATS):
            ax = axes[i, j]
            ok = []
            for m in methods:
                r = results[m]
                seq = [r["pure"][a][stat], *(x[stat] for x in r["pairs"][pair]["mixes"]), r["pure"][b][stat]]
                ax.plot(xs, seq, label=m, **styles.get(m, {}))
                key = "blends_noise_aware" if "blends_noise_aware" in r["pairs"][pair] else "blends"
                ok.append(f"{m[0]}{'+' if r['pairs'][pair][key][stat] else '-'}")
            lo, hi = sorted((results[methods[0]]["pure"][a][stat], results[methods[0]]["pure"][b][stat]))
            ax.axhspan(lo, hi, color="C2", alpha=0.12, lw=0)
            ax.set_xticks(xs, [a[:4], *(f"{w:.0%}"[:-1] for w in weights), b[:4]], fontsize=6)
            ax.tick_params(axis="y", labelsize=6)
            ax.set_title(f"{pair} {stat.split('_')[0]} ({UNITS[stat]}) {' '.join(ok)}", fontsize=6.5)
    axes[0, 0].legend(fontsize=6)
    fig.suptitle("style mixing: each statistic from parent a through 25/50/75 % to parent b; band: between the "
                 "parents; title: l/o/r = labels/outputs/rollouts, + blends (noise-aware margin)", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.995))
    fig.savefig(path, dpi=55)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", type=Path, default=None, help="a checkpoint with a character (default: shipped)")
    ap.add_argument("--methods", nargs="+", default=list(STYLE_MIXING), choices=STYLE_MIXING)
    ap.add_argument("--name", default="style_mixing", help="result name under benchmarks/results/")
    args = ap.parse_args()
    torch.set_num_threads(1)  # the controller's batch-1 setting
    ckpt = args.checkpoint or default_checkpoint()
    t0, c0 = time.perf_counter(), time.process_time()
    machine = machine_info(1, ("numpy", "torch", "matplotlib"))
    generator, layout, norm = load_generator(ckpt)
    character = read_character(ckpt)
    if character is None:
        raise SystemExit(f"{ckpt}: stores no character (use a model made by scripts/ship_model.py)")
    joints = GaitJoints.from_names(layout.joints, character.profile)
    cfg = MixingConfig()
    results: dict[str, dict[str, Any]] = {}
    timing: dict[str, float] = {}
    for method in args.methods:
        t = time.perf_counter()
        generate = controller_generate(generator, layout, norm, character, 0, True, method)
        results[method] = style_mixing(generate, layout.styles, joints, layout.fps, cfg)
        timing[method] = round(time.perf_counter() - t, 1)
        r = results[method]
        print(f"{method}: {r['pairs_blending_all_five']}/{r['pair_count']} pairs blend all five (strict), "
              f"{r['pairs_blending_all_five_noise_aware']}/{r['pair_count']} noise-aware; each strict "
              f"{r['pairs_blending_each']}, noise-aware {r['pairs_blending_each_noise_aware']} ({timing[method]} s)")
    summary = {m: {"pairs_blending_all_five": r["pairs_blending_all_five"],
                   "pairs_blending_all_five_noise_aware": r["pairs_blending_all_five_noise_aware"],
                   "pairs_blending_each": r["pairs_blending_each"],
                   "pairs_blending_each_noise_aware": r["pairs_blending_each_noise_aware"],
                   "pairs_between_each": r["pairs_between_each"],
                   "pairs_monotonic_each": r["pairs_monotonic_each"],
                   "noise_floor": r["noise_floor"], "wall_s": timing[m]} for m, r in results.items()}
    result: dict[str, Any] = {
        "what": __doc__.split("\n")[0],
        "machine": machine,
        "checkpoint": str(ckpt.relative_to(ROOT) if ckpt.is_relative_to(ROOT) else ckpt),
        "config": {"weights": list(cfg.weights), "seconds": cfg.seconds, "measure_s": cfg.measure_s,
                   "tolerance": cfg.tolerance, "noise_seconds": list(cfg.noise_seconds)},
        "goal_pairs_blending": 18,
        "baseline": "labels",
        "summary": summary,
    }
    if "labels" in results:
        lab = results["labels"]
        result["pure_styles_identical"] = all(r["pure"] == lab["pure"] for r in results.values())
        result["ratio_to_labels"] = {
            m: {k: round(r[k] / max(lab[k], 1), 2) for k in ("pairs_blending_all_five",
                                                              "pairs_blending_all_five_noise_aware")}
            for m, r in results.items() if m != "labels"}
    result["methods"] = results
    result.update(wall_s=round(time.perf_counter() - t0, 1), cpu_s=round(time.process_time() - c0, 1),
                  loadavg_1min_at_end=os.getloadavg()[0])
    path = write_result(args.name, result)
    png = RESULTS / f"{args.name}.png"
    plot(results, cfg.weights, png)
    print(f"{path}, {png} ({result['wall_s']} s wall, {result['cpu_s']} s CPU)")


if __name__ == "__main__":
    main()

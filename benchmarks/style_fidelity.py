"""Style fidelity and style mixing of the shipped model on the validation takes (issue 22, goals 5 and 3).

Runs :func:`artimo.policy.evaluation.style_report.style_report`, the function ``artimo evaluate --quality``
calls, so the numbers are the same:

- per style, the shipped model walks the commands of every real validation take of walking content
  (straight walks, left and right turns: full stick, the take's heading), and its five gait statistics
  (speed, cadence, stride, arm swing, trunk lean) are z-scores against those real takes' mean and
  standard deviation; pose MMD² (facing-aligned root-relative joint positions, Gaussian kernel,
  median-heuristic bandwidth over the pooled real poses) from each generated style to each real style,
  the nearest should be its own; the floor: real training takes scored the same way;
- mixes: the 21 style pairs at 25 / 50 / 75 %, full-stick straight walks of 10 s (the last 6 s), each
  statistic between the two pure styles' and monotonic (5 % margin of their gap, and noise-aware: at least
  the measure's noise floor), with the controller's default style mixing (``benchmarks/style_mixing.py``
  compares the methods); the goal is 18 of 21;
- the baseline, in the same run: the fidelity with one speed for every style (the controller before the
  per-style speeds), which the measure should catch.

The validation split is the prepared dataset's (``artimo prepare`` records it by take; the shipped model
trained on the same split, seed 0). Usage::

    python benchmarks/style_fidelity.py --data prepared/bandai.npz [--no-mixes]

writes ``benchmarks/results/style_fidelity.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from _common import machine_info, write_result
from artimo.policy.data.dataset import load_dataset
from artimo.policy.evaluation.style_report import StyleReportConfig, style_report, style_report_lines
from artimo.policy.models.checkpoint import load_generator
from artimo.policy.runtime.character import read_character
from artimo.policy.runtime.generate import default_checkpoint


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True, help="the prepared dataset the model trained on (.npz)")
    ap.add_argument("--checkpoint", type=Path, default=None, help="a checkpoint with a character (default: shipped)")
    ap.add_argument("--no-mixes", action="store_true", help="skip the 21 pairs x 3 mixes")
    args = ap.parse_args()
    torch.set_num_threads(1)  # the controller's batch-1 setting
    ckpt = args.checkpoint or default_checkpoint()
    t0, c0 = time.perf_counter(), time.process_time()
    data = load_dataset(args.data)
    generator, layout, norm = load_generator(ckpt)
    character = read_character(ckpt)
    if character is None:
        raise SystemExit(f"{ckpt}: stores no character (use a model made by scripts/ship_model.py)")
    report = style_report(generator, layout, norm, character, data, StyleReportConfig(mixes=not args.no_mixes))
    fid, mix = report["fidelity"], report["mixing"]
    # the baseline, in the same run: the controller before per-style speeds (one speed for every style)
    one = style_report(generator, layout, norm, character, data,
                       StyleReportConfig(mixes=False, floor=False, style_speeds=False))["fidelity"]
    result = {
        "what": __doc__.split("\n")[0],
        "machine": machine_info(1, ("numpy", "scipy", "torch")),
        "checkpoint": str(ckpt.relative_to(ROOT) if ckpt.is_relative_to(ROOT) else ckpt),
        "data": str(args.data),
        "real_takes": "the validation split of the prepared dataset, walking content (straight walks and turns), "
                      "non-mirrored",
        "own_style_nearest_by_pose_mmd": fid["own_style_nearest"],
        "own_style_nearest_by_gait_z": fid["own_style_nearest_by_gait_z"],
        "floor_own_style_nearest": fid.get("floor", {}).get("own_style_nearest"),
        "styles": fid["styles"],
        "pairs_blending_all_five": None if mix is None else mix["pairs_blending_all_five"],
        "pairs_blending_each": None if mix is None else mix["pairs_blending_each"],
        "pairs_blending_all_five_noise_aware": None if mix is None else mix["pairs_blending_all_five_noise_aware"],
        "style_mixing": report["style_mixing"],
        "goal_pairs_blending": 18,
        **report,
        "baseline_one_speed": {
            "what": "the same model and measure with ControllerConfig(style_speeds=False): every style at one "
                    "speed (1.2 m/s full stick), the controller before issue 22's per-style speeds",
            "own_style_nearest_by_pose_mmd": one["own_style_nearest"],
            "own_style_nearest_by_gait_z": one["own_style_nearest_by_gait_z"],
            "fidelity": one,
        },
        "wall_s": round(time.perf_counter() - t0, 1),
        "cpu_s": round(time.process_time() - c0, 1),
        "loadavg_1min_at_end": os.getloadavg()[0],
    }
    path = write_result("style_fidelity", result)
    for line in style_report_lines(report):
        print(line)
    print("baseline, one speed for every style:")
    for line in style_report_lines({"fidelity": one, "mixing": None}):
        print(line)
    print(f"{path} ({result['wall_s']} s wall, {result['cpu_s']} s CPU)")


if __name__ == "__main__":
    main()

"""Between-seed spread of a generator against real take-to-take spread, per style (issue 22, item 2).

For every style: ``--seeds`` rollouts of the same command (a full-stick straight walk from standing, the
style's own speed) through the run-time controller, each seed drawing its own latents every frame; and
every real straight-walk take of that style (both splits of the prepared dataset, non-mirrored). Both
sets are measured by :func:`artimo.policy.evaluation.seed_spread.clip_spread` (phase-aligned windows,
facing-aligned root-relative joint positions; the window is the real takes' common one, at most 10 s).
The goal: generated / real >= 0.5. The shipped model (no latent, deterministic) is the baseline in the
same run. Usage::

    python benchmarks/seed_spread.py --data prepared/bandai.npz --checkpoint runs/x [--variation 1.0]

writes ``benchmarks/results/seed_spread[_NAME].json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from _common import machine_info, write_result
from artimo.control.command import Control
from artimo.policy.data.dataset import TRAIN, VALIDATION, load_dataset
from artimo.policy.evaluation.gait_stats import GaitJoints
from artimo.policy.evaluation.motion_quality import jitter
from artimo.policy.evaluation.seed_spread import SpreadConfig, clip_spread
from artimo.policy.evaluation.style_fidelity import StyleFidelityConfig, dataset_takes
from artimo.policy.models.checkpoint import load_generator
from artimo.policy.runtime.character import read_character
from artimo.policy.runtime.controller import Controller, ControllerConfig, Rollout
from artimo.policy.runtime.generate import TorchNetwork, default_checkpoint


def rollouts(ckpt: Path, character: Any, style: str, seeds: int, seconds: float, variation: float,
             hold: bool) -> list[np.ndarray]:
    """``seeds`` full-stick straight walks of ``seconds`` in ``style``: world positions ``(F, J, 3)`` each."""
    generator, layout, norm = load_generator(ckpt)
    out = []
    for seed in range(seeds):
        cc = ControllerConfig(seed=seed, variation=variation, latent_hold=hold)
        net = TorchNetwork(generator, seed=seed, variation=variation, hold=hold)
        ctl = Controller(net, layout, norm, character, cc)
        controls = [Control(stick=(0.0, 1.0), heading=0.0, styles={style: 1.0})] * round(seconds * layout.fps)
        poses = [ctl.pose(), *(ctl.step(c) for c in controls)]
        out.append(Rollout(character, layout.fps, poses).array("positions"))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True, help="the prepared dataset (.npz)")
    ap.add_argument("--checkpoint", type=Path, required=True, help="the model measured (a run folder or file)")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--variation", type=float, default=1.0, help="scale of the latent draws")
    ap.add_argument("--hold", action="store_true", help="hold one latent draw per rollout")
    ap.add_argument("--styles", nargs="*", default=None, help="styles measured (default: all)")
    ap.add_argument("--name", default="", help="suffix of the result file")
    args = ap.parse_args()
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    data = load_dataset(args.data)
    shipped = default_checkpoint()
    character = read_character(shipped)
    if character is None:
        raise SystemExit(f"{shipped}: stores no character")
    fps = data.layout.fps
    joints = GaitJoints.from_names(data.layout.joints, character.profile)
    fcfg = StyleFidelityConfig(contents=("walk",), max_seconds=60.0)
    takes = [t for split in (TRAIN, VALIDATION) for t in dataset_takes(data, split, fcfg)]
    real_cfg = SpreadConfig(skip_s=0.5, window_s=10.0)  # the capture starts in stride
    styles = args.styles or list(data.layout.styles)
    per_style: dict[str, Any] = {}
    for style in styles:
        real = [t.positions for t in takes if t.style == style]
        r = clip_spread(real, joints, fps, real_cfg)
        r["jerk_m_s3"] = float(np.mean([jitter(c[round(real_cfg.skip_s * fps):], fps)["jerk"] for c in real]))
        gen_cfg = dataclasses.replace(SpreadConfig(skip_s=2.0), window_s=r["window_s"])
        seconds = gen_cfg.skip_s + r["window_s"] + 2.0
        row: dict[str, Any] = {"real": r}
        # the baseline has no latent: its seeds are the same motion, two show it
        for label, ck, n in (("model", args.checkpoint, args.seeds), ("shipped", shipped, 2)):
            clips = rollouts(ck, character, style, n, seconds, args.variation, args.hold)
            g = clip_spread(clips, joints, fps, gen_cfg)
            # plausibility beside the spread: mean joint jerk after the start (real takes: the same measure)
            g["jerk_m_s3"] = float(np.mean([jitter(c[round(gen_cfg.skip_s * fps):], fps)["jerk"] for c in clips]))
            g["ratio_pose"] = round(g["pose_m"] / r["pose_m"], 4)
            g["ratio_apd"] = round(g["apd_m"] / r["apd_m"], 4)
            row[label] = g
        per_style[style] = row
        print(f"{style}: real {r['pose_m'] * 1000:.1f} mm ({r['clips']} takes, {r['window_s']:.1f} s); "
              f"model {row['model']['pose_m'] * 1000:.1f} mm ({row['model']['ratio_pose']:.2f}x); "
              f"shipped {row['shipped']['pose_m'] * 1000:.1f} mm; jerk real {r['jerk_m_s3']:.0f}, model "
              f"{row['model']['jerk_m_s3']:.0f}, shipped {row['shipped']['jerk_m_s3']:.0f} m/s^3", flush=True)
    ratios = [per_style[s]["model"]["ratio_pose"] for s in styles]
    result = {
        "what": __doc__.split("\n")[0],
        "machine": machine_info(1, ("numpy", "torch")),
        "checkpoint": str(args.checkpoint),
        "baseline": str(shipped.relative_to(ROOT) if shipped.is_relative_to(ROOT) else shipped),
        "data": str(args.data),
        "seeds": args.seeds,
        "variation": args.variation,
        "latent_hold": args.hold,
        "command": "full-stick straight walk from standing, the style's own speed",
        "real_takes": "straight walks ('walk' content) of the style, both splits, non-mirrored",
        "styles": per_style,
        "median_ratio_pose": float(np.median(ratios)),
        "styles_at_goal": int(sum(r >= 0.5 for r in ratios)),
        "goal_ratio": 0.5,
        "wall_s": round(time.perf_counter() - t0, 1),
        "loadavg_1min_at_end": os.getloadavg()[0],
    }
    path = write_result("seed_spread" + (f"_{args.name}" if args.name else ""), result)
    print(f"median ratio {result['median_ratio_pose']:.2f}, {result['styles_at_goal']}/{len(styles)} at goal; {path}")


if __name__ == "__main__":
    main()

"""Style fidelity by gait statistics (issue 22): each style's generated walk against the real takes of that
style, and whether mixes blend.

The statistics (:mod:`artimo.policy.evaluation.gait_stats`: speed, cadence, stride, arm swing, trunk lean)
of the real straight walks of each style (the validation takes of a prepared dataset with ``--data``,
else every walk of the style, first and last second left out) against the shipped model's full-stick
walk in that style (10 s, the last 6 s measured), as z-scores; the real style nearest to each generated
one (mean squared z over the five statistics; it should be its own). Mixes: for each of the 21 style
pairs at 25 / 50 / 75 %, whether each statistic lies between the two parents' (a 5 % margin of their
gap) and moves monotonically from one to the other.
Usage: ``python benchmarks/style_fidelity.py [--data prepared/bandai.npz] [--seconds 10]``; writes
``benchmarks/results/style_fidelity.json``.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from _common import machine_info, write_result
from artimo.control.command import Control
from artimo.motion import BANDAI, forward_kinematics, read_bvh
from artimo.policy.evaluation.gait_stats import GAIT_STATS, GaitJoints, GaitStats, gait_stats, z_scores
from artimo.policy.runtime.generate import GenerateConfig, load_controller

DATA = ROOT.parent / "shared" / "data" / "bandai-namco-2" / "data"


def _real(style: str, names: set[str] | None) -> list[GaitStats]:
    out = []
    for path in sorted(DATA.glob(f"dataset-2_walk_{style}_*.bvh")):
        if names is not None and path.stem not in names:
            continue
        m = read_bvh(path)
        _, p = m.global_transforms()
        w = round(m.fps)
        out.append(gait_stats(p[w:-w], GaitJoints.from_names(m.skeleton.names, BANDAI), m.fps))
    return out


def _generated(ctl, styles: dict[str, float], seconds: float) -> GaitStats:
    ctl.reset()
    poses = [ctl.step(Control(stick=(0.0, 1.0), styles=styles)) for _ in range(round(seconds * ctl.fps))]
    keep = poses[-round(6 * ctl.fps):]
    sk = ctl.character.skeleton
    rot = np.stack([p.rotations for p in keep])
    tr = np.stack([p.translations for p in keep])
    _, pos = forward_kinematics(sk, rot, tr)
    return gait_stats(pos, GaitJoints.from_names(sk.names, BANDAI), ctl.fps)


def _blends(a: GaitStats, b: GaitStats, mids: list[GaitStats]) -> dict[str, bool]:
    out = {}
    for name in GAIT_STATS:
        va, vb = getattr(a, name), getattr(b, name)
        seq = [va, *(getattr(m, name) for m in mids), vb]
        lo, hi = min(va, vb), max(va, vb)
        tol = 0.05 * (hi - lo) + 1e-9
        between = all(lo - tol <= v <= hi + tol for v in seq[1:-1])
        d = np.diff(seq)
        monotone = bool(np.all(d >= -tol) or np.all(d <= tol))
        out[name] = bool(between and monotone)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=None, help="a prepared dataset: use its validation takes")
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each generated walk")
    args = ap.parse_args()
    torch.set_num_threads(1)
    names = None
    if args.data is not None:
        from artimo.policy.data.dataset import VALIDATION, load_dataset

        ds = load_dataset(args.data)
        names = {ds.takes[t] for t in np.unique(ds.take[ds.split == VALIDATION])}
    ctl = load_controller(GenerateConfig())
    styles = list(ctl.styles)
    t0 = time.perf_counter()
    real, source = {}, {}
    for s in styles:  # validation takes where a style has at least 3 straight walks among them
        val = _real(s, names) if names is not None else []
        real[s], source[s] = (val, "validation") if len(val) >= 3 else (_real(s, None), "all straight walks")
    gen = {s: _generated(ctl, {s: 1.0}, args.seconds) for s in styles}
    per_style = {}
    for s in styles:
        dist = {r: float(np.mean([v ** 2 for v in z_scores(gen[s], real[r]).values() if v is not None]))
                for r in styles if len(real[r]) >= 2}
        per_style[s] = {
            "real_takes": len(real[s]), "real_takes_from": source[s],
            "real_mean": {k: round(float(np.mean([getattr(x, k) for x in real[s]])), 4) for k in GAIT_STATS},
            "real_std": {k: round(float(np.std([getattr(x, k) for x in real[s]], ddof=1)), 4) for k in GAIT_STATS},
            "generated": gen[s].as_dict(),
            "z": z_scores(gen[s], real[s]),
            "nearest_real_style": min(dist, key=dist.get),
            "mean_squared_z_to_each_real_style": {k: round(v, 3) for k, v in dist.items()},
        }
    mixes = {}
    for a, b in itertools.combinations(styles, 2):
        mids = [_generated(ctl, {a: 1.0 - w, b: w}, args.seconds) for w in (0.25, 0.5, 0.75)]
        ok = _blends(gen[a], gen[b], mids)
        mixes[f"{a}+{b}"] = {"stats_25_50_75": [m.as_dict() for m in mids], "blends": ok, "all_five": all(ok.values())}
    result = {
        "what": __doc__.split("\n")[0], "machine": machine_info(1, ("numpy", "torch")),
        "real_takes": ("the validation split of " + str(args.data) + " where a style has 3 straight walks in it, "
                       "else every straight walk of the style") if names is not None else "every straight walk",
        "per_style": per_style,
        "own_style_nearest": sum(v["nearest_real_style"] == s for s, v in per_style.items()),
        "mixes": mixes,
        "pairs_blending_all_five": sum(m["all_five"] for m in mixes.values()),
        "pairs_blending_each": {k: sum(m["blends"][k] for m in mixes.values()) for k in GAIT_STATS},
        "goal_pairs_blending": 18, "wall_s": round(time.perf_counter() - t0, 1),
        "loadavg_1min_at_end": os.getloadavg()[0],
    }
    path = write_result("style_fidelity", result)
    for s, v in per_style.items():
        print(f"{s}: z {v['z']}, nearest real style {v['nearest_real_style']}")
    print(f"own style nearest: {result['own_style_nearest']}/{len(styles)}; pairs blending all five: "
          f"{result['pairs_blending_all_five']}/21; each: {result['pairs_blending_each']}; {path}")


if __name__ == "__main__":
    main()

"""Measure the foot skating of recorded clips from their BVH files alone, with another BVH reader (bvhio).

Usage: python scripts/check_skating.py CLIP_DIR [CLIP_DIR ...] [--joints Foot_L Toes_L Foot_R Toes_R]
       [--scale 0.01] [--tolerance-mm 0.05]

For each clip folder of ``artimo record`` it reads ``reference.bvh`` and ``filtered.bvh`` with bvhio (not
artimo's reader), computes the weighted foot skating of the contact joints (Zhang et al. 2018, see
docs/references.md#foot-skating): per joint and frame pair, the horizontal displacement times
``2 - 2^(h/H)`` where ``h`` (the pair's mean height above the joint's floor, the 5th percentile of its
heights in that file; negative as 0) is below H = 2.5 cm, 0 elsewhere; mm per frame, the mean over the
frame pairs), prints it per joint, for the ankles and toes and overall, and the filtered / reference
ratio; then compares with the clip's ``metrics.json`` and exits 1 when a number differs by more than
the tolerance. With several folders it also prints the median of the ratios and the total ratio (sum
over sum). Files are y up; the units are told from the skeleton's height (over 10 units: centimetres)
unless ``--scale`` (metres per file unit) is given. Depends on numpy and bvhio only.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

H = 0.025  # m
FLOOR_PERCENTILE = 5.0


def joint_positions(path: Path, joints: list[str]) -> tuple[np.ndarray, float]:
    """``(F, K, 3)`` world positions of ``joints`` in file units, read with bvhio, and the file's height."""
    import bvhio

    frames = bvhio.readAsBvh(str(path)).FrameCount
    root = bvhio.readAsHierarchy(str(path))
    nodes = []
    for name in joints:
        found = root.filter(name)
        if not found:
            raise SystemExit(f"{path}: no joint {name!r}")
        nodes.append(next((n for n in found if n.Name == name), found[0]))
    out = np.zeros((frames, len(joints), 3))
    heights = []
    for f in range(frames):
        root.loadPose(f)
        for k, n in enumerate(nodes):
            p = n.PositionWorld
            out[f, k] = (p.x, p.y, p.z)
        if f == 0:
            heights = [entry[0].PositionWorld.y for entry in root.layout()]
    return out, float(max(heights) - min(heights))


def skating(p: np.ndarray) -> np.ndarray:
    """``(K,)`` weighted skating in mm/frame of positions ``(F, K, 3)`` in metres, y up."""
    floor = np.percentile(p[..., 1], FLOOR_PERCENTILE, axis=0)
    h = np.maximum(0.5 * (p[1:, :, 1] + p[:-1, :, 1]) - floor, 0.0)
    w = np.where(h < H, 2.0 - 2.0 ** (h / H), 0.0)
    d = np.hypot(p[1:, :, 0] - p[:-1, :, 0], p[1:, :, 2] - p[:-1, :, 2])
    return 1000.0 * (d * w).mean(axis=0)


def measure(clip: Path, joints: list[str] | None, scale: float | None) -> dict:
    metrics = json.loads((clip / "metrics.json").read_text()) if (clip / "metrics.json").exists() else {}
    names = joints or list(metrics.get("skating_joints", ())) or ["Foot_L", "Toes_L", "Foot_R", "Toes_R"]
    out: dict = {"clip": str(clip), "joints": names, "metrics": metrics}
    for which in ("reference", "filtered"):
        p, height = joint_positions(clip / f"{which}.bvh", names)
        s = scale if scale is not None else (0.01 if height > 10.0 else 1.0)
        per = skating(p * s)
        out[which] = {**dict(zip(names, per.tolist(), strict=True)), "overall": float(per.mean())}
        if len(names) == 4:
            out[which]["ankles"] = float(0.5 * (per[0] + per[2]))
            out[which]["toes"] = float(0.5 * (per[1] + per[3]))
    return out


def _compare(m: dict, tol: float) -> list[str]:
    """Differences from metrics.json beyond ``tol`` mm/frame."""
    got, bad = m["metrics"], []
    pairs = [("skating_reference_mm", m["reference"]["overall"]), ("skating_filtered_mm", m["filtered"]["overall"])]
    for j in m["joints"]:
        for which in ("reference", "filtered"):
            have = got.get("skating_joints", {}).get(j, {}).get(f"{which}_mm")
            pairs.append((f"skating_joints.{j}.{which}_mm", m[which][j] if have is not None else None))
    for key, mine in pairs:
        theirs = got.get(key) if "." not in key else got["skating_joints"][key.split(".")[1]][key.split(".")[2]]
        if theirs is None or mine is None:
            bad.append(f"{key}: not in metrics.json")
        elif abs(theirs - mine) > tol:
            bad.append(f"{key}: metrics.json {theirs:.4f}, the files {mine:.4f} mm/frame")
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clips", nargs="+", type=Path)
    ap.add_argument("--joints", nargs="+", default=None, help="default: metrics.json's, else the Bandai names")
    ap.add_argument("--scale", type=float, default=None, help="metres per file unit (default: from the height)")
    ap.add_argument("--tolerance-mm", type=float, default=0.05)
    ap.add_argument("--no-compare", action="store_true", help="do not compare with metrics.json")
    args = ap.parse_args(argv)
    rows, failed = [], False
    for clip in args.clips:
        m = measure(clip, args.joints, args.scale)
        rows.append(m)
        ref, fil = m["reference"], m["filtered"]
        parts = [f"{k} {ref[k]:.3f} -> {fil[k]:.3f}" + (f" ({fil[k] / ref[k]:.2f}x)" if ref[k] > 0 else "")
                 for k in ref]
        print(f"{clip}: " + ", ".join(parts) + " mm/frame")
        if not args.no_compare and m["metrics"]:
            bad = _compare(m, args.tolerance_mm)
            print("  metrics.json: " + ("agrees" if not bad else "DIFFERS: " + "; ".join(bad)))
            failed |= bool(bad)
    if len(rows) > 1:
        for k in rows[0]["reference"]:
            r = np.array([m["reference"][k] for m in rows])
            f = np.array([m["filtered"][k] for m in rows])
            ok = r > 0
            print(f"{len(rows)} clips, {k}: median ratio {np.median(f[ok] / r[ok]):.3f}, total ratio "
                  f"{f[ok].sum() / r[ok].sum():.3f}, clips at or below 0.5x {int(np.sum(f[ok] / r[ok] <= 0.5))}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

"""Falls of the whole-clip OP3 tracking (``artimo record --robot op3``) on real Bandai takes, and how far the
base wanders from the reference's path on the takes it stays up on: the margin of ``Op3FallConfig``'s
base-error line (``docs/tuning.md#op3-fall``).

For every ``--every``-th walk take and the first ``--runs`` run takes, the first ``--seconds`` seconds
are retargeted and tracked (:func:`artimo.sim.op3.clip.track_op3`, default config); per take: the fall
(frame, time, cause), the largest base error before it, and the base errors a tighter line would have
called falls.

Usage: ``python benchmarks/op3_falls.py [--every 13] [--runs 3] [--seconds 5] [--data DIR]``
Writes ``benchmarks/results/op3_falls.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine_info, write_result
from artimo.motion import BANDAI, read_bvh
from artimo.sim.op3.clip import Op3TrackConfig, track_op3

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bandai-namco-2" / "data"


def _take(path: Path, seconds: float) -> dict:
    motion = read_bvh(path)
    n = int(round(seconds * motion.fps)) + 1
    motion = dataclasses.replace(motion, rotations=motion.rotations[:n], translations=motion.translations[:n])
    t0 = time.process_time()
    result = track_op3(motion, BANDAI, Op3TrackConfig())
    cpu = time.process_time() - t0
    m = result.metrics
    base = np.linalg.norm(result.qpos[:, :3] - result.reference_qpos[:, :3], axis=1)
    upright = base[: m["fall_frame"]] if m["fell"] else base
    return {
        "take": path.name, "frames": int(len(base)), "fell": m["fell"], "fall_time_s": m["fall_time_s"],
        "fall_cause": m["fall_cause"], "max_base_error_before_fall_mm": float(1e3 * upright.max()),
        "cpu_s": cpu,
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--every", type=int, default=13, help="every N-th walk take (sorted by name)")
    ap.add_argument("--runs", type=int, default=3, help="the first N run takes")
    ap.add_argument("--seconds", type=float, default=5.0, help="seconds of each take")
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the Bandai dataset-2 data folder")
    args = ap.parse_args()
    walks = sorted(args.data.glob("dataset-2_walk_*.bvh"))[:: args.every]
    runs = sorted(args.data.glob("dataset-2_run_*.bvh"))[: args.runs]
    if not walks:
        raise SystemExit(f"no walk takes under {args.data}")
    rows = []
    for path in walks + runs:
        rows.append(_take(path, args.seconds))
        print(rows[-1], flush=True)
    up = [r["max_base_error_before_fall_mm"] for r in rows if not r["fell"] and "_walk_" in r["take"]]
    summary = {
        "walks": len(walks), "walks_fell": sum(r["fell"] for r in rows if "_walk_" in r["take"]),
        "runs": len(runs), "runs_fell": sum(r["fell"] for r in rows if "_run_" in r["take"]),
        "upright_walks_max_base_error_mm": {"min": min(up), "median": float(np.median(up)), "max": max(up)} if up
        else None,
        "upright_walks_over_line": {f"{line} mm": sum(v > line for v in up) for line in (100, 150, 250, 500)},
        "fall_causes": sorted({r["fall_cause"] for r in rows if r["fell"]}),
    }  # fmt: skip
    out = write_result("op3_falls", {"benchmark": "op3_falls", "machine": machine_info(1), "seconds": args.seconds,
                                     "summary": summary, "takes": rows})
    print(summary)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

"""Record real takes with both recording presets, or compare two such recordings file by file, exactly.

Usage:
    python scripts/record_bit_check.py record OUT [--takes walk_normal_002 run_active_001]
    python scripts/record_bit_check.py compare OUT_BEFORE OUT_AFTER

``record`` writes one clip folder per take and preset into ``OUT`` (``artimo record``'s folder, no video):
``MOCAP_TRACK`` (``RecordConfig()``, mocap clips) and ``RECORD_TRACK`` (the generated motion's tracking) on
the shared Bandai takes (``../shared/data/bandai-namco-2``). ``compare`` checks every array of each folder's
``states.npz`` and the bytes of its ``filtered.bvh`` against the other's, prints what differs (the largest
difference of a float array) and exits 1 unless everything is bit for bit. Run ``record`` at the commit
before a change and after it (``docs/tuning.md#physics-speed``).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bandai-namco-2" / "data"
TAKES = ("walk_normal_002", "run_active_001")


def record(out: Path, takes: list[str]) -> None:
    """Each take (``dataset-2_<take>.bvh``) with both presets, into ``out/<take>_<preset>``."""
    from artimo.motion import read_bvh
    from artimo.sim.recording.recorder import RecordConfig, simulate_clip, write_clip
    from artimo.sim.tracking.presets import RECORD_TRACK

    for take in takes:
        motion = read_bvh(DATA / f"dataset-2_{take}.bvh")
        for name, config in (("mocap", RecordConfig(video=False)),
                             ("record", RecordConfig(video=False, track=RECORD_TRACK))):
            clip = simulate_clip(motion, config)
            write_clip(out / f"{take}_{name}", clip, config)
            print(f"{take} {name}: {clip.result.physics_steps} steps, fall {clip.metrics['fall']}", flush=True)


def compare(before: Path, after: Path) -> bool:
    """Whether every clip folder of ``before`` has the same ``states.npz`` arrays and ``filtered.bvh`` bytes
    in ``after``; prints each difference."""
    same = True
    for folder in sorted(p for p in before.iterdir() if p.is_dir()):
        other = after / folder.name
        with np.load(folder / "states.npz") as a, np.load(other / "states.npz") as b:
            for key in a.files:
                x, y = a[key], b[key]
                if not np.array_equal(x, y):
                    same = False
                    gap = float(np.abs(x.astype(float) - y.astype(float)).max()) if x.dtype.kind in "fib" else None
                    print(f"{folder.name}: states.npz {key} differs (largest difference {gap})")
        if (folder / "filtered.bvh").read_bytes() != (other / "filtered.bvh").read_bytes():
            same = False
            print(f"{folder.name}: filtered.bvh differs")
    print("bit for bit" if same else "not bit for bit")
    return same


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("record")
    r.add_argument("out", type=Path)
    r.add_argument("--takes", nargs="+", default=list(TAKES))
    c = sub.add_parser("compare")
    c.add_argument("before", type=Path)
    c.add_argument("after", type=Path)
    args = p.parse_args(argv)
    if args.command == "record":
        record(args.out, args.takes)
        return 0
    return 0 if compare(args.before, args.after) else 1


if __name__ == "__main__":
    sys.exit(main())

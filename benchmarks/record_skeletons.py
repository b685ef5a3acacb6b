"""Recorded quality across skeletons: the CMU walks and a few Bandai takes (falls, MPJPE, assist, skating).

    python benchmarks/record_skeletons.py                     # both CMU files + 4 Bandai takes, 1 process
    python benchmarks/record_skeletons.py --seconds 6 --jobs 2 --out record_skeletons_base

Each take is simulated with the default mocap :class:`RecordConfig` (no video, nothing written). The foot
skating is the recorder's own file measure (``skating_*`` of ``metrics.json``: the weighted slide of the
profile's contact joints in the reference and the filtered motion, :mod:`artimo.motion.foot_skating`), with
the sole corners' slide beside it as the diagnostic ``sole_corner_skating_*``. The goal of issue #21
part 2 on CMU: no fall, MPJPE < 60 mm, filtered skating at most half the reference's. Writes
``benchmarks/results/<out>.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine_info, write_result

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CMU = (SHARED / "cmu" / "131_02.bvh", SHARED / "cmu" / "scaled_131_02.bvh")
BANDAI = tuple(SHARED / "bandai-namco-2" / "data" / f"dataset-2_{n}.bvh" for n in (
    "walk_normal_001", "walk-turn-left_active_001", "run_active_001", "walk_elderly_007"))
KEYS = ("fall", "fall_time_s", "diverged", "mpjpe_global_mm", "mpjpe_local_mm", "assist_force_mean_bw",
        "assist_force_p95_bw", "assist_torque_mean_nm", "skating_reference_mm", "skating_filtered_mm",
        "skating_ratio_filtered_over_reference", "sole_corner_skating_reference_mm",
        "sole_corner_skating_simulation_mm",
        "body_mass_kg", "body_height_m")


CONTENTS = ("walk", "walk-turn-left", "walk-turn-right", "run")


def _spread(content: str, n: int) -> list[Path]:
    """``n`` Bandai takes of ``content`` evenly spread over the sorted takes (every style appears)."""
    files = sorted((SHARED / "bandai-namco-2" / "data").glob(f"dataset-2_{content}_*.bvh"))
    if n <= 0 or not files:
        return []
    return [files[i] for i in dict.fromkeys(np.linspace(0, len(files) - 1, n + 2)[1:-1].round().astype(int))]


def one(job: tuple) -> dict:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from artimo.motion import detect_profile, read_bvh
    from artimo.sim.recording.recorder import RecordConfig, simulate_clip

    path, seconds = job
    m = read_bvh(path)
    if seconds is not None:
        m = m.slice(0, round(seconds * m.fps) + 1)
    t0, c0 = time.perf_counter(), time.process_time()
    clip = simulate_clip(m, RecordConfig(video=False))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    prof = detect_profile(clip.motion.skeleton)
    out = {k: clip.metrics.get(k) for k in KEYS}  # skating_*: the file measure (motion/foot_skating.py)
    ref_sk, fil_sk = out["skating_reference_mm"], out["skating_filtered_mm"]
    out.update(take=Path(path).name, profile=prof.name, frames=clip.motion.num_frames, wall_s=wall, cpu_s=cpu,
               file_skating_reference_mm=ref_sk, file_skating_filtered_mm=fil_sk,
               file_skating_ratio=out["skating_ratio_filtered_over_reference"])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=None, help="only the first SECONDS of each take")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--no-bandai", action="store_true")
    ap.add_argument("--bandai-extra", type=int, default=0,
                    help="also N takes of each of walk, walk-turn-left, walk-turn-right and run (spread out)")
    ap.add_argument("--out", default="record_skeletons")
    args = ap.parse_args()
    takes = [p for p in CMU + (() if args.no_bandai else BANDAI) if p.exists()]
    takes += [p for c in CONTENTS for p in _spread(c, args.bandai_extra) if p not in takes]
    if not takes:
        raise SystemExit(f"no takes found under {SHARED}")
    info = machine_info(threads=args.jobs, packages=("numpy", "mujoco"))
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(one, [(p, args.seconds) for p in takes]))
    for r in rows:
        print(f"{r['take']:40s} {r['profile']:8s} fall={r['fall']!s:5s} t={r['fall_time_s']} "
              f"mpjpe={r['mpjpe_global_mm']:.1f} assist={r['assist_force_mean_bw']:.3f} "
              f"skate ref/fil={r['file_skating_reference_mm']:.2f}/{r['file_skating_filtered_mm']:.2f} "
              f"m={r['body_mass_kg']:.1f} h={r['body_height_m']:.2f} cpu={r['cpu_s']:.0f}s")
    path = write_result(args.out, {"machine": info, "loadavg_1min_at_end": os.getloadavg()[0],
                                   "seconds": args.seconds, "clips": rows})
    print(path)


if __name__ == "__main__":
    main()

"""Read + forward kinematics speed of artimo's BVH loader, against bvhio, on the same files.

Usage: python benchmarks/bvh_load.py [DATA_DIR] [--repeats 3] [--bvhio-files 12]

- artimo: ``read_bvh`` then ``forward_kinematics`` (world rotations and positions of every joint
  in every frame) for every take in DATA_DIR/data/*.bvh (default: ../shared/data/bandai-namco-2).
- bvhio: ``readAsHierarchy`` then, for every frame, ``loadPose`` and every joint's ``PositionWorld``
  and ``RotationWorld`` (the same output), on an evenly spaced subset of the takes (it is slow);
  its MB/s is per MB of that subset.

One thread (OMP/OPENBLAS/MKL set to 1 before numpy loads). A second artimo figure is taken after
telling glibc to keep freed memory (mallopt), a setting an application may choose for bulk loading
(the library does not change it). The machine may be shared: every file is
timed ``--repeats`` times and the fastest run of each file counts (wall clock and process CPU time
both reported), and the load average is recorded. Writes benchmarks/results/bvh_load.json.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine_info, write_result
from artimo.motion import forward_kinematics, read_bvh
from artimo.motion.bvh_numbers import parse_values

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "bandai-namco-2"


def _time_file(fn, path: Path, repeats: int) -> tuple[float, float]:
    best_wall, best_cpu = float("inf"), float("inf")
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn(path)
        best_wall = min(best_wall, time.perf_counter() - w)
        best_cpu = min(best_cpu, time.process_time() - c)
    return best_wall, best_cpu


def _tune_malloc() -> bool:
    """Keep freed memory in the process, as the ``artimo`` command does at start (process-wide)."""
    from artimo.cli import keep_freed_memory

    return keep_freed_memory()


def _time_all(fn, files: list[Path], repeats: int) -> tuple[float, float]:
    wall = cpu = 0.0
    for f in files:
        w, c = _time_file(fn, f, repeats)
        wall += w
        cpu += c
    return wall, cpu


def artimo_load(path: Path) -> None:
    m = read_bvh(path)
    forward_kinematics(m.skeleton, m.rotations, m.translations)


def parse_only(path: Path) -> None:
    """Just the number parsing of the motion block (the floor that read + FK cannot beat)."""
    data = path.read_bytes()
    start = data.index(b"\n", data.index(b"Frame Time:")) + 1
    frames = int(data[data.index(b"Frames:") + 7 : data.index(b"Frame Time:")])
    ncols = data[:start].count(b"position") + data[:start].count(b"rotation")
    if parse_values(data, start, frames, ncols) is None:
        raise SystemExit(f"{path}: motion block did not parse")


def bvhio_load(path: Path) -> None:
    import bvhio

    root = bvhio.readAsHierarchy(str(path))
    joints = root.layout()
    frames = len(root.Keyframes) if root.Keyframes else 1
    for f in range(frames):
        root.loadPose(f)
        for joint, _, _ in joints:
            _ = joint.PositionWorld, joint.RotationWorld


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="?", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--bvhio-files", type=int, default=12)
    args = ap.parse_args()
    files = sorted((args.data / "data").glob("*.bvh"))
    if not files:
        raise SystemExit(f"no BVH files under {args.data / 'data'}")
    sizes = {f: f.stat().st_size for f in files}
    total_mb = sum(sizes.values()) / 1e6
    load_before = os.getloadavg()

    artimo_load(files[0])  # warm imports
    t0 = time.perf_counter()
    wall, cpu = _time_all(artimo_load, files, args.repeats)
    artimo_elapsed = time.perf_counter() - t0
    p_wall, p_cpu = _time_all(parse_only, files, args.repeats)
    tuned = _tune_malloc()  # from here on, for the second artimo figure (and bvhio)
    t_wall, t_cpu = _time_all(artimo_load, files, args.repeats) if tuned else (float("nan"), float("nan"))

    step = max(1, len(files) // max(args.bvhio_files, 1))
    subset = files[::step][: args.bvhio_files]
    sub_mb = sum(sizes[f] for f in subset) / 1e6
    b_wall = b_cpu = 0.0
    a_wall_sub = a_cpu_sub = 0.0
    for f in subset:
        w, c = _time_file(bvhio_load, f, 1)
        b_wall += w
        b_cpu += c
        w, c = _time_file(artimo_load, f, args.repeats)
        a_wall_sub += w
        a_cpu_sub += c
    load_after = os.getloadavg()

    result = {
        "what": "read + forward kinematics (world rotations and positions, all joints, all frames)",
        "machine": machine_info(threads=1, packages=("numpy", "bvhio")),
        "loadavg_1_5_15_before": load_before,
        "loadavg_1_5_15_after": load_after,
        "files": len(files),
        "megabytes": round(total_mb, 2),
        "repeats_per_file": args.repeats,
        "artimo": {
            "seconds_wall_best_per_file": round(wall, 3),
            "seconds_cpu_best_per_file": round(cpu, 3),
            "mb_per_s_wall": round(total_mb / wall, 1),
            "mb_per_s_cpu": round(total_mb / cpu, 1),
            "seconds_elapsed_all_repeats": round(artimo_elapsed, 2),
        },
        "artimo_malloc_no_trim": {
            "what": "the same after mallopt(M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = 256 MiB): glibc keeps freed "
            "memory, so the next file's arrays do not page-fault again (an application-level setting)",
            "applied": tuned,
            "mb_per_s_wall": round(total_mb / t_wall, 1),
            "mb_per_s_cpu": round(total_mb / t_cpu, 1),
        },
        "parse_only_floor": {
            "what": "numpy.loadtxt of every motion block, nothing else",
            "mb_per_s_wall": round(total_mb / p_wall, 1),
            "mb_per_s_cpu": round(total_mb / p_cpu, 1),
            "share_of_read_fk_cpu": round(p_cpu / cpu, 3),
        },
        "bvhio": {
            "files": len(subset),
            "megabytes": round(sub_mb, 2),
            "seconds_wall": round(b_wall, 3),
            "seconds_cpu": round(b_cpu, 3),
            "mb_per_s_wall": round(sub_mb / b_wall, 2),
            "mb_per_s_cpu": round(sub_mb / b_cpu, 2),
            "artimo_mb_per_s_wall_same_files": round(sub_mb / a_wall_sub, 1),
        },
        "ratio_artimo_over_bvhio_same_files_wall": round(b_wall / a_wall_sub, 1),
        "ratio_artimo_over_bvhio_same_files_cpu": round(b_cpu / a_cpu_sub, 1),
        "target_mb_per_s": 100.0,
        "notes": (
            "best of the repeats per file; CPU time is the process's own, less affected by other users of "
            "a shared machine. Parser alternatives measured on these files (CPU MB/s, loaded machine): "
            "numpy.loadtxt ~190 (used), numpy.fromstring ~125, bytes.split + float ~100, fixed-point "
            "integer parse with layout proof ~135."
        ),
    }
    path = write_result("bvh_load", result)
    print(
        f"artimo {result['artimo']['mb_per_s_wall']} MB/s wall ({result['artimo']['mb_per_s_cpu']} CPU; "
        f"{result['artimo_malloc_no_trim']['mb_per_s_wall']} wall with malloc kept) over "
        f"{total_mb:.0f} MB; bvhio {result['bvhio']['mb_per_s_wall']} MB/s on {len(subset)} files; ratio "
        f"{result['ratio_artimo_over_bvhio_same_files_wall']}x; load {load_before[0]:.1f}->{load_after[0]:.1f}; "
        f"wrote {path}"
    )


if __name__ == "__main__":
    main()

"""Read + forward kinematics speed of artimo's BVH loader: the fixed-point parser against the
numpy.loadtxt path it replaced (the baseline, in the same run) and against bvhio, on the same files.

Usage: python benchmarks/bvh_load.py [DATA_DIR] [--repeats 3] [--bvhio-files 12] [--every 1]

- new: ``read_bvh`` then ``forward_kinematics`` (world rotations and positions of every joint in
  every frame) for every take in DATA_DIR/data/*.bvh (default: ../shared/data/bandai-namco-2).
- baseline: the same with the motion block parsed by ``numpy.loadtxt``
  (:func:`artimo.motion.bvh_numbers.parse_any`, the reader's parser before the fixed-point path),
  timed on each file right after the new path, so that both see the same machine load.
- parse-only floors: each parser alone on every motion block.
- bvhio: ``readAsHierarchy`` then, for every frame, ``loadPose`` and every joint's ``PositionWorld``
  and ``RotationWorld`` (the same output), on an evenly spaced subset of the takes (it is slow);
  its MB/s is per MB of that subset.

One thread (OMP/OPENBLAS/MKL set to 1 before numpy loads). Every path is timed again after telling
glibc to keep freed memory (mallopt), a setting an application may choose for bulk loading (the
``artimo`` command does; the library does not). The machine may be shared: every file is timed
``--repeats`` times and the fastest run of each file counts (wall clock and process CPU time both
reported), and the load average is recorded. Writes benchmarks/results/bvh_load.json.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine_info, write_result
from artimo.motion import bvh_read, forward_kinematics, read_bvh
from artimo.motion.bvh_numbers import parse_any, parse_fixed_point, parse_values

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "bandai-namco-2"
TARGET_MB_PER_S = 100.0


def _time_file(fn: Callable[[Path], None], path: Path, repeats: int) -> tuple[float, float]:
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


def new_load(path: Path) -> None:
    m = read_bvh(path)
    forward_kinematics(m.skeleton, m.rotations, m.translations)


def baseline_load(path: Path) -> None:
    """The reader as it was: the motion block parsed by numpy.loadtxt."""
    bvh_read.parse_values = parse_any
    try:
        new_load(path)
    finally:
        bvh_read.parse_values = parse_values


def _block(path: Path) -> tuple[bytes, int, int, int]:
    data = path.read_bytes()
    start = data.index(b"\n", data.index(b"Frame Time:")) + 1
    frames = int(data[data.index(b"Frames:") + 7 : data.index(b"Frame Time:")])
    ncols = data[:start].count(b"position") + data[:start].count(b"rotation")
    return data, start, frames, ncols


def _parse_with(parser: Callable[[bytes, int, int, int], object]) -> Callable[[Path], None]:
    def run(path: Path) -> None:
        """Just the number parsing of the motion block (the floor that read + FK cannot beat)."""
        if parser(*_block(path)) is None:
            raise SystemExit(f"{path}: motion block did not parse with {parser.__name__}")

    return run


def bvhio_load(path: Path) -> None:
    import bvhio

    root = bvhio.readAsHierarchy(str(path))
    joints = root.layout()
    frames = len(root.Keyframes) if root.Keyframes else 1
    for f in range(frames):
        root.loadPose(f)
        for joint, _, _ in joints:
            _ = joint.PositionWorld, joint.RotationWorld


def _interleaved(paths: dict[str, Callable[[Path], None]], files: list[Path], repeats: int) -> dict[str, list[float]]:
    """Summed best-of-``repeats`` (wall, CPU) seconds per path, the paths timed file by file in turn."""
    totals = {name: [0.0, 0.0] for name in paths}
    for f in files:
        for name, fn in paths.items():
            w, c = _time_file(fn, f, repeats)
            totals[name][0] += w
            totals[name][1] += c
    return totals


def _rates(totals: dict[str, list[float]], mb: float) -> dict[str, dict[str, float]]:
    out = {}
    for name, (wall, cpu) in totals.items():
        out[name] = {
            "seconds_wall": round(wall, 3),
            "seconds_cpu": round(cpu, 3),
            "mb_per_s_wall": round(mb / wall, 1),
            "mb_per_s_cpu": round(mb / cpu, 1),
        }
    return out


def _ratios(rates: dict[str, dict[str, float]], new: str, old: str) -> dict[str, float]:
    return {
        "wall": round(rates[new]["mb_per_s_wall"] / rates[old]["mb_per_s_wall"], 2),
        "cpu": round(rates[new]["mb_per_s_cpu"] / rates[old]["mb_per_s_cpu"], 2),
    }


def _phase(files: list[Path], repeats: int, mb: float) -> dict[str, object]:
    paths = {
        "new": new_load,
        "baseline": baseline_load,
        "parse_fixed_point": _parse_with(parse_fixed_point),
        "parse_loadtxt": _parse_with(parse_any),
    }
    rates = _rates(_interleaved(paths, files, repeats), mb)
    new_cpu = rates["new"]["seconds_cpu"]
    return {
        "read_fk_new": rates["new"],
        "read_fk_baseline_loadtxt": rates["baseline"],
        "ratio_new_over_baseline": _ratios(rates, "new", "baseline"),
        "parse_only_fixed_point": {
            **rates["parse_fixed_point"],
            "share_of_read_fk_cpu": round(rates["parse_fixed_point"]["seconds_cpu"] / new_cpu, 3),
        },
        "parse_only_loadtxt": rates["parse_loadtxt"],
        "ratio_parse_fixed_point_over_loadtxt": _ratios(rates, "parse_fixed_point", "parse_loadtxt"),
        "rest_of_read_fk_cpu_seconds": round(new_cpu - rates["parse_fixed_point"]["seconds_cpu"], 3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="?", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--bvhio-files", type=int, default=12)
    ap.add_argument("--every", type=int, default=1, help="time every N-th take only (a quick run, not written)")
    args = ap.parse_args()
    files = sorted((args.data / "data").glob("*.bvh"))[:: args.every]
    if not files:
        raise SystemExit(f"no BVH files under {args.data / 'data'}")
    sizes = {f: f.stat().st_size for f in files}
    total_mb = sum(sizes.values()) / 1e6
    load_before = os.getloadavg()

    new_load(files[0])  # warm imports
    baseline_load(files[0])
    t0 = time.perf_counter()
    default_malloc = _phase(files, args.repeats, total_mb)
    tuned = _tune_malloc()  # from here on: the malloc-kept figures (and bvhio)
    kept = _phase(files, args.repeats, total_mb) if tuned else None
    elapsed = time.perf_counter() - t0

    step = max(1, len(files) // max(args.bvhio_files, 1))
    subset = files[::step][: args.bvhio_files]
    sub_mb = sum(sizes[f] for f in subset) / 1e6
    b_wall = b_cpu = a_wall = a_cpu = 0.0
    for f in subset:
        w, c = _time_file(bvhio_load, f, 1)
        b_wall, b_cpu = b_wall + w, b_cpu + c
        w, c = _time_file(new_load, f, args.repeats)
        a_wall, a_cpu = a_wall + w, a_cpu + c
    load_after = os.getloadavg()

    new = default_malloc["read_fk_new"]
    result = {
        "what": "read + forward kinematics (world rotations and positions, all joints, all frames)",
        "command": "python benchmarks/bvh_load.py",
        "machine": machine_info(threads=1, packages=("numpy", "bvhio")),
        "loadavg_1_5_15_before": load_before,
        "loadavg_1_5_15_after": load_after,
        "files": len(files),
        "megabytes": round(total_mb, 2),
        "repeats_per_file": args.repeats,
        "seconds_elapsed_both_phases": round(elapsed, 1),
        "target_mb_per_s": TARGET_MB_PER_S,
        "target_met_default_malloc_cpu": new["mb_per_s_cpu"] >= TARGET_MB_PER_S,
        "default_malloc": default_malloc,
        "malloc_no_trim": {
            "what": "the same after mallopt(M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = 256 MiB): glibc keeps freed "
            "memory, so the next file's arrays do not page-fault again (an application-level setting)",
            "applied": tuned,
            **(kept or {}),
        },
        "bvhio": {
            "files": len(subset),
            "megabytes": round(sub_mb, 2),
            "seconds_wall": round(b_wall, 3),
            "seconds_cpu": round(b_cpu, 3),
            "mb_per_s_wall": round(sub_mb / b_wall, 2),
            "mb_per_s_cpu": round(sub_mb / b_cpu, 2),
            "artimo_mb_per_s_wall_same_files": round(sub_mb / a_wall, 1),
            "artimo_mb_per_s_cpu_same_files": round(sub_mb / a_cpu, 1),
        },
        "ratio_artimo_over_bvhio_same_files_wall": round(b_wall / a_wall, 1),
        "ratio_artimo_over_bvhio_same_files_cpu": round(b_cpu / a_cpu, 1),
        "notes": (
            "best of the repeats per file, the paths timed in turn on each file; CPU time is the process's "
            "own, less affected by other users of a shared machine. The baseline is the reader with "
            "numpy.loadtxt parsing the motion block (the path before the fixed-point parser); the two give "
            "bit-identical arrays (tests/motion/test_bvh_numbers.py). docs/tuning-bvh.md has the other "
            "parsers measured and where the rest of the time goes."
        ),
    }
    path = write_result("bvh_load", result) if args.every == 1 else "(not written: --every)"
    base = default_malloc["read_fk_baseline_loadtxt"]
    print(
        f"read + FK: new {new['mb_per_s_cpu']} MB/s CPU ({new['mb_per_s_wall']} wall), baseline loadtxt "
        f"{base['mb_per_s_cpu']} CPU, ratio {default_malloc['ratio_new_over_baseline']['cpu']}x; "
        f"malloc kept: new {kept['read_fk_new']['mb_per_s_cpu'] if kept else 'n/a'} CPU; parse only "
        f"{default_malloc['parse_only_fixed_point']['mb_per_s_cpu']} vs loadtxt "
        f"{default_malloc['parse_only_loadtxt']['mb_per_s_cpu']} CPU; bvhio {result['bvhio']['mb_per_s_wall']} "
        f"MB/s ({result['ratio_artimo_over_bvhio_same_files_cpu']}x CPU); {total_mb:.0f} MB; load "
        f"{load_before[0]:.1f}->{load_after[0]:.1f}; wrote {path}"
    )


if __name__ == "__main__":
    main()

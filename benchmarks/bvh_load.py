"""Read + forward kinematics speed of artimo's BVH loader: the fixed-point parser against the
numpy.loadtxt path it replaced (the baseline, in the same run) and against bvhio, on the same files;
and where the time goes.

Usage: python benchmarks/bvh_load.py [DATA_DIR] [--repeats 3] [--bvhio-files 12] [--every 1]

- new: ``read_bvh`` then ``forward_kinematics`` (world rotations and positions of every joint in every
  frame) for every take in DATA_DIR/data/*.bvh (default: ../shared/data/bandai-namco-2).
- baseline: the same with the motion block parsed by ``numpy.loadtxt`` (``bvh_numbers.parse_any``, the
  parser before the fixed-point path); the paths take turns on blocks of 16 takes (the same load).
- parse-only floors: each parser alone on every motion block.
- FK alone: the depth-batched ``forward_kinematics`` against the per-joint BLAS one it replaced
  (:func:`fk_per_joint_blas`), on the same motions (every 4th take).
- why: CPU time per stage inside the read + FK loop, the fixed cost of a take (one-frame copies of
  takes), and the primitives the stages are made of, timed alone on this CPU.
- bvhio: ``readAsHierarchy``, then per frame ``loadPose`` and every joint's ``PositionWorld`` and
  ``RotationWorld`` (the same output), on an evenly spaced subset of the takes (it is slow).

One thread (OMP/OPENBLAS/MKL set to 1 before numpy loads). Every path is timed again after telling
glibc to keep freed memory (mallopt), as the ``artimo`` command does (the library does not). Every
file is timed ``--repeats`` times and the fastest run counts (wall and process CPU time both
reported); the load average is recorded. Writes benchmarks/results/bvh_load.json.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse
import re
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine_info, write_result
from artimo.motion import bvh_read, forward_kinematics, kinematics, read_bvh
from artimo.motion.bvh_numbers import parse_any, parse_fixed_point, parse_values
from artimo.motion.rotations import matrix_from_quat

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "bandai-namco-2"
TARGET_MB_PER_S = 100.0


# (module, attribute, stage): the reader's and FK's steps, wrapped while the stage pass runs
STAGES = (
    (bvh_read, "parse_values", "motion block numbers (fixed-point parser)"),
    (bvh_read, "parse_hierarchy", "HIERARCHY header"),
    (bvh_read, "_local_arrays", "channels to quaternions and translations"),
    (bvh_read, "detect_up_axis", "up-axis detection"),
    (bvh_read, "_file_scale", "unit scale"),
    (kinematics, "matrix_components", "FK: local quaternions to matrices"),
    (kinematics, "_fk_levels", "FK: depth-batched products"),
)


def fk_per_joint_blas(skeleton, rotations: np.ndarray, translations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The forward kinematics before the depth-batched one (the baseline): per joint, one ``matmul``
    of ``(F, 3, 3)`` stacks (a BLAS call per 3x3 product) and one ``einsum`` for the position."""
    local = matrix_from_quat(np.swapaxes(rotations, 0, 1))  # (J, F, 3, 3)
    t = np.swapaxes(translations, 0, 1)
    j, f = local.shape[:2]
    glob_p = np.empty((j, f, 3))
    glob_p[0] = t[0]
    parents = skeleton.parents
    for i in range(1, j):
        gp = local[parents[i]]
        np.add(glob_p[parents[i]], np.einsum("fab,fb->fa", gp, t[i]), out=glob_p[i])
        np.matmul(gp, local[i], out=local[i])
    return np.swapaxes(local, 0, 1), np.swapaxes(glob_p, 0, 1)


def _best(fn: Callable[[], object], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        c = time.process_time()
        fn()
        best = min(best, time.process_time() - c)
    return best


def fk_comparison(files: list[Path], repeats: int) -> dict[str, float]:
    """FK alone, new against the per-joint BLAS baseline, on the same motions, and their largest differences."""
    new = old = d_rot = d_pos = 0.0
    for f in files:
        m = read_bvh(f)
        args = (m.skeleton, m.rotations, m.translations)
        new += _best(lambda a=args: kinematics.forward_kinematics(*a), repeats)
        old += _best(lambda a=args: fk_per_joint_blas(*a), repeats)
        (ra, pa), (rb, pb) = kinematics.forward_kinematics(*args), fk_per_joint_blas(*args)
        d_rot, d_pos = max(d_rot, float(np.abs(ra - rb).max())), max(d_pos, float(np.abs(pa - pb).max()))
    return {
        **{"files": len(files), "fk_new_cpu_s": round(new, 3), "fk_per_joint_blas_cpu_s": round(old, 3)},
        "ratio_new_over_per_joint": round(old / new, 2),
        "max_abs_difference_rotations": d_rot,
        "max_abs_difference_positions_m": d_pos,
    }


def stage_breakdown(files: list[Path], mb: float, repeats: int) -> dict[str, object]:
    """CPU seconds per stage of read + FK over ``files`` (the steps wrapped in place; per file, the
    fastest of ``repeats`` runs counts, as in the timed phases)."""
    run: dict[str, float] = {}
    spent = {"file read (Path.read_bytes, timed apart)": 0.0, **{name: 0.0 for _, _, name in STAGES}}
    saved = [(module, attr, getattr(module, attr)) for module, attr, _ in STAGES]
    for (module, attr, fn), (_, _, name) in zip(saved, STAGES, strict=True):

        def timed(*args, _fn=fn, _name=name):
            c = time.process_time()
            out = _fn(*args)
            run[_name] = run.get(_name, 0.0) + time.process_time() - c
            return out

        setattr(module, attr, timed)
    total = 0.0
    try:
        for f in files:
            best: dict[str, float] = {"total": float("inf")}
            for _ in range(repeats):
                run.clear()
                read = _best(f.read_bytes, 1)  # the read inside new_load, timed apart
                run["total"] = _best(lambda f=f: new_load(f), 1)
                run["file read (Path.read_bytes, timed apart)"] = read
                best = min(best, dict(run), key=lambda r: r["total"])
            total += best.pop("total")
            for k, v in best.items():
                spent[k] += v
    finally:
        for module, attr, fn in saved:
            setattr(module, attr, fn)
    spent["the rest (regexes, Motion and Skeleton, Python glue)"] = total - sum(spent.values())
    return {
        "total_cpu_s": round(total, 3),
        "mb_per_s_cpu": round(mb / total, 1),
        "stages": {k: {"cpu_s": round(v, 3), "share": round(v / total, 3)} for k, v in spent.items()},
    }


def _one_frame(data: bytes) -> bytes:  # the take with its first frame only (same header, same columns)
    head, _, rest = data.partition(b"Frame Time:")
    ftime, _, block = rest.partition(b"\n")
    return re.sub(rb"Frames:\s*\d+", b"Frames: 1", head) + b"Frame Time:" + ftime + b"\n" + block.split(b"\n")[0]


def fixed_cost(files: list[Path], repeats: int) -> dict[str, float]:
    """The per-take cost that does not grow with the frames: read + FK of one-frame copies of takes
    (from bytes: no file I/O), against the same of the whole takes; medians over the takes."""

    def read_fk(data: bytes) -> None:
        m = bvh_read.parse_bvh(data, "<bench>")
        kinematics.forward_kinematics(m.skeleton, m.rotations, m.translations)

    datas = [f.read_bytes() for f in files]
    one = statistics.median(_best(lambda b=b: read_fk(b), repeats) for b in map(_one_frame, datas))
    full = statistics.median(_best(lambda b=d: read_fk(b), repeats) for d in datas)
    return {
        **{"takes": len(files), "median_us_one_frame_take": round(one * 1e6, 1)},
        "median_us_whole_take": round(full * 1e6, 1),
        "median_take_kb": round(statistics.median(len(d) for d in datas) / 1e3, 1),
        "fixed_share_of_a_median_take": round(one / full, 3),
    }


def primitive_floors(path: Path, repeats: int = 50) -> dict[str, object]:
    """What the stages are made of, timed alone on one take on this CPU (best of ``repeats``), and the
    parser's floor from its operation counts (4 byte passes, 2 flatnonzero, 74 operations on the
    values' words: counted in artimo.motion.bvh_numbers)."""
    data = path.read_bytes()
    block = np.frombuffer(data, np.uint8)[data.index(b"\n", data.index(b"Frame Time:")) + 1 :]
    mask = np.equal(block, 46)
    words = np.zeros(np.count_nonzero(mask), np.uint64)
    m = read_bvh(path)
    f, j = m.rotations.shape[:2]
    angles, small, mats = np.random.default_rng(0).uniform(-1.5, 1.5, (3, f, j)), np.zeros(3), np.ones((f, 3, 3))
    us = {
        "byte pass": _best(lambda: np.count_nonzero(np.equal(block, 46, out=mask)), repeats),
        "flatnonzero": _best(lambda: np.flatnonzero(mask), repeats),
        "word op": _best(lambda: np.add(words, 1, out=words), repeats),
        "sin of every half angle (libm)": _best(lambda: np.sin(angles), repeats),
        "numpy call on a 3-vector (overhead)": _best(lambda: [np.add(small, 1, out=small) for _ in range(99)], 9) / 99,
        "a 3x3 BLAS matmul per joint and frame (old FK)": _best(lambda: np.matmul(mats, mats), repeats) * (j - 1),
    }
    floor = 4 * us["byte pass"] + 2 * us["flatnonzero"] + 74 * us["word op"]
    return {
        **{"take": path.name, "frames": f, "joints": j, "values": int(words.size)},
        "block_kb": round(block.size / 1e3, 1),
        "us": {k: round(v * 1e6, 2) for k, v in us.items()},
        "parse_floor_us_of_this_design": round(floor * 1e6, 1),
    }


def _time_file(fn: Callable[[Path], None], path: Path, repeats: int) -> tuple[float, float]:
    best_wall, best_cpu = float("inf"), float("inf")
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn(path)
        best_wall = min(best_wall, time.perf_counter() - w)
        best_cpu = min(best_cpu, time.process_time() - c)
    return best_wall, best_cpu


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
    return data, start, frames, data[:start].count(b"position") + data[:start].count(b"rotation")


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
    """Summed best-of-``repeats`` (wall, CPU) seconds per path, taking turns on blocks of 16 takes (the
    same load for all, each path in its own allocator state, as when reading many takes)."""
    totals = {name: [0.0, 0.0] for name in paths}
    for b in range(0, len(files), 16):
        for name, fn in paths.items():
            for f in files[b : b + 16]:
                totals[name] = [a + t for a, t in zip(totals[name], _time_file(fn, f, repeats), strict=True)]
    return totals


def _rates(totals: dict[str, list[float]], mb: float) -> dict[str, dict[str, float]]:
    keys = ("seconds_wall", "seconds_cpu", "mb_per_s_wall", "mb_per_s_cpu")
    rows = {n: (round(w, 3), round(c, 3), round(mb / w, 1), round(mb / c, 1)) for n, (w, c) in totals.items()}
    return {n: dict(zip(keys, row, strict=True)) for n, row in rows.items()}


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
    alone = _rates(_interleaved({"new": new_load}, files, repeats), mb)["new"]  # bulk reading: no other path
    rates = _rates(_interleaved(paths, files, repeats), mb)
    new_cpu = rates["new"]["seconds_cpu"]
    return {
        "read_fk_new_alone_in_sequence": alone,
        "read_fk_new": rates["new"],
        "read_fk_baseline_loadtxt": rates["baseline"],
        "ratio_new_over_baseline": _ratios(rates, "new", "baseline"),
        "parse_only_fixed_point": {
            **rates["parse_fixed_point"],
            "share_of_read_fk_cpu": round(rates["parse_fixed_point"]["seconds_cpu"] / new_cpu, 3),
        },
        "parse_only_loadtxt": rates["parse_loadtxt"],
        "ratio_parse_fixed_point_over_loadtxt": _ratios(rates, "parse_fixed_point", "parse_loadtxt"),
    }


def _bvhio_rates(files: list[Path], sizes: dict[Path, int], count: int, repeats: int) -> dict[str, float]:
    subset = files[:: max(1, len(files) // max(count, 1))][:count]
    sub_mb = sum(sizes[f] for f in subset) / 1e6
    b_wall, b_cpu = np.sum([_time_file(bvhio_load, f, 1) for f in subset], axis=0)
    a_wall, a_cpu = np.sum([_time_file(new_load, f, repeats) for f in subset], axis=0)
    return {
        **{"files": len(subset), "megabytes": round(sub_mb, 2)},
        "mb_per_s_wall": round(sub_mb / b_wall, 2),
        "mb_per_s_cpu": round(sub_mb / b_cpu, 2),
        "artimo_mb_per_s_cpu_same_files": round(sub_mb / a_cpu, 1),
        "ratio_artimo_over_bvhio_cpu": round(b_cpu / a_cpu, 1),
        "ratio_artimo_over_bvhio_wall": round(b_wall / a_wall, 1),
    }


def _why(files: list[Path], mb: float, repeats: int) -> dict[str, object]:
    """Where the time goes: stages in the loop, the fixed cost of a take, the primitives' floors."""
    median = sorted(files, key=lambda f: f.stat().st_size)[len(files) // 2]
    fixed = fixed_cost(files[:: max(1, len(files) // 24)], repeats)
    return {"stages_in_the_loop": stage_breakdown(files, mb, repeats), "fixed_cost_per_take": fixed,
            "primitive_floors_on_the_median_take": primitive_floors(median)}


def _cpu_flags() -> list[str]:  # the vector extensions the speed depends on
    lines = Path("/proc/cpuinfo").read_text().splitlines() if Path("/proc/cpuinfo").exists() else []
    flags = next((ln.split(":", 1)[1].split() for ln in lines if ln.startswith("flags")), [])
    return sorted(set(flags) & {"avx2", "fma", "avx512f", "avx512dq", "asimd"})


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
    for f in files:  # warm: imports, and every take in the page cache (a cold first read costs CPU too)
        f.read_bytes()
    new_load(files[0]), baseline_load(files[0])
    t0 = time.perf_counter()
    default_malloc = _phase(files, args.repeats, total_mb)
    fk = fk_comparison(files[::4], args.repeats)
    why = _why(files, total_mb, args.repeats)
    from artimo.cli import keep_freed_memory  # (lazily: the command's imports)

    tuned = keep_freed_memory()  # from here on: the malloc-kept figures (and bvhio), as the command does
    kept = _phase(files, args.repeats, total_mb) if tuned else None
    elapsed = time.perf_counter() - t0
    bvhio = _bvhio_rates(files, sizes, args.bvhio_files, args.repeats)
    new = default_malloc["read_fk_new"]
    result = {
        "what": "read + forward kinematics (world rotations and positions, all joints, all frames)",
        "command": "python benchmarks/bvh_load.py",
        "machine": {**machine_info(threads=1, packages=("numpy", "bvhio")), "cpu_flags": _cpu_flags()},
        "loadavg_1_5_15_before": load_before,
        "loadavg_1_5_15_after": os.getloadavg(),
        "files": len(files),
        "megabytes": round(total_mb, 2),
        "repeats_per_file": args.repeats,
        "seconds_elapsed": round(elapsed, 1),
        "target_mb_per_s": TARGET_MB_PER_S,
        "target_met_default_malloc_cpu": new["mb_per_s_cpu"] >= TARGET_MB_PER_S,
        "default_malloc": default_malloc,
        "fk_alone_new_vs_per_joint_blas": fk,
        "malloc_no_trim": {
            "what": "the same after mallopt(M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = 256 MiB): glibc keeps freed "
            "memory, so the next file's arrays do not page-fault again (an application-level setting)",
            "applied": tuned,
            **(kept or {}),
        },
        "bvhio": bvhio,
        "why": why,
        "notes": (
            "best of the repeats per file, the paths taking turns on blocks of 16 takes; CPU time is the process's "
            "own, less affected by other users of a shared machine (but a busy sibling hyperthread still "
            "slows it). The baseline is the reader with numpy.loadtxt parsing the motion block (the path "
            "before the fixed-point parser); the two give bit-identical arrays (tests/motion/"
            "test_bvh_numbers.py). docs/tuning-bvh.md reads the 'why' section."
        ),
    }
    path = write_result("bvh_load", result) if args.every == 1 else "(not written: --every)"
    base = default_malloc["read_fk_baseline_loadtxt"]
    alone, kept_new = default_malloc["read_fk_new_alone_in_sequence"], kept["read_fk_new"] if kept else {}
    print(
        f"read + FK MB/s CPU: new {new['mb_per_s_cpu']} (alone {alone['mb_per_s_cpu']}), loadtxt "
        f"{base['mb_per_s_cpu']}, ratio {default_malloc['ratio_new_over_baseline']['cpu']}x; malloc kept: new "
        f"{kept_new.get('mb_per_s_cpu')}; FK {fk['ratio_new_over_per_joint']}x; bvhio {bvhio['mb_per_s_cpu']} "
        f"({bvhio['ratio_artimo_over_bvhio_cpu']}x); {total_mb:.0f} MB; load {load_before[0]:.1f}->"
        f"{result['loadavg_1_5_15_after'][0]:.1f}; wrote {path}"
    )


if __name__ == "__main__":
    main()

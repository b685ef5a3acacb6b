"""Physics real-time factor of recorded clips on one core: today's tracker against a baseline commit, in one process.

    OMP_NUM_THREADS=1 python benchmarks/physics_speed.py                 # baseline 98402c0, 3 shared takes + generated
    python benchmarks/physics_speed.py --baseline HEAD~3 --seconds 4 --repeats 5 --no-generated

The baseline is the tracking code of ``--baseline`` (``git archive`` of its ``src/artimo`` into a temporary
folder, imported under the same name while today's modules are set aside, then set aside itself: both
implementations live in this one process). Every clip is built once (humanoid, reference: today's code);
then ``track`` of the baseline and of today alternate ``--repeats`` times with the recording's settings and
both contact corrections on (``MOCAP_TRACK`` for the shared Bandai takes, ``RECORD_TRACK`` for the
generated default script), timed by this process's CPU time (the machine's load inflates wall time, far
less CPU time); the best run of each counts. The real-time factor is simulated time over CPU time.
Each pair is also compared state by state (bit for bit, or the largest ``|qpos|`` difference) and by its clip
metrics, next to the noise: the baseline once more with the first frame's root 1 um higher (how far a
rounding-size change moves the metrics); today's tracking runs once more without the two corrections (what
they still cost). Writes
``benchmarks/results/physics_speed.json``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import dataclasses
import importlib
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path
from types import ModuleType

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine_info, write_result

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "bandai-namco-2" / "data"
TAKES = ("dataset-2_walk_active_001", "dataset-2_run_active_001", "dataset-2_walk_normal_002")
BASELINE = "98402c0"  # the tracker before the per-step work was trimmed (docs/tuning.md#physics-speed)


def _ours() -> list[str]:
    return [k for k in sys.modules if k == "artimo" or k.startswith("artimo.")]


def load_baseline(rev: str, into: Path) -> tuple[ModuleType, ModuleType]:
    """The baseline's ``tracker`` and ``presets`` modules, imported from ``rev``'s ``src`` under ``into``;
    today's ``artimo`` modules are back in ``sys.modules`` afterwards."""
    blob = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src/artimo"], check=True,
                          capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(blob)) as tar:
        tar.extractall(into, filter="data")
    saved = {k: sys.modules.pop(k) for k in _ours()}
    sys.path.insert(0, str(into / "src"))
    try:
        tracker = importlib.import_module("artimo.sim.tracking.tracker")
        presets = importlib.import_module("artimo.sim.tracking.presets")
        assert str(into) in str(tracker.__file__), tracker.__file__
    finally:
        sys.path.remove(str(into / "src"))
        for k in _ours():
            del sys.modules[k]
        sys.modules.update(saved)
    return tracker, presets


#: the clip metrics compared between the baseline and today (and the baseline nudged: the noise)
METRICS = ("mpjpe_global_mm", "mpjpe_local_mm", "sole_corner_skating_simulation_mm", "penetration_mean_mm",
           "floating_mean_mm", "assist_force_mean_bw", "assist_force_p95_bw", "assist_torque_mean_nm",
           "jitter_jerk_rad_s3", "actuator_saturation_share", "fall")


def clips(seconds: float, generated: bool) -> list[tuple]:
    """``(name, humanoid, reference, preset name, metrics function)`` for the shared takes and the generated
    default script; the function gives a track result's clip metrics (:data:`METRICS`)."""
    from artimo.motion import read_bvh
    from artimo.sim.humanoid.reference import build_reference
    from artimo.sim.recording.recorder import GENERATED_RECORD, RecordConfig, _build_body, _profile, prepare_motion

    out = []
    jobs = []
    for take in TAKES:
        path = DATA / f"{take}.bvh"
        if not path.is_file():
            print(f"skipping {take}: {path} not found", flush=True)
            continue
        m = read_bvh(path)
        jobs.append((take, m.slice(0, round(seconds * m.fps) + 1), RecordConfig(video=False), "MOCAP_TRACK"))
    if generated:
        from artimo.control.script import default_control_script, load_control_script
        from artimo.sim.recording.generated import generated_reference

        motion, _ = generated_reference(load_control_script(default_control_script()).cut(seconds))
        jobs.append(("generated_default_script", motion, GENERATED_RECORD, "RECORD_TRACK"))
    from artimo.sim.recording.clip_metrics import clip_metrics
    from artimo.sim.recording.recorder import clip_series

    for name, motion, cfg, preset in jobs:
        motion, _ = prepare_motion(motion, cfg.fps)
        profile = _profile(motion, cfg.profile)
        humanoid = _build_body(motion, cfg, profile)
        ref = build_reference(humanoid, motion, cfg.reference)

        def metrics(result, motion=motion, humanoid=humanoid, ref=ref, profile=profile, cfg=cfg) -> dict:
            m = clip_metrics(clip_series(motion, humanoid, ref, result, profile, cfg), cfg.metrics)
            return {k: m[k] for k in METRICS}

        out.append((name, humanoid, ref, preset, metrics))
    return out


def nudged(ref, metres: float):
    """``ref`` with its first frame's root 1 um higher (``metres``): the same clip, started a rounding
    error apart, whose metrics say how far the tracking's own noise moves them."""
    qpos = ref.qpos.copy()
    qpos[0, 2] += metres
    return dataclasses.replace(ref, qpos=qpos)


def differences(a: dict, b: dict) -> dict:
    """``|b - a|`` per metric (booleans: whether they differ)."""
    return {k: (a[k] != b[k]) if isinstance(a[k], bool) else abs(float(b[k]) - float(a[k])) for k in a}


def timed(track, humanoid, ref, config) -> tuple[float, object]:
    t0 = time.process_time()
    result = track(humanoid, ref, config)
    return time.process_time() - t0, result


def measure(name: str, humanoid, ref, preset: str, metrics, tracks: tuple, presets: tuple, repeats: int) -> dict:
    """One clip's row: the baseline's and today's ``track`` (``tracks``, with their ``presets`` modules)
    alternately ``repeats`` times, today's without the corrections, the baseline nudged (the noise)."""
    old_track, new_track = tracks
    old_cfg, new_cfg = (getattr(p, preset) for p in presets)
    times: dict[str, list[float]] = {"baseline": [], "today": []}
    results = {}
    for _ in range(repeats):  # alternate, so that the machine's load hits both alike
        for key, track, cfg in (("baseline", old_track, old_cfg), ("today", new_track, new_cfg)):
            t, results[key] = timed(track, humanoid, ref, cfg)
            times[key].append(t)
    bare = dataclasses.replace(new_cfg, contact_velocity_product=False, solver_damping=False)
    t_bare = min(timed(new_track, humanoid, ref, bare)[0] for _ in range(max(1, repeats // 2)))
    noise = old_track(humanoid, nudged(ref, 1e-6), old_cfg)
    m_old, m_new, m_noise = (metrics(r) for r in (results["baseline"], results["today"], noise))
    sim, steps = results["today"].sim_time, results["today"].physics_steps
    a, b = results["baseline"].qpos, results["today"].qpos
    return {
        "clip": name,
        "tracking": preset,
        "sim_time_s": sim,
        "physics_steps": steps,
        "cpu_s": {k: sorted(v) for k, v in times.items()},
        "real_time_factor_baseline": sim / min(times["baseline"]),
        "real_time_factor": sim / min(times["today"]),
        "speedup": min(times["baseline"]) / min(times["today"]),
        "us_per_step": 1e6 * min(times["today"]) / steps,
        "us_per_step_baseline": 1e6 * min(times["baseline"]) / steps,
        "real_time_factor_without_corrections": sim / t_bare,
        "bit_for_bit": bool(np.array_equal(a, b)),
        "max_abs_qpos_difference": float(np.abs(a - b).max()),
        "metrics_baseline": m_old,
        "metrics": m_new,
        "metrics_difference": differences(m_old, m_new),
        "metrics_noise": differences(m_old, m_noise),
        "max_abs_qpos_difference_noise": float(np.abs(a - noise.qpos).max()),
        "loadavg_1min": os.getloadavg()[0],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default=BASELINE, help="the commit whose tracker is the baseline")
    ap.add_argument("--seconds", type=float, default=6.0, help="seconds of each clip")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of each implementation per clip")
    ap.add_argument("--no-generated", action="store_true", help="skip the generated clip (it needs torch)")
    args = ap.parse_args()

    from artimo.sim.tracking import presets, tracker

    info = machine_info(threads=1, packages=("numpy", "scipy", "mujoco"))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        old_tracker, old_presets = load_baseline(args.baseline, Path(tmp))
        for name, humanoid, ref, preset, metrics in clips(args.seconds, not args.no_generated):
            row = measure(name, humanoid, ref, preset, metrics, (old_tracker.track, tracker.track),
                          (old_presets, presets), args.repeats)
            rows.append(row)
            print(f"{name}: {row['real_time_factor_baseline']:.1f}x -> {row['real_time_factor']:.1f}x real time "
                  f"({row['speedup']:.2f}x; {row['us_per_step']:.0f} us/step; without the corrections "
                  f"{row['real_time_factor_without_corrections']:.1f}x), bit for bit: {row['bit_for_bit']} "
                  f"(max |dq| {row['max_abs_qpos_difference']:.1e}, noise {row['max_abs_qpos_difference_noise']:.1e}), "
                  f"load {row['loadavg_1min']:.1f}", flush=True)
    rtf = np.array([r["real_time_factor"] for r in rows])
    # within noise: no farther from the baseline than the nudged baseline (or below 1e-9 where that is 0)
    within = all(r["metrics_difference"][k] <= max(r["metrics_noise"][k], 1e-9) for r in rows for k in METRICS)
    result = {
        "machine": info,
        "baseline": args.baseline,
        "seconds": args.seconds,
        "repeats": args.repeats,
        "clips": rows,
        "summary": {
            "real_time_factor_min": float(rtf.min()),
            "real_time_factor_median": float(np.median(rtf)),
            "real_time_factor_baseline_median": float(np.median([r["real_time_factor_baseline"] for r in rows])),
            "speedup_median": float(np.median([r["speedup"] for r in rows])),
            "all_bit_for_bit": all(r["bit_for_bit"] for r in rows),
            "metrics_within_noise": within,
            "goal_real_time_factor_at_least_10": bool(rtf.min() >= 10.0),
            "loadavg_1min_at_end": os.getloadavg()[0],
        },
        "notes": "One core (OMP_NUM_THREADS=1), CPU time of this process, best of the repeats; the baseline's "
                 "tracker and today's run alternately in this process on the same humanoid and reference, each "
                 "with its own preset (both contact corrections on). The machine is shared: the load average "
                 "inflates both alike, so the speedup is steadier than the factors.",
    }
    print(write_result("physics_speed", result))


if __name__ == "__main__":
    main()

"""Physics real-time factor of recorded clips on one core: today's tracker against a baseline commit, in one process.

    OMP_NUM_THREADS=1 python benchmarks/physics_speed.py                 # baseline 2c7244d, 3 shared takes + generated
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
they still cost). Then where a step goes: today's tracking once more with each stage in a CPU timer
(:func:`stage_costs`), and MuJoCo's own floor, a plain ``mj_step`` from every state that run stepped
(:func:`mujoco_floor`); ``summary.why`` puts them together. Writes ``benchmarks/results/physics_speed.json``
(``--name`` for another name, e.g. a run against another baseline).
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
BASELINE = "2c7244d"  # the tracker before the third pass (docs/tuning.md#physics-speed; the first two: 98402c0)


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


#: the stages of a physics step that :func:`stage_costs` times: (label, module, attribute); nested stages
#: are timed inside their parents and reported exclusive of them
STAGES = (
    ("mujoco_mj_step1_mj_step2", "mujoco", "mj_step1"),
    ("mujoco_mj_step1_mj_step2", "mujoco", "mj_step2"),
    ("velocity_product", "artimo.sim.tracking.contact_drift", "VelocityProduct.__call__"),
    ("solver_damping_force", "artimo.sim.tracking.solver_damping", "SolverDamping.force"),
    ("physics_step_rest", "artimo.sim.tracking.physics_step", "PhysicsStep.__call__"),
    ("corner_force_nnls", "artimo.sim.tracking.corner_forces", "_solve_nnls"),
    ("corner_force_solve_rest", "artimo.sim.tracking.corner_forces", "ContactForces.solve_demand"),
    ("root_demand", "artimo.sim.tracking.corner_forces", "ContactForces.root_demand"),
    ("root_through_floor_rest", "artimo.sim.tracking.contact_forces", "RootThroughFloor.control_at"),
    ("control_update_rest", "artimo.sim.tracking.control_law", "ControlLaw.update"),
    ("frame_log", "artimo.sim.tracking.frame_log", "FrameLog.record"),
)


def _timed(f, label: str, acc: dict, calls: dict, stack: list):
    """``f`` with its CPU time added to ``acc[label]`` less that of the timed calls it makes (``stack``
    carries those up), and its calls counted."""
    clock = time.thread_time

    def timed_call(*args):
        stack.append(0.0)
        t0 = clock()
        try:
            return f(*args)
        finally:
            dt = clock() - t0
            inner = stack.pop()
            acc[label] = acc.get(label, 0.0) + dt - inner
            calls[label] = calls.get(label, 0) + 1
            if stack:
                stack[-1] += dt + acc["_overhead"]
    return timed_call


def _overhead(acc: dict, n: int = 20000) -> float:
    """CPU seconds that one :func:`_timed` call adds to the call it wraps, seen from outside."""
    def nop() -> None:
        return None

    wrapped = _timed(nop, "_nop", dict(acc), {}, [])
    clock = time.thread_time
    spent = []
    for f in (nop, wrapped):
        best = float("inf")
        for _ in range(3):
            t0 = clock()
            for _ in range(n):
                f()
            best = min(best, clock() - t0)
        spent.append(best)
    return max(0.0, (spent[1] - spent[0]) / n)


def stage_costs(track, humanoid, ref, config) -> dict:
    """CPU microseconds per physics step of each :data:`STAGES` stage in one run of today's ``track``
    (each wrapped in a CPU timer for the run; a stage's time excludes the timed stages it calls), the rest
    of the loop, and the total; the timers' own overhead is taken out of every number."""
    import importlib

    acc: dict[str, float] = {"_overhead": 0.0}
    acc["_overhead"] = _overhead(acc)
    calls: dict[str, int] = {}
    stack: list[float] = []
    originals = []
    for label, module, attr in STAGES:
        owner = importlib.import_module(module)
        *path, leaf = attr.split(".")
        for part in path:
            owner = getattr(owner, part)
        f = getattr(owner, leaf)
        originals.append((owner, leaf, f))
        setattr(owner, leaf, _timed(f, label, acc, calls, stack))
    try:
        t0 = time.process_time()
        result = track(humanoid, ref, config)
        total = time.process_time() - t0
    finally:
        for owner, leaf, f in originals:
            setattr(owner, leaf, f)
    steps = result.physics_steps
    overhead = acc.pop("_overhead")
    out = {k: 1e6 * v / steps for k, v in acc.items()}
    total_clean = 1e6 * (total - sum(calls.values()) * overhead) / steps
    out["loop_rest"] = total_clean - sum(out.values())
    out["total"] = total_clean
    return {"us_per_step": out, "calls_per_step": {k: v / steps for k, v in calls.items()},
            "timer_overhead_us": 1e6 * overhead}


def mujoco_floor(track, humanoid, ref, config, physics_step_cls) -> float:
    """CPU microseconds of one plain :func:`mujoco.mj_step` of the simulated model from every state that
    today's ``track`` stepped (its contacts, controls and applied forces, solver warm start), each
    state's fastest of 3 passes: MuJoCo's own cost of the clip, without the corrections or any Python
    around it."""
    import mujoco

    states: list[np.ndarray] = []
    models: list = []
    original = physics_step_cls.__call__
    spec = mujoco.mjtState.mjSTATE_INTEGRATION

    def recording(self, data):
        if not models:
            models.append(self.model)
        s = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, data, s, spec)
        states.append(s)
        return original(self, data)

    physics_step_cls.__call__ = recording
    try:
        track(humanoid, ref, config)
    finally:
        physics_step_cls.__call__ = original
    model = models[0]
    data = mujoco.MjData(model)
    clock = time.thread_time
    best = np.full(len(states), np.inf)  # each state's fastest step over the passes: the machine's
    for _ in range(3):  # interruptions fall out
        for k, s in enumerate(states):
            mujoco.mj_setState(model, data, s, spec)
            t0 = clock()
            mujoco.mj_step(model, data)
            best[k] = min(best[k], clock() - t0)
    t0 = clock()
    for _ in states:
        clock()
    return 1e6 * (float(best.sum()) - (clock() - t0)) / len(states)


def measure(name: str, humanoid, ref, preset: str, metrics, tracks: tuple, presets: tuple, repeats: int,
            physics_step_cls=None) -> dict:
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
    stages = stage_costs(new_track, humanoid, ref, new_cfg)
    floor = mujoco_floor(new_track, humanoid, ref, new_cfg, physics_step_cls) if physics_step_cls else None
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
        "stage_us_per_step": stages,
        "mujoco_mj_step_floor_us_per_step": floor,
        "real_time_factor_mujoco_floor": None if floor is None else sim / (1e-6 * floor * steps),
        "bit_for_bit": bool(np.array_equal(a, b)),
        "max_abs_qpos_difference": float(np.abs(a - b).max()),
        "metrics_baseline": m_old,
        "metrics": m_new,
        "metrics_difference": differences(m_old, m_new),
        "metrics_noise": differences(m_old, m_noise),
        "max_abs_qpos_difference_noise": float(np.abs(a - noise.qpos).max()),
        "loadavg_1min": os.getloadavg()[0],
    }


def why(rows: list[dict]) -> dict:
    """How close the goal is and where a step's time goes, median over the clips: each stage's share of
    the timed run applied to the untimed CPU time per step, and MuJoCo's own plain step."""
    shares: dict[str, list[float]] = {}
    for r in rows:
        st = dict(r["stage_us_per_step"]["us_per_step"])
        total = st.pop("total")
        for k, v in st.items():
            shares.setdefault(k, []).append(v / total * r["us_per_step"])
    stage = {k: float(np.median(v)) for k, v in sorted(shares.items(), key=lambda kv: -np.median(kv[1]))}
    floor = [r["mujoco_mj_step_floor_us_per_step"] for r in rows if r["mujoco_mj_step_floor_us_per_step"]]
    steps_per_s = 1.0 / (rows[0]["sim_time_s"] / rows[0]["physics_steps"])
    return {
        "us_per_step_median": float(np.median([r["us_per_step"] for r in rows])),
        "us_per_step_for_10x": 1e6 / (10.0 * steps_per_s),
        "stage_us_per_step_median": stage,
        "mujoco_plain_step_us_median": float(np.median(floor)) if floor else None,
        "real_time_factor_mujoco_alone_median": float(np.median([r["real_time_factor_mujoco_floor"] for r in rows
                                                                if r["real_time_factor_mujoco_floor"]])),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default=BASELINE, help="the commit whose tracker is the baseline")
    ap.add_argument("--seconds", type=float, default=6.0, help="seconds of each clip")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of each implementation per clip")
    ap.add_argument("--no-generated", action="store_true", help="skip the generated clip (it needs torch)")
    ap.add_argument("--name", default="physics_speed", help="the result's name in benchmarks/results/")
    args = ap.parse_args()

    from artimo.sim.tracking import presets, tracker
    from artimo.sim.tracking.physics_step import PhysicsStep

    info = machine_info(threads=1, packages=("numpy", "scipy", "mujoco"))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        old_tracker, old_presets = load_baseline(args.baseline, Path(tmp))
        for name, humanoid, ref, preset, metrics in clips(args.seconds, not args.no_generated):
            row = measure(name, humanoid, ref, preset, metrics, (old_tracker.track, tracker.track),
                          (old_presets, presets), args.repeats, PhysicsStep)
            rows.append(row)
            print(f"{name}: {row['real_time_factor_baseline']:.1f}x -> {row['real_time_factor']:.1f}x real time "
                  f"({row['speedup']:.2f}x; {row['us_per_step']:.0f} us/step; without the corrections "
                  f"{row['real_time_factor_without_corrections']:.1f}x), bit for bit: {row['bit_for_bit']} "
                  f"(max |dq| {row['max_abs_qpos_difference']:.1e}, noise {row['max_abs_qpos_difference_noise']:.1e}), "
                  f"load {row['loadavg_1min']:.1f}", flush=True)
            st = row["stage_us_per_step"]["us_per_step"]
            print("  us/step: " + ", ".join(f"{k} {v:.1f}" for k, v in st.items())
                  + f"; plain mj_step {row['mujoco_mj_step_floor_us_per_step']:.1f}", flush=True)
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
            "why": why(rows),
        },
        "notes": "One core (OMP_NUM_THREADS=1), CPU time of this process, best of the repeats; the baseline's "
                 "tracker and today's run alternately in this process on the same humanoid and reference, each "
                 "with its own preset (both contact corrections on). The machine is shared: the load average "
                 "inflates both alike, so the speedup is steadier than the factors. stage_us_per_step: one "
                 "more run of today's tracker with each stage (STAGES) in a CPU timer, exclusive of the timed "
                 "stages it calls, the timers' overhead taken out (the timers still slow the run: its total is "
                 "above us_per_step; read the shares). mujoco_mj_step_floor_us_per_step: a plain mj_step of the "
                 "simulated model from every state today's run stepped (MuJoCo's own cost of the clip's "
                 "contacts). docs/tuning.md#physics-speed.",
    }
    print(write_result(args.name, result))


if __name__ == "__main__":
    main()

"""Transitions like the capture (issue 22 item 4): pops in starts, stops and gait changes, response
time, heading lag in turns and standing sway, generated against the Bandai takes.

Generated clips come from the shipped model through ``artimo generate``'s own path: control scripts
written to JSON, read by :func:`~artimo.control.script.load_control_script` and run by
:func:`~artimo.policy.runtime.generate.run_script` on the controller of
:func:`~artimo.policy.runtime.generate.load_controller` (onnxruntime, one thread). Each controller
setting of ``CASES`` (today's defaults as the baseline in the same run, the new defaults, and the
variants tried) is measured on the same scripts; the measures are
:mod:`artimo.policy.evaluation.transitions` (units and definitions there), on the same joints
for the capture:

- **jerk**: the per-frame mean joint jerk; the real 99th percentile per content (walk with the turning
  walks, run; and the takes' first and last second, where they start and end, slowest), and the
  generated maximum from 0.2 s before to 1.5 s after each transition: stand -> walk, stand -> run,
  walk -> stand, run -> stand, walk -> run, run -> walk, in four styles, each at three moments of the
  gait (the command at 3.0, 3.2 and 3.4 s); a transition's limit is the real p99 of its faster gait;
- **t90**: time from a walk command (standing, 1 s in) to 90 % of the style's walk speed, hips speed
  smoothed over 0.5 s; also with the oracle network (``tests/policy/_controller_oracle.py``, which
  follows its input trajectory: the blend curves alone);
- **heading lag**: a walk whose heading turns 180 degrees over 4 s (45 deg/s) left and right; the mean
  lag of the facing (hips and shoulders) and of the travel direction from 1 s into the turn to its end;
- **sway**: 5 s of standing, from 1 s after the start and from 1.5 s after a walk stops; the capture
  has no standing (every take starts and ends moving), so its slowest second (the start of the walk
  takes with the lowest speed) is the nearest real reference and is reported as such.

Usage: ``python benchmarks/transitions.py [--data ../shared/data/bandai-namco-2] [--cases a,b]``.
Writes ``benchmarks/results/transitions.json`` and ``transitions.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "policy"))

import torch  # noqa: E402

from _common import RESULTS, machine_info, write_result  # noqa: E402
from artimo.control.script import load_control_script  # noqa: E402
from artimo.motion import read_bvh  # noqa: E402
from artimo.policy.evaluation.transitions import (  # noqa: E402
    facing_yaw,
    heading_lag_deg,
    horizontal_speed,
    joint_jerk,
    sway,
    time_below,
    time_to_fraction,
    travel_yaw,
)
from artimo.policy.runtime.command_ramp import CommandRamp  # noqa: E402
from artimo.policy.runtime.controller import BlendCurve, Controller, ControllerConfig  # noqa: E402
from artimo.policy.runtime.generate import GenerateConfig, load_controller, run_script  # noqa: E402

FPS = 30.0
STYLES = ("normal", "elderly", "active", "exhausted")
MOMENTS = (3.0, 3.2, 3.4)
TRANSITIONS = {  # name: (gait before, gait after); None stands
    "stand_to_walk": (None, "walk"), "stand_to_run": (None, "run"), "walk_to_stand": ("walk", None),
    "run_to_stand": ("run", None), "walk_to_run": ("walk", "run"), "run_to_walk": ("run", "walk"),
}
OLD = ControllerConfig(position=BlendCurve(0.5), direction=BlendCurve(0.6), velocity=BlendCurve(0.7),
                       actions=BlendCurve(0.7), command_ramp=CommandRamp())
NEW = ControllerConfig()
_START = {"position": BlendCurve(0.5, 0.5), "direction": BlendCurve(0.6, 0.5), "velocity": BlendCurve(0.7, 0.5),
          "actions": BlendCurve(0.7, 0.5)}
_FULL = {"position": BlendCurve(0.5, 1.0), "direction": BlendCurve(0.6, 1.0), "velocity": BlendCurve(0.7, 1.0),
         "actions": BlendCurve(0.7, 1.0)}
_LMP = {"position": BlendCurve(0.5), "direction": BlendCurve(0.6), "velocity": BlendCurve(0.7),
        "actions": BlendCurve(0.7)}
#: the settings measured: the defaults before (the baseline) and now, then the variants tried
CASES: dict[str, ControllerConfig] = {
    "before": OLD,
    "after": NEW,
    "ramp_only": dataclasses.replace(NEW, **_LMP),
    "curves_only": dataclasses.replace(NEW, command_ramp=CommandRamp()),
    "after_ramp_decel_3_only": dataclasses.replace(NEW, command_ramp=CommandRamp(decel_m_s2=3.0)),
    "after_ramp_no_settle": dataclasses.replace(NEW, command_ramp=CommandRamp(4.0, 3.0)),
    "after_ramp_settle_1": dataclasses.replace(NEW, command_ramp=CommandRamp(4.0, 3.0, 1.0, 0.7)),
    "after_ramp_decel_2_no_settle": dataclasses.replace(NEW, command_ramp=CommandRamp(4.0, 2.0)),
    "all_curves_start_0.5_ramp": dataclasses.replace(NEW, **_START),
    "all_curves_start_1_ramp": dataclasses.replace(NEW, **_FULL),
    "all_curves_start_1_ramp_actions_lmp": dataclasses.replace(NEW, **{**_FULL, "actions": BlendCurve(0.7)}),
    "all_curves_start_1_ramp_engage_1s": dataclasses.replace(NEW, standing_engage_s=1.0, **_FULL),
}


def _segment(gait: str | None, duration: float, style: str, **extra) -> dict:
    seg: dict = {"duration": duration, "styles": {style: 1.0}, **extra}
    if gait is not None:
        seg["stick"] = [0, 1]
        seg["run"] = gait == "run"
    return seg


def scripts() -> dict[str, dict]:
    """Every control script measured (name -> JSON), as a user would write them."""
    out: dict[str, dict] = {}
    for name, (a, b) in TRANSITIONS.items():
        for style in STYLES:
            for t in MOMENTS:
                segs = ([_segment(None, 1.0, style), _segment(a, t - 1.0, style)] if a else [_segment(None, t, style)])
                segs.append(_segment(b, 2.5, style))
                out[f"{name}/{style}/{t}"] = {"description": f"{name} at {t} s, {style}", "style_blend_s": 0.0,
                                              "segments": segs}
    for style in STYLES:
        out[f"walk_step/{style}"] = {"style_blend_s": 0.0, "segments": [_segment(None, 1.0, style),
                                                                      _segment("walk", 4.0, style)]}
    for sign in (1, -1):
        out[f"turn/{sign:+d}"] = {"segments": [_segment("walk", 2.0, "normal"),
                                               _segment("walk", 4.0, "normal", turn_deg=180 * sign),
                                               _segment("walk", 1.0, "normal")]}
    out["stand"] = {"segments": [_segment(None, 6.0, "normal")]}
    out["walk_stop_stand"] = {"segments": [_segment(None, 1.0, "normal"), _segment("walk", 3.0, "normal"),
                                           _segment(None, 6.5, "normal")]}
    return out


def _joints(names) -> dict[str, int]:
    idx = list(names).index
    return {k: idx(v) for k, v in (("hips", "Hips"), ("lh", "UpperLeg_L"), ("rh", "UpperLeg_R"),
                                    ("ls", "UpperArm_L"), ("rs", "UpperArm_R"))}


def real_reference(data: Path) -> dict:
    """Per-frame jerk percentiles per content, and the slowest real starts' sway, over every take."""
    jerks: dict[str, list[np.ndarray]] = {"walk": [], "run": [], "start_stop_walk": [], "start_stop_run": []}
    slow: list[tuple[float, dict]] = []
    files = sorted((data / "data").glob("*.bvh"))
    takes_max: list[float] = []
    for f in files:
        m = read_bvh(f)
        p = m.positions()[:, 1:]  # the state joints (no joint_Root), as the controller's
        j = joint_jerk(p, m.fps)
        gait = "run" if "_run_" in f.name else "walk"
        jerks[gait].append(j)
        n = int(m.fps)
        jerks[f"start_stop_{gait}"] += [j[:n], j[-n:]]
        takes_max.append(float(j.max()))
        if gait == "walk":
            ji = _joints(m.skeleton.names[1:])
            speed = horizontal_speed(p[:, ji["hips"]], m.fps)
            s = sway(p[:n], m.fps, ji["hips"])
            slow.append((float(speed[:n].mean()), {"take": f.stem, "speed_m_s": float(speed[:n].mean()),
                                                     **dataclasses.asdict(s)}))
    slow.sort(key=lambda t: t[0])
    out: dict = {"takes": len(files), "largest_take_max_m_s3": max(takes_max)}
    for k, v in jerks.items():
        a = np.concatenate(v)
        out[f"{k}_jerk"] = {"frames": int(a.size), "p50": float(np.percentile(a, 50)),
                            "p99": float(np.percentile(a, 99)), "max": float(a.max()), "mean": float(a.mean())}
    out["slowest_starts"] = [d for _, d in slow[:5]]
    return out


def _clip(controller: Controller, path: Path):
    script = load_control_script(path)
    controller.reset()
    ro = run_script(controller, script)
    heads = [c.heading for c in script.controls(controller.fps)]
    return ro.array("positions"), np.array([heads[0], *heads])


def measure(controller: Controller, files: dict[str, Path], real: dict, oracle: Controller | None) -> dict:
    """Every measure of one controller setting."""
    fps, ji = controller.fps, _joints(controller.layout.joints)
    speeds = {s: w for s, w, _ in controller.config.control.style_speeds} or {}
    out: dict = {"transitions": {}, "walk_step": {}, "turn": {}}
    for name, (a, b) in TRANSITIONS.items():
        limit = real[f"{'run' if 'run' in (a, b) else 'walk'}_jerk"]["p99"]
        peaks, stops = [], []
        for style in STYLES:
            for t in MOMENTS:
                p, _ = _clip(controller, files[f"{name}/{style}/{t}"])
                j = joint_jerk(p, fps)
                f0 = int(round(t * fps))
                peaks.append(float(j[f0 - 6 : f0 + 45].max()))
                if b is None:  # a stop: time to 0.1 m/s of hips speed
                    stops.append(time_below(horizontal_speed(p[:, ji["hips"]], fps), fps, f0, 0.1))
        extra = {"stop_time_s_median": float(np.median(stops)), "stop_time_s_max": float(max(stops))} if stops else {}
        out["transitions"][name] = {**extra, "max_m_s3": max(peaks), "median_of_peaks_m_s3": float(np.median(peaks)),
                                    "limit_real_p99_m_s3": limit,
                                    "clips_over_limit": int(sum(v > limit for v in peaks)), "clips": len(peaks)}
    for style in STYLES:
        p, _ = _clip(controller, files[f"walk_step/{style}"])
        sp = horizontal_speed(p[:, ji["hips"]], fps)
        target = speeds.get(style, controller.config.control.walk_speed)
        steady = joint_jerk(p[int(3 * fps):], fps).mean()
        out["walk_step"][style] = {"command_m_s": target, "t90_s": time_to_fraction(sp, fps, int(fps), target),
                                   "steady_speed_m_s": float(sp[-int(fps):].mean()),
                                   "walk_mean_jerk_m_s3": float(steady)}
    if oracle is not None:
        ro = oracle.run(load_control_script(files["walk_step/normal"]).controls(fps))
        p = ro.array("positions")
        sp = horizontal_speed(p[:, ji["hips"]], fps)
        out["walk_step_oracle"] = {"t90_s": time_to_fraction(sp, fps, int(fps), oracle.config.control.walk_speed)}
    for sign in (1, -1):
        p, heads = _clip(controller, files[f"turn/{sign:+d}"])
        win = slice(int(3 * fps), int(6 * fps))
        face = heading_lag_deg(heads, facing_yaw(p, ji["lh"], ji["rh"], ji["ls"], ji["rs"]), sign)[win]
        trav = heading_lag_deg(heads, travel_yaw(p[:, ji["hips"]], fps), sign)[win]
        out["turn"][f"{sign:+d}"] = {"facing_lag_deg": float(face.mean()), "travel_lag_deg": float(trav.mean())}
    p, _ = _clip(controller, files["stand"])
    out["sway_start"] = dataclasses.asdict(sway(p[int(fps) : int(6 * fps) + 1], fps, ji["hips"]))
    p, _ = _clip(controller, files["walk_stop_stand"])
    out["sway_after_stop"] = dataclasses.asdict(sway(p[int(5.5 * fps) : int(10.5 * fps) + 1], fps, ji["hips"]))
    tr = out["transitions"]
    out["summary"] = {
        "worst_transition_over_limit": max(v["max_m_s3"] / v["limit_real_p99_m_s3"] for v in tr.values()),
        "clips_over_limit": sum(v["clips_over_limit"] for v in tr.values()),
        "t90_walk_s_max": max(v["t90_s"] for v in out["walk_step"].values()),
        "facing_lag_deg_max": max(v["facing_lag_deg"] for v in out["turn"].values()),
        "travel_lag_deg_max": max(v["travel_lag_deg"] for v in out["turn"].values()),
    }
    return out


def traces(controller: Controller, files: dict[str, Path]) -> dict:
    """The figure's series: hips speed of the walk step (normal) and jerk across a run -> stand."""
    fps, hips = controller.fps, _joints(controller.layout.joints)["hips"]
    p, _ = _clip(controller, files["walk_step/normal"])
    q, _ = _clip(controller, files["run_to_stand/normal/3.0"])
    return {"speed": horizontal_speed(p[:, hips], fps), "jerk": joint_jerk(q, fps)}


def figure(series: dict[str, dict], oracle_speed: np.ndarray, real: dict, command: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    for name, s in series.items():
        a.plot((np.arange(len(s["speed"])) - FPS) / FPS, s["speed"], label=name)
        b.plot((np.arange(len(s["jerk"])) + 1.5 - 3 * FPS) / FPS, s["jerk"], label=name)
    a.plot((np.arange(len(oracle_speed)) - FPS) / FPS, oracle_speed, "k:", label="oracle network")
    a.axhline(0.9 * command, color="grey", lw=0.8, ls="--", label="90 % of the command")
    a.set(xlabel="s after the walk command", ylabel="hips speed, 0.5 s mean (m/s)", title="stand -> walk (normal)")
    b.axhline(real["run_jerk"]["p99"], color="grey", lw=0.8, ls="--", label="real run p99")
    b.set(xlabel="s after the stop command", ylabel="mean joint jerk (m/s³)", title="run -> stand (normal)",
          xlim=(-1, 2))
    a.legend(fontsize=8)
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "bandai-namco-2"))
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated names of CASES")
    ap.add_argument("--name", default="transitions")
    args = ap.parse_args()
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    result: dict = {"machine": machine_info(1, ("numpy", "torch", "onnxruntime")), "load_avg_start": os.getloadavg()}
    real = real_reference(Path(args.data))
    result["real"] = real
    base = load_controller(GenerateConfig())
    from _controller_oracle import identity_norm, oracle_network

    def make(cfg: ControllerConfig, net: Callable | None = None) -> Controller:
        if net is None:
            return Controller(base.network, base.layout, base.norm, base.character, cfg)
        return Controller(net, base.layout, identity_norm(base.layout), base.character, cfg)

    with tempfile.TemporaryDirectory(prefix="artimo-transitions-") as tmp:
        files = {}
        for name, data in scripts().items():
            files[name] = Path(tmp) / (name.replace("/", "_") + ".control.json")
            files[name].write_text(json.dumps(data))
        result["scripts"] = scripts()
        result["cases"] = {}
        series = {}
        for name in args.cases.split(","):
            cfg = CASES[name]
            ctl = make(cfg)
            oracle = make(cfg, oracle_network(base.layout))
            result["cases"][name] = {"config": repr(cfg), **measure(ctl, files, real, oracle)}
            print(name, json.dumps(result["cases"][name]["summary"]), flush=True)
            if name in ("before", "after"):
                series[name] = traces(ctl, files)
        if "before" in series and "after" in series:
            ob = make(CASES["after"], oracle_network(base.layout))
            p = ob.run(load_control_script(files["walk_step/normal"]).controls(FPS)).array("positions")
            figure(series, horizontal_speed(p[:, 0], FPS), real, base.config.control.walk_speed,
                   RESULTS / f"{args.name}.png")
    if "before" in result["cases"] and "after" in result["cases"]:
        b, a = result["cases"]["before"]["summary"], result["cases"]["after"]["summary"]
        result["ratio_after_to_before"] = {k: a[k] / b[k] if b[k] else None for k in a}
    result["load_avg_end"] = os.getloadavg()
    result["wall_s"] = time.perf_counter() - t0
    print(write_result(args.name, result))


if __name__ == "__main__":
    main()

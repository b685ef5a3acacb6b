"""The live loop on six 60 s play-throughs a player would produce (issue 20's goals), headless.

Each script in ``benchmarks/play_throughs/`` is run through ``artimo play --headless``'s session
(:func:`artimo.sim.live.session.run_session`: the live loop itself, falls and resets included) for
each case: the skeleton humanoid driven by the shipped generator and by mocap playback (a real walk
from ``../shared``), and the OP3 driven by the generator (every script) and by playback. Per run, from
the files the session writes (``telemetry.jsonl``, ``metrics.json``, ``states.npz``, the two BVH files):

- falls (the live loop's own test: root low or tipped over), diverged frames, resets;
- the root assist: mean in body weights, share of frames at the cap;
- skating of the feet by the file measure of ``reference.bvh`` and ``filtered.bvh`` (recomputed from the
  files) and the sole-corner diagnostic of ``metrics.json``;
- the toes: the largest amount by which a simulated toe hinge is bent past the reference's, rad;
- the tracking lag: the shift (frames, then ms) that best aligns the measured root speed with the
  reference's (the latency the physics adds to the generator's response), and the added latency (the look-ahead
  plus that lag, ms);
- frame time p50/p95 (generator + retarget + physics, wall), one thread.

Goals (issue 20): humanoid 0 falls, 0 diverged frames, mean assist < 0.1 bw, < 5 % of frames at the
cap, skating at most half the reference's, no toe more than 0.5 rad past the reference, frame p95 under
33 ms; the OP3 does not fall on walking play-throughs.
Usage: ``python benchmarks/play_throughs.py [--seconds 60] [--cases humanoid_generator,...]``; writes
``benchmarks/results/play_throughs.json`` (``--name``). The OP3 cases run under ``LiveConfig.op3_speed``
(``--op3-max-speed``, ``--op3-turn-rate``, ``--op3-facing``, ``--op3-run``; ``--op3-max-speed none
--op3-turn-rate none --op3-facing --op3-run``: unlimited, as before the limit).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from _common import machine_info, write_result
from artimo.control.script import load_control_script
from artimo.motion import BANDAI, read_bvh
from artimo.sim.live.loop import ControllerSource, LiveConfig, LiveLoop, PlaybackSource
from artimo.sim.live.session import run_session
from artimo.sim.op3.speed_cap import Op3SpeedCap

SCRIPTS = ROOT / "benchmarks" / "play_throughs"
CASES = ("humanoid_generator", "humanoid_playback", "op3_generator", "op3_playback")
WALK = ROOT.parent / "shared" / "data" / "bandai-namco-2" / "data" / "dataset-2_walk_normal_001.bvh"


def _loop(case: str, lookahead: int, op3_speed: Op3SpeedCap) -> LiveLoop:
    from artimo.policy.runtime.generate import GenerateConfig, load_controller
    from artimo.sim.live.presets import LIVE_CONTROLLER

    robot = "op3" if case.startswith("op3") else "humanoid"
    if case.endswith("generator"):
        source = ControllerSource(load_controller(GenerateConfig(controller=LIVE_CONTROLLER)))
    else:
        if not WALK.exists():
            raise SystemExit(f"playback needs the shared data: {WALK} not found")
        source = PlaybackSource(read_bvh(WALK), BANDAI)
    return LiveLoop(source, LiveConfig(robot=robot, lookahead=lookahead, op3_speed=op3_speed))


def _lag_frames(ref_speed: np.ndarray, sim_speed: np.ndarray, max_lag: int = 15) -> int:
    """The shift of ``sim_speed`` behind ``ref_speed`` (frames, >= 0) with the least mean squared difference."""
    errs = [float(np.mean((sim_speed[k:] - ref_speed[: len(ref_speed) - k]) ** 2)) for k in range(max_lag + 1)]
    return int(np.argmin(errs))


def _file_skating(folder: Path, joints: tuple[str, ...]) -> dict:
    """The file measure (issue 21) recomputed from the two BVH files the session wrote."""
    from artimo.sim.recording.clip_metrics import file_skating

    out = file_skating(read_bvh(folder / "reference.bvh"), read_bvh(folder / "filtered.bvh"), joints)
    keys = ("skating_reference_mm", "skating_filtered_mm", "skating_ratio_filtered_over_reference",
            "skating_ankles_ratio", "skating_toes_ratio")
    return {k: None if out.get(k) is None else round(float(out[k]), 3) for k in keys}


def _measure(folder: Path, loop: LiveLoop) -> dict:
    rows = [json.loads(line) for line in (folder / "telemetry.jsonl").read_text().splitlines()]
    metrics = json.loads((folder / "metrics.json").read_text())
    live = metrics["live"]
    ref_v = np.array([np.hypot(*r["reference_velocity"][:2]) for r in rows])
    sim_v = np.array([np.hypot(*r["measured_velocity"][:2]) for r in rows])
    lag = _lag_frames(ref_v, sim_v)
    out = {
        "falls": live["falls"], "fall_times_s": live["fall_times_s"], "diverged_frames": live["diverged_frames"],
        "resets": len(live["resets"]), "assist_bw_mean": round(live["assist_bw_mean"], 4),
        "frame_ms": {k: round(v, 2) for k, v in live["frame_ms"].items()},
        "tracking_lag_frames": lag, "tracking_lag_ms": round(1e3 * lag / loop.source.fps, 1),
        "lookahead_frames": live["lookahead_frames"],
        # what the player feels: the look-ahead plus the physics' lag behind the tracked reference
        "added_latency_ms": round(1e3 * (live["lookahead_frames"] + lag) / loop.source.fps, 1),
    }
    if "assist_at_cap_share" in metrics:  # the skeleton humanoid's clip metrics
        states = np.load(folder / "states.npz")
        toe = loop.humanoid.toe_qpos
        d = states["qpos"][:, toe] - states["reference_qpos"][:, toe]
        past = np.abs(np.remainder(d + np.pi, 2 * np.pi) - np.pi)  # a hinge angle, not its turns
        out.update({
            "assist_at_cap_share": round(metrics["assist_at_cap_share"], 4),
            "mpjpe_global_mm": round(metrics["mpjpe_global_mm"], 1),
            "penetration_max_mm": round(metrics["penetration_max_mm"], 1),
            "sole_corner_skating_reference_mm": round(metrics["sole_corner_skating_reference_mm"], 3),
            "sole_corner_skating_simulation_mm": round(metrics["sole_corner_skating_simulation_mm"], 3),
            "toe_past_reference_max_rad": round(float(past.max()), 3),
            "toe_past_reference_0p5_share": round(float(np.mean(past.max(axis=1) > 0.5)), 4),
            "file_skating": _file_skating(folder, loop.source.profile.contact_joints),
        })
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=None, help="cut every script to this long (default: whole)")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--name", default="play_throughs")
    ap.add_argument("--lookahead", type=int, default=LiveConfig().lookahead,
                    help="frames the source runs ahead of the humanoid's body (default: LiveConfig's)")
    ap.add_argument("--op3-max-speed", default=str(Op3SpeedCap().max_speed),
                    help="the OP3's source speed cap, m/s of the human-scale command ('none': no cap)")
    ap.add_argument("--op3-turn-rate", default=str(Op3SpeedCap().max_turn_rate),
                    help="the OP3's source turn-rate limit, deg/s ('none': no limit)")
    ap.add_argument("--op3-facing", action="store_true", help="let the OP3's source keep a set facing (strafes)")
    ap.add_argument("--op3-run", action="store_true", help="let the OP3's source run (default: walk only)")
    ap.add_argument("--keep", type=Path, default=None, help="keep the session folders here (default: deleted)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    def number(text: str) -> float | None:
        return None if text.lower() == "none" else float(text)

    cap = Op3SpeedCap(number(args.op3_max_speed), args.op3_run, args.op3_facing, number(args.op3_turn_rate))
    scripts = sorted(SCRIPTS.glob("*.json"))
    result: dict = {"what": __doc__.split("\n")[0], "machine": machine_info(1, ("numpy", "torch", "mujoco")),
                    "scripts": [p.name for p in scripts], "seconds_cap": args.seconds, "lookahead": args.lookahead,
                    "op3_speed": dataclasses.asdict(cap), "runs": {}}
    t0 = time.perf_counter()
    for case in args.cases.split(","):
        result["runs"][case] = {}
        for path in scripts:
            script = load_control_script(path)
            if args.seconds:
                script = script.cut(args.seconds)
            loop = _loop(case, args.lookahead, cap)
            with tempfile.TemporaryDirectory() as tmp:
                folder = (args.keep / case / path.stem) if args.keep else Path(tmp) / "session"
                run_session(loop, script, folder)
                r = _measure(folder, loop)
            result["runs"][case][path.stem] = r
            print(f"{case} {path.stem}: falls {r['falls']}, diverged {r['diverged_frames']}, assist "
                  f"{r['assist_bw_mean']:.3f} bw, frame p95 {r['frame_ms'].get('p95')} ms", flush=True)
    result["wall_s"] = round(time.perf_counter() - t0, 1)
    result["loadavg_1min_at_end"] = os.getloadavg()[0]
    print(write_result(args.name, result))


if __name__ == "__main__":
    main()

"""Frame-time budget of the ``artimo play`` live loop: generator, retarget, physics, sync (goal: < 33 ms).

Stages of one 30 fps frame, each timed separately (wall clock, and this thread's CPU time, which
the machine's load does not inflate):

- **generator**: the pose source: the run-time controller with a paper-size transformer (the
  shipped model when present, else random weights: the cost does not depend on them), or the mocap
  playback source;
- **retarget**: skeleton humanoid: pose -> qpos (joint angles one to one); ``op3``: the CasADi
  Gauss-Newton retargeting (``op3_generator``: the servo humanoid driven by the generator, the
  default source of ``artimo play --robot op3``);
- **physics**: 16 MuJoCo steps (480 Hz) of streaming PD tracking with balance and the root assist;
- **sync**: with the real passive viewer under Xvfb (software OpenGL, llvmpipe): the hand-over on
  the loop's thread, and the display thread's ``lock()`` + copy + ghost + ``set_texts`` + ``sync()``.

Cases run round-robin in blocks so the shared machine's load hits them alike; the 1-minute load
average is stored. Also (``physics_quality``): the generator under a harsher 36 s script on today's
humanoid against one with the toes at 150 N m/rad and the light-legged one before the damping cap:
falls, assist, the simulated soles' skating and how often a toe folds.
Usage: ``python benchmarks/play_loop.py [--frames 300] [--viewer-s 8] [--quality-s 36]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "policy"))

from _common import machine_info, write_result
from artimo.control.command import Control
from artimo.motion import BANDAI
from artimo.sim.live.loop import ControllerSource, LiveConfig, LiveLoop, PlaybackSource

GOAL_MS = 1000.0 / 30.0


def _controls(n: int) -> list[Control]:
    """Stand 1 s, walk, turn 90 degrees over 2 s, run, stop: the command changes as a user's would."""
    out = []
    for f in range(n):
        t = f / 30.0
        if t < 1.0:
            out.append(Control())
        elif t < 4.0:
            out.append(Control(stick=(0.0, 1.0), heading=min(1.0, max(0.0, (t - 2.0) / 2.0)) * np.pi / 2))
        elif t < 7.0:
            out.append(Control(stick=(0.0, 1.0), heading=np.pi / 2, run=True))
        else:
            out.append(Control(heading=np.pi / 2))
    return out


def _generator_source():
    from artimo.policy.runtime.controller import Controller, ControllerConfig
    from artimo.policy.runtime.generate import TorchNetwork, default_checkpoint, load_controller

    if default_checkpoint().exists():
        from artimo.policy.runtime.generate import GenerateConfig

        return ControllerSource(load_controller(GenerateConfig())), "shipped model"
    from controller import _paper_size_model

    g, layout, norm, character = _paper_size_model()
    ctl = Controller(TorchNetwork(g), layout, norm, character, ControllerConfig())
    return ControllerSource(ctl, trained=False), "paper-size transformer, random weights (no shipped model yet)"


def _stats(ms: np.ndarray) -> dict:
    return {"p50": round(float(np.percentile(ms, 50)), 3), "p95": round(float(np.percentile(ms, 95)), 3),
            "p99": round(float(np.percentile(ms, 99)), 3), "mean": round(float(np.mean(ms)), 3)}


def _playback_clip():
    """A real walk from ../shared when it is there (its feet plant; the synthetic take glides, which the
    servo humanoid cannot follow), else the synthetic walking take."""
    from _prepare_synth import walking_motion

    from artimo.motion import read_bvh

    path = ROOT.parent / "shared" / "data" / "bandai-namco-2" / "data" / "dataset-2_walk_normal_001.bvh"
    if path.exists():
        return read_bvh(path), path.name
    return walking_motion(seconds=2.0, swing_deg=20.0), "synthetic walking take (no shared data)"


def loop_budget(frames: int, block: int = 30) -> dict:
    walk, walk_desc = _playback_clip()
    gen, gen_desc = _generator_source()
    gen_op3, _ = _generator_source()
    cases = {
        "humanoid_generator": LiveLoop(gen),
        "humanoid_playback": LiveLoop(PlaybackSource(walk, BANDAI)),
        "op3_playback": LiveLoop(PlaybackSource(walk, BANDAI), LiveConfig(robot="op3")),
        "op3_generator": LiveLoop(gen_op3, LiveConfig(robot="op3", reset_after_fall_s=0.0)),
    }
    controls = _controls(frames)
    rec = {k: {"generator": [], "retarget": [], "physics": [], "total": [], "cpu_total": [], "diverged": 0,
               "assist": [], "fallen": []} for k in cases}
    for start in range(0, frames, block):
        for name, loop in cases.items():
            for c in controls[start:start + block]:
                w0, c0 = time.perf_counter(), time.thread_time()
                info = loop.step(c)
                w1, c1 = time.perf_counter(), time.thread_time()
                r = rec[name]
                for k in ("generator", "retarget", "physics"):
                    r[k].append(info.timings_ms[k])
                r["total"].append(1e3 * (w1 - w0))
                r["cpu_total"].append(1e3 * (c1 - c0))
                r["diverged"] += int(info.diverged)
                r["assist"].append(info.assist_bw)
                r["fallen"].append(info.fallen)
    out = {"generator_source": gen_desc, "playback_source": walk_desc,
           "controls": "stand 1 s, walk 3 s turning 90 deg over 2 s, run 3 s, stop (as a user would)"}
    for name, r in rec.items():
        out[name] = {k: _stats(np.array(v)) for k, v in r.items() if k not in ("diverged", "assist", "fallen")}
        out[name]["diverged_frames"] = r["diverged"]
        out[name]["assist_bw_mean"] = round(float(np.mean(r["assist"])), 4)
        first = next((i for i, f in enumerate(r["fallen"]) if f), None)
        out[name]["first_fall_s"] = None if first is None else round(first / 30.0, 2)
        out[name]["within_33ms_p95_wall"] = out[name]["total"]["p95"] < GOAL_MS
        out[name]["within_33ms_p95_cpu"] = out[name]["cpu_total"]["p95"] < GOAL_MS
    return out


def _harsh_controls(n: int) -> list[Control]:
    """A harsher 12 s cycle: stand, walk turning, run, stop, a sideways run, stop (the heading advances
    one radian per cycle)."""
    out = []
    for f in range(n):
        t = f / 30.0
        ph, turn = t % 12.0, (t // 12.0) * 1.0
        if ph < 1.0:
            out.append(Control())
        elif ph < 4.0:
            out.append(Control(stick=(0.0, 1.0), heading=turn + (ph - 1.0) * 0.3))
        elif ph < 7.0:
            out.append(Control(stick=(0.0, 1.0), heading=turn + 0.9, run=True))
        elif ph < 8.0:
            out.append(Control(heading=turn + 0.9))
        elif ph < 10.0:
            out.append(Control(stick=(0.7, 0.7), heading=turn + 0.9, run=True))
        else:
            out.append(Control(heading=0.0))
    return out


def physics_quality(seconds: float) -> dict:
    """The generator under the harsh script on today's humanoid, on one with the toes at 150 N m/rad (as
    recorded clips have them) and on the light-legged one before the damping cap (HumanoidConfig
    leg_armature / damping_ratio_cap None): falls (the loop stands the body up again after 1 s), mean assist, the
    skating of the simulated soles (mm/frame), and the share of frames with a toe hinge more than 1 rad
    from the stand pose (``toe_folded_share``; the generated toes stay within 0.8 rad)."""
    import dataclasses

    from artimo.sim.humanoid.model import HumanoidConfig
    from artimo.sim.humanoid.reference import body_summary
    from artimo.sim.recording.clip_metrics import sole_corner_skating

    controls = _harsh_controls(round(seconds * 30))
    out = {"controls": f"{seconds:g} s of the 12 s cycle stand / walk turning / run / stop / sideways run / stop"}
    toes_150 = HumanoidConfig(gains=dataclasses.replace(HumanoidConfig().gains, kp_toe=150.0))
    for name, humanoid in (("humanoid", HumanoidConfig()), ("toes_at_150", toes_150),
                           ("light_legs_no_damping_cap", HumanoidConfig(leg_armature=None, damping_ratio_cap=None))):
        gen, _ = _generator_source()
        loop = LiveLoop(gen, LiveConfig(humanoid=humanoid, reset_after_fall_s=1.0))
        falls, was_down, assist, qpos = 0, False, [], []
        for c in controls:
            info = loop.step(c)
            falls += int(info.fallen and not was_down)
            was_down = info.fallen
            assist.append(info.assist_bw)
            qpos.append(loop.tracker.data.qpos.copy())
        qpos = np.array(qpos)
        _, soles, _ = body_summary(loop.humanoid, qpos)
        sk = sole_corner_skating(soles.reshape(len(qpos), -1, 3))
        toe = np.abs(qpos[:, loop.humanoid.toe_qpos]).max(axis=1)
        out[name] = {"falls": falls, "assist_bw_mean": round(float(np.mean(assist)), 4),
                     "skating_simulation_mm": round(sk["skating_mm"], 3),
                     "toe_folded_share": round(float(np.mean(toe > 1.0)), 4), "toe_max_rad": round(float(toe.max()), 2)}
    return out


def viewer_budget(seconds: float) -> dict:
    """The real viewer under Xvfb: the loop's frame time with rendering beside it, and the sync cost."""
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        return {"skipped": "Xvfb is not installed"}
    r, w = os.pipe()
    proc = subprocess.Popen([xvfb, "-displayfd", str(w), "-screen", "0", "800x600x24", "-nolisten", "tcp"],
                            pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(w)
    with os.fdopen(r) as f:
        display = f.readline().strip()
    os.environ["DISPLAY"], os.environ["MUJOCO_GL"] = f":{display}", "glfw"
    try:
        from _prepare_synth import walking_motion

        from artimo.sim.live.input_devices import CommandState
        from artimo.sim.live.viewer import PlayApp

        loop = LiveLoop(PlaybackSource(walking_motion(seconds=2.0, swing_deg=20.0), BANDAI))
        state = CommandState(())
        state.forward = 1.0
        app = PlayApp(loop, state)
        syncs: list[float] = []
        frames = app.run(max_seconds=seconds, on_frame=lambda info: syncs.append(app.sync_ms))
        ft = np.array([t["frame"] for t in app.frame_times])
        ph = np.array([t["physics"] for t in app.frame_times])
        return {"display": "Xvfb 800x600, Mesa llvmpipe (software OpenGL), shadows and reflections off",
                "loop_frames": frames, "seconds": seconds, "display_frames": app.syncs,
                "display_fps": round(app.syncs / seconds, 2), "loop_fps": round(frames / seconds, 2),
                "loop_frame_ms": _stats(ft), "physics_ms_with_rendering": _stats(ph),
                "sync_ms_display_thread": _stats(np.array(syncs[5:] or [0.0]))}
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=300, help="timed frames per case (30 per second)")
    ap.add_argument("--viewer-s", type=float, default=8.0, help="seconds with the real viewer (0: skip)")
    ap.add_argument("--quality-s", type=float, default=36.0, help="seconds of the harsh script for the physics "
                    "quality comparison (0: skip)")
    ap.add_argument("--name", default="play_loop")
    args = ap.parse_args()
    torch.set_num_threads(1)
    result = {"what": "artimo play live loop: frame-time budget per stage at 30 fps (goal < 33.3 ms)",
              "machine": machine_info(1, ("numpy", "torch", "mujoco", "casadi")),
              "goal_ms": round(GOAL_MS, 2), "frames_per_case": args.frames,
              "notes": "assist_bw_mean: the root assist's force in body weights (cap 0.3); first_fall_s: the first "
                       "frame the body is down (None: none). The OP3 cases use the servo humanoid's own assist "
                       "(soft on position) and, with the generator, its contact labels; the controls include "
                       "3 s of running, which the OP3 does not survive in every run (op3_generator)."}
    result["loop"] = loop_budget(args.frames)
    if args.quality_s > 0:
        result["physics_quality"] = physics_quality(args.quality_s)
    result["viewer"] = viewer_budget(args.viewer_s) if args.viewer_s > 0 else {"skipped": "--viewer-s 0"}
    result["loadavg_1min_at_end"] = os.getloadavg()[0]
    path = write_result(args.name, result)
    for name in ("humanoid_generator", "humanoid_playback", "op3_playback", "op3_generator"):
        r = result["loop"][name]
        print(f"{name}: total p50 {r['total']['p50']:.1f} p95 {r['total']['p95']:.1f} ms wall, "
              f"cpu p95 {r['cpu_total']['p95']:.1f} ms; generator {r['generator']['p50']:.2f}, "
              f"retarget {r['retarget']['p50']:.2f}, physics {r['physics']['p50']:.2f} ms (p50); "
              f"assist {r['assist_bw_mean']:.3f} bw, first fall {r['first_fall_s']} s")
    if "physics_quality" in result:
        print(f"physics quality: {result['physics_quality']}")
    print(f"viewer: {result['viewer']}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

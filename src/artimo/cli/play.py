"""``artimo play [--checkpoint ...] [--robot humanoid|op3] [--strict]``: the MuJoCo viewer, live.

The generator (or, with ``--bvh``, a mocap clip played back and steered by the command), the OP3
retargeting (``--robot op3``) and PD tracking run at 30 fps in MuJoCo's passive viewer; keys (and a
gamepad, when one is connected) steer the character. ``--telemetry FILE`` writes one JSON line per
frame; ``--max-seconds`` or ``--max-frames`` ends the session by itself (tests, benchmarks). Without a
display it says so and points to ``artimo record``. SIGTERM and SIGHUP end it like closing the window
(a recording in progress is written), with exit status 143 and 129.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
from pathlib import Path

from artimo.cli.bvh_options import add_up_axis

__all__ = ["register", "run"]

log = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``play`` subcommand."""
    p = subparsers.add_parser(
        "play", help="drive a character live in MuJoCo's viewer (keyboard or gamepad)",
        epilog="Exit status: 0 when the window is closed or --max-seconds/--max-frames end the session; 1 on an "
               "error; 130 on Ctrl-C, 143 on SIGTERM, 129 on SIGHUP (each writes a recording in progress first).")
    p.add_argument("--checkpoint", type=Path, default=None,
                   help="generator checkpoint file or run folder (default: the shipped model)")
    p.add_argument("--bvh", type=Path, default=None,
                   help="play a mocap clip back, steered by the command, instead of the generator")
    p.add_argument("--profile", default=None,
                   help="skeleton profile of --bvh (bandai, 100style, cmu, cmu-mb); default: detect")
    add_up_axis(p, "--bvh")
    p.add_argument("--robot", choices=["humanoid", "op3"], default="humanoid",
                   help="track with the skeleton humanoid or retarget onto the OP3 servo humanoid (default: humanoid)")
    p.add_argument("--strict", action="store_true", help="no root assist (PD and balance alone)")
    p.add_argument("--lookahead", type=int, default=None, choices=range(0, 7), metavar="K",
                   help="frames the source runs ahead of the humanoid's body, 0-6 (the tracker sees that much "
                        "future; the body answers a command K/30 s later; default: the measured LiveConfig value)")
    p.add_argument("--clips", type=Path, default=Path("clips"), help="folder for recordings (default: clips/)")
    p.add_argument("--record-video", action="store_true", help="also render video.mp4 for recordings")
    p.add_argument("--telemetry", type=Path, default=None, help="write one JSON line per frame to this file")
    p.add_argument("--max-seconds", type=float, default=None,
                   help="quit after this many seconds (default: when the window is closed)")
    p.add_argument("--max-frames", type=int, default=None,
                   help="quit after this many frames (a session of fixed length however busy the machine)")
    p.add_argument("--no-gamepad", action="store_true", help="do not look for a gamepad")
    p.add_argument("--headless", action="store_true",
                   help="no viewer: run the live loop driven by --control and write --out "
                        "(clip folder + telemetry.jsonl)")
    p.add_argument("--control", type=Path, default=None,
                   help="with --headless: the control script (format of `artimo generate`; default: the shipped one)")
    p.add_argument("--out", type=Path, default=None, help="with --headless: the folder to write")
    p.add_argument("--extra", type=Path, action="append", default=[], metavar="SCRIPT.json",
                   help="an extra generated character beside yours, driven by this control script (looping; "
                        "repeat for more, up to 8; all advance in one batched call; drawn without physics)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads for the generator (default 1: one frame is a batch of one, so more "
                        "threads add contention, not speed)")
    p.set_defaults(func=run)


def _source(args: argparse.Namespace):
    from artimo.errors import ControlError
    from artimo.sim.live.loop import ControllerSource, PlaybackSource

    if args.bvh is not None:
        from artimo.motion import BVHConfig, detect_profile, get_profile, read_bvh

        motion = read_bvh(args.bvh, BVHConfig(up_axis=args.up_axis))
        profile = get_profile(args.profile) if args.profile else detect_profile(motion.skeleton)
        return PlaybackSource(motion, profile)
    from artimo.policy.runtime.generate import GenerateConfig, default_checkpoint, load_controller
    from artimo.sim.live.presets import LIVE_CONTROLLER

    if args.checkpoint is None and not default_checkpoint().exists():
        raise ControlError(
            "no trained model is shipped yet (artimo/data/models/transformer.safetensors is built by "
            "`python scripts/ship_model.py`); pass --checkpoint RUN_DIR (a run of `artimo train`) or "
            "--bvh TAKE.bvh to drive a mocap clip played back instead"
        )
    controller = load_controller(GenerateConfig(checkpoint=None if args.checkpoint is None else str(args.checkpoint),
                                               controller=LIVE_CONTROLLER))
    return ControllerSource(controller)


def _check_inputs(args: argparse.Namespace) -> None:
    from artimo.errors import ControlError

    if args.checkpoint is not None and not args.checkpoint.exists():
        raise ControlError(f"--checkpoint {args.checkpoint}: no such file or folder (give a .safetensors "
                           "checkpoint or a run folder written by `artimo train`)")
    if args.headless and args.out is None:
        raise ControlError("--headless needs --out DIR (the clip folder and telemetry.jsonl are written there)")
    if not args.headless and (args.out is not None or args.control is not None):
        raise ControlError("--control and --out go with --headless (the viewer is steered by keys and records with F9)")
    if args.extra and (args.headless or args.bvh is not None or args.robot != "humanoid"):
        raise ControlError("--extra needs the viewer with the generator and the skeleton humanoid (not --headless, "
                           "--bvh or --robot op3)")


def _live_config(args: argparse.Namespace):
    """The live loop's settings, the same for the viewer and ``--headless``: the measured live tracking
    (:data:`~artimo.sim.tracking.presets.LIVE_TRACK`), strict or not."""
    from artimo.sim.live.loop import LiveConfig
    from artimo.sim.tracking.presets import LIVE_TRACK

    lookahead = LiveConfig().lookahead if args.lookahead is None else args.lookahead
    return LiveConfig(robot=args.robot, track=dataclasses.replace(LIVE_TRACK, strict=args.strict),
                      clips_dir=str(args.clips), record_video=args.record_video, lookahead=lookahead)


def _extras(args: argparse.Namespace, loop):
    """The ``--extra`` characters (None without): one crowd of the same model, one script each."""
    if not args.extra:
        return None
    from artimo.control.script import load_control_script
    from artimo.policy.runtime.crowd import load_crowd
    from artimo.policy.runtime.generate import GenerateConfig, check_styles
    from artimo.sim.live.extras import ExtraCharacters, ExtrasConfig
    from artimo.sim.live.presets import LIVE_CONTROLLER

    if len(args.extra) > ExtrasConfig().max_characters:
        from artimo.errors import ControlError

        raise ControlError(f"--extra: {len(args.extra)} scripts, at most {ExtrasConfig().max_characters}")
    scripts = [load_control_script(p) for p in args.extra]
    for script in scripts:
        check_styles(script, loop.source.styles)
    crowd = load_crowd(GenerateConfig(checkpoint=None if args.checkpoint is None else str(args.checkpoint),
                                      controller=LIVE_CONTROLLER), len(scripts))
    print(f"artimo play: {len(scripts)} extra character(s) beside yours, driven by " + ", ".join(map(str, args.extra)))
    return ExtraCharacters(crowd, loop.humanoid, scripts, lift=loop.lift)


def _headless(args: argparse.Namespace) -> int:
    """``--headless``: the live loop driven by a control script; writes ``--out``."""
    import torch
    from tqdm import tqdm

    from artimo.control.script import default_control_script, load_control_script
    from artimo.sim.live.loop import LiveLoop
    from artimo.sim.live.session import run_session

    script = load_control_script(args.control or default_control_script())  # checked before loading a model
    torch.set_num_threads(max(1, args.threads))
    source = _source(args)
    loop = LiveLoop(source, _live_config(args))
    with tqdm(total=script.num_steps(source.fps), desc="artimo play --headless", unit="frame") as bar:
        result = run_session(loop, script, args.out, on_frame=lambda _info: bar.update(1))
    s = result.summary
    falls = ", ".join(f"{t:.2f} s" for t in s["fall_times_s"]) or "none"
    print(f"artimo play: {result.frames} frames ({s['seconds']:.1f} s) -> {result.out_dir}; falls: {falls}; "
          f"diverged frames: {s['diverged_frames']}; resets: {len(s['resets'])}; mean assist "
          f"{s['assist_bw_mean']:.3f} body weight; look-ahead {s['lookahead_frames']} frames "
          f"(+{1e3 * s['lookahead_frames'] / source.fps:.0f} ms); frame time p50 {s['frame_ms']['p50']:.1f} ms")
    return 0


def run(args: argparse.Namespace) -> int:
    """Open the viewer and play until it is closed (or ``--headless``: run a script); returns 0."""
    _check_inputs(args)
    if args.headless:
        return _headless(args)
    from artimo.sim.live.input_devices import CommandState, describe_keymap, open_gamepad
    from artimo.sim.live.viewer import check_display

    check_display()  # before anything is printed or loaded
    os.environ["MUJOCO_GL"] = "glfw"  # the viewer is GLFW's; offscreen video of recordings too
    print("artimo play: keys (the viewer gets key presses only, so keys step the command):")
    print(describe_keymap())
    import torch

    from artimo.signals import terminating_signals_raise
    from artimo.sim.live.loop import LiveLoop
    from artimo.sim.live.viewer import PlayApp

    torch.set_num_threads(max(1, args.threads))
    source = _source(args)
    loop = LiveLoop(source, _live_config(args))
    state = CommandState(source.styles)
    default = getattr(getattr(source, "controller", None), "default_style", None)
    if default in source.styles:
        state.style = source.styles.index(default)
    if not source.trained:
        print("artimo play: mocap playback (no generator): the clip loops, steered by the command")
    pad = None if args.no_gamepad else open_gamepad(state)
    print(f"artimo play: {'gamepad connected' if pad else 'no gamepad; keyboard only'}; recordings go to {args.clips}/")
    app = PlayApp(loop, state, telemetry=args.telemetry, extras=_extras(args, loop))
    try:
        with terminating_signals_raise():  # SIGTERM / SIGHUP end it like closing the window (exit 143 / 129)
            frames = app.run(max_seconds=args.max_seconds, max_frames=args.max_frames)
    finally:
        if pad is not None:
            pad.stop()
    if app.frame_times:
        import numpy as np

        ft = np.array([t["frame"] for t in app.frame_times])
        print(
            f"artimo play: {frames} frames, frame time median {np.median(ft):.1f} ms,"
            f" p95 {np.percentile(ft, 95):.1f} ms"
            + (f"; last recording: {loop.last_clip}" if loop.last_clip else "")
        )
    return 0

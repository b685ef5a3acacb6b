"""``artimo record [--control SCRIPT.json | --bvh FILE] --out DIR``: a physically filtered clip.

Without ``--bvh`` the run-time controller generates the motion from the control script (default: the
script shipped with artimo) with the shipped model (or ``--checkpoint``).

Tracks the motion with the MuJoCo skeleton humanoid (480 Hz PD, balance through the stance legs, a
bounded root assist; ``--strict`` for none) and writes the clip folder: reference.bvh, filtered.bvh,
states.npz, metrics.json, config.json and video.mp4 (unless ``--no-video``; ``--filmstrip`` adds
filmstrip.png). ``--robot op3`` also tracks the 20-servo OP3-like humanoid and writes op3.npz.

The summary line names every body's fall ("humanoid: no fall; op3: fell at 0.73 s (...)"); a fall is
written into the clip (metrics.json; op3.npz says ``fallen``, which ``artimo servo --source`` refuses
without ``--allow-fallen``). Exit status: 0 the clip is written and nothing fell; 3 the clip is written
and a body fell (the humanoid or the OP3); 1 an error (nothing written); 2 a usage error; 130
interrupted by Ctrl-C (nothing written).

Every input and the environment are checked before any work (the output folder is writable, the
control script is valid, the checkpoint exists and knows the script's styles, an offscreen renderer
opens), so a mistake is refused in about a second. Frames are instants: N frames last (N - 1) / fps
seconds (a 20 s script gives 601 frames at 30 fps).

Examples::

    MUJOCO_GL=egl artimo record --out clips/demo                   # the shipped model and script
    artimo record --control my_script.json --seconds 5 --ghost --filmstrip --out clips/try
    artimo record --bvh take.bvh --camera fixed --video-size 480x360 --out clips/take
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from pathlib import Path

from artimo.cli.bvh_options import add_rotation_order, add_units, add_up_axis, units_scale

__all__ = ["EXIT_FELL", "EXIT_OK", "register", "run"]

#: The exit status of a clip written without a fall.
EXIT_OK = 0
#: The exit status of a clip written in which a body fell (errors are 1, usage errors 2: ``artimo.cli.main``).
EXIT_FELL = 3

log = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``record`` subcommand."""
    p = subparsers.add_parser("record", help="track a motion in MuJoCo and record a physically filtered clip")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--bvh", type=Path, help="a mocap clip to track instead of generated motion")
    src.add_argument("--control", type=Path, metavar="SCRIPT.json",
                     help="a control script for the run-time controller (generated motion; default: the shipped "
                          "script; format: docs/control-scripts.md)")
    p.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="for generated motion: the generator checkpoint file or run folder (default: the shipped model)",
    )
    p.add_argument("--out", type=Path, required=True, help="the clip folder (created, or its files replaced)")
    p.add_argument("--robot", choices=["op3"], default=None,
                   help="also retarget onto the 20-servo OP3 humanoid, track it and write op3.npz")
    p.add_argument("--strict", action="store_true", help="no root assist (PD and balance alone)")
    p.add_argument("--no-video", action="store_true", help="skip rendering video.mp4 (no OpenGL needed)")
    p.add_argument("--video-size", default="640x480", metavar="WxH", help="video size, pixels")
    p.add_argument("--camera", choices=["follow", "fixed"], default="follow",
                   help="follow: the camera turns with the character's heading; fixed: one world angle")
    p.add_argument("--ghost", action="store_true",
                   help="draw the kinematic reference as a translucent orange ghost beside the body")
    p.add_argument("--no-overlay", action="store_true",
                   help="no text (time, root assist, the clip's metrics) in the video's top-left corner")
    p.add_argument("--filmstrip", action="store_true",
                   help="also write filmstrip.png: six evenly spaced frames of the video side by side")
    p.add_argument("--profile", default=None,
                   help="skeleton profile (bandai, 100style, cmu, cmu-mb); default: detected")
    p.add_argument("--assist-cap", type=float, default=None,
                   help="cap of the root assist force, in body weights (default 0.15)")
    p.add_argument("--feedforward", action="store_true", help="add inverse-dynamics hinge torques of the reference")
    p.add_argument("--fit-soles", action=argparse.BooleanOptionalAction, default=None,
                   help="lay the sole boxes on the floor plane of the clip's planted feet (default: for --bvh "
                        "clips; generated motion slides its feet and tracks better without)")
    p.add_argument("--start", type=float, default=0.0, help="first second of the motion to record, s")
    p.add_argument("--seconds", type=float, default=None,
                   help="record at most this many seconds after --start (generated motion: only that much is "
                        "generated); N frames last (N - 1) / 30 s")
    add_up_axis(p, "--bvh")
    add_units(p)
    add_rotation_order(p)
    p.set_defaults(func=run)


def _preflight(args: argparse.Namespace):
    """Every check before expensive work; returns the control script (None with --bvh) and the video size."""
    from artimo.cli.preflight import check_model, check_video, check_writable, default_gl, load_script
    from artimo.errors import ConfigError

    if not args.no_video:
        default_gl()  # before anything imports mujoco, which reads MUJOCO_GL once
    check_writable(args.out, folder=True)
    if args.start < 0:
        raise ConfigError(f"--start {args.start:g}: expected seconds >= 0")
    if args.seconds is not None and args.seconds <= 0:
        raise ConfigError(f"--seconds {args.seconds:g}: expected a positive number of seconds")
    size = None
    if not args.no_video:
        from artimo.sim.recording.render import parse_size

        size = parse_size(args.video_size)
        check_video()
    if args.bvh is not None:
        if not args.bvh.is_file():
            raise ConfigError(f"--bvh {args.bvh}: no such file")
        return None, size
    end = None if args.seconds is None else args.start + args.seconds
    script = load_script(args.control, end)
    if args.start >= script.duration:
        raise ConfigError(f"--start {args.start:g}: the control script lasts only {script.duration:g} s")
    check_model(args.checkpoint, script)
    return script, size


def _config(args: argparse.Namespace, size: tuple[int, int] | None):
    from artimo.sim.recording.recorder import GENERATED_RECORD, RecordConfig

    # mocap feet plant (fitted soles, gripping contacts); generated feet slide (GENERATED_RECORD)
    base = RecordConfig() if args.bvh is not None else GENERATED_RECORD
    track = dataclasses.replace(base.track, strict=args.strict, feedforward=args.feedforward)
    if args.assist_cap is not None:
        track = dataclasses.replace(track, assist=dataclasses.replace(track.assist, max_force=args.assist_cap))
    fit = base.fit_soles if args.fit_soles is None else args.fit_soles
    render = base.render
    if size is not None:
        render = dataclasses.replace(render, width=size[0], height=size[1], camera=args.camera, ghost=args.ghost,
                                     overlay=not args.no_overlay)
    return dataclasses.replace(base, video=not args.no_video, filmstrip=args.filmstrip and not args.no_video,
                               profile=args.profile, track=track, fit_soles=fit, render=render,
                               bvh_scale=units_scale(args.units), bvh_rotation_order=args.rotation_order)


def run(args: argparse.Namespace) -> int:
    """Record one clip; returns :data:`EXIT_OK`, or :data:`EXIT_FELL` when a body fell (the clip is written)."""
    script, size = _preflight(args)
    from tqdm import tqdm

    from artimo.errors import SimulationError
    from artimo.motion import BVHConfig, read_bvh
    from artimo.sim.recording.generated import generated_reference
    from artimo.sim.recording.recorder import simulate_clip, write_clip

    config = _config(args, size)
    if args.robot == "op3":
        try:
            from artimo.sim.op3 import clip as op3
            track_op3, write_op3, Op3TrackConfig = op3.track_op3, op3.write_op3, op3.Op3TrackConfig
        except (ImportError, AttributeError) as exc:
            raise SimulationError(
                f"--robot op3 needs artimo.sim.op3.clip.track_op3/write_op3/Op3TrackConfig, which are missing ({exc})"
            ) from exc

    contacts = None  # the generator's own foot contacts (F, 4), for the OP3's feet
    if args.bvh is not None:
        motion = read_bvh(args.bvh, BVHConfig(up_axis=args.up_axis))
    else:
        with tqdm(total=script.num_steps(config.fps), desc="generate", unit="frame", leave=False) as bar:
            motion, contacts = generated_reference(script, args.checkpoint, progress=lambda i: bar.update(1))
    if args.start or args.seconds is not None:
        a = round(args.start * motion.fps)
        b = None if args.seconds is None else a + round(args.seconds * motion.fps) + 1  # N frames: (N - 1) / fps s
        motion = motion.slice(a, b)
        contacts = None if contacts is None else contacts[a:b]

    frames = motion.num_frames if abs(motion.fps - config.fps) < 1e-6 else int(motion.duration * config.fps + 1e-9) + 1
    with tqdm(total=frames, desc="physics", unit="frame", leave=False) as bar:
        clip = simulate_clip(motion, config, on_frame=lambda f: bar.update(1))
    extras = []
    if args.robot == "op3":
        profile = clip.profile
        if profile is None:
            raise SimulationError("--robot op3 needs a skeleton profile (hips, hands, feet); use --profile")
        # the generated reference, not the filtered clip, is what the generator's contacts describe
        reference = motion if contacts is not None else clip.motion
        result = track_op3(reference, profile, Op3TrackConfig(), contacts=contacts)

        def add_op3(stage: Path) -> dict:
            write_op3(stage, result)
            return {"op3": getattr(result, "metrics", {})}

        extras.append(add_op3)
    n = clip.result.qpos.shape[0]
    with tqdm(total=n if config.video else 0, desc="render video", unit="frame", disable=not config.video) as bar:
        write_clip(args.out, clip, config, extras=extras, on_video_frame=lambda f: bar.update(1))
    return _report(args.out, clip.metrics, result.metrics if args.robot == "op3" else None)


def _report(out: Path, m: dict, op3: dict | None) -> int:
    """Print the summary line (every body's fall) and return the exit status."""
    from artimo.sim.op3.fall import fall_summary, fallen_bodies

    metrics = m if op3 is None else {**m, "op3": op3}
    print(
        f"{out}: {m['frames']} frames ({m['duration_s']:.2f} s), MPJPE {m['mpjpe_global_mm']:.0f} mm, foot "
        f"skating (reference.bvh -> filtered.bvh) {m.get('skating_reference_mm', float('nan')):.2f} -> "
        f"{m.get('skating_filtered_mm', float('nan')):.2f} mm/frame, assist "
        f"{m['assist_force_mean_bw']:.3f} body weight (p95 {m['assist_force_p95_bw']:.3f}), "
        f"physics {m['real_time_factor']:.1f}x real time; {fall_summary(metrics)}"
        + ("" if not m["notes"] else f"; note: {'; '.join(m['notes'])}")
    )
    fell = fallen_bodies(metrics)
    if not fell:
        return EXIT_OK
    print(f"artimo record: {' and '.join(fell)} fell; the clip is written (exit status {EXIT_FELL})", file=sys.stderr)
    return EXIT_FELL

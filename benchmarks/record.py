"""Physically filtered recording on the shared Bandai clips: falls, MPJPE, skating, penetration, assist, speed.

    python benchmarks/record.py                       # 20 clips of each content, 2 processes
    python benchmarks/record.py --per-content 5 --seconds 6 --strict-per-content 3

Takes ``--per-content`` clips of walk, walk-turn-left, walk-turn-right and run (evenly spread over the
sorted takes, so every style appears), simulates each with the default :class:`RecordConfig` (no video,
nothing written), and PD alone (strict) on a few of them for the fall time; the previous recording (commit
bf6c56b: the contact rows without their velocity-product acceleration, the damping outside the contact
solve, the mocap ankles at 400 N m/rad instead of 300, the corner forces at 0.3 of the friction instead
of 0.4) runs on ``--previous-per-content`` of them and on the held-out takes as the same-run baseline, and assist caps
on ``--sweep-per-content`` (the assist/accuracy trade-off).
The defaults also run on the takes next to the benchmark's (``--holdout-offsets``, ``holdout`` in the JSON):
the settings were tuned on the benchmark's own clips, and the held-out ones say how far that carries. Writes
``benchmarks/results/record.json``. The physics real-time factor is per process (one core each).

Foot skating is the file measure (issue #21): :func:`artimo.motion.foot_skating.motion_foot_skating` on the
motions written as ``reference.bvh`` and ``filtered.bvh`` (``skating_*``: overall, ankles, toes; the ratios'
median and total), what ``scripts/check_skating.py`` recomputes from the files; the sole corners' slide is
the diagnostic ``sole_corner_skating_*``. ``goals`` are issue #21's: no fall, ankles and toes each at most
0.5x the reference (median and total), MPJPE < 40 mm, penetration < 10 mm at every frame, assist < 0.08 bw,
and where the reference stands still for over 1 s (``standing``) assist < 0.01 bw and root speed < 0.02 m/s.
The issue's measurement, the defaults on the 80 shared clips and the first held-out set only:

    python benchmarks/record.py --holdout-offsets 1 --strict-per-content 0 --previous-per-content 0 \
        --sweep-per-content 0 --cap-sweep
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, machine_info, write_result

CONTENTS = ("walk", "walk-turn-left", "walk-turn-right", "run")
DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bandai-namco-2" / "data"
#: foot skating is the file measure (artimo.motion.foot_skating, metrics.json's skating_*): the weighted slide of
#: the contact joints in reference.bvh and filtered.bvh; the sole corners' slide is the diagnostic sole_corner_*
SKATES = ("", "ankles_", "toes_")
KEYS = ("mpjpe_global_mm", "mpjpe_local_mm", *(f"skating_{g}{w}_mm" for g in SKATES for w in ("reference", "filtered")),
        "sole_corner_skating_reference_mm", "sole_corner_skating_simulation_mm",
        "penetration_mean_mm", "penetration_max_mm", "floating_mean_mm", "assist_force_mean_bw", "assist_force_p95_bw",
        "assist_torque_mean_nm", "assist_at_cap_share", "jitter_jerk_rad_s3", "real_time_factor",
        "actuator_saturation_share", "actuator_overdrive_share")


def pick(content: str, n: int, data: Path, offset: int = 0) -> list[Path]:
    files = sorted(p for p in data.glob(f"dataset-2_{content}_*.bvh"))
    if not files:
        raise SystemExit(f"no takes of {content!r} in {data}")
    idx = np.linspace(0, len(files) - 1, min(n, len(files))).round().astype(int)
    idx = np.minimum(idx + offset, len(files) - 1)  # offset > 0: the takes next to the benchmark's
    return [files[i] for i in dict.fromkeys(idx)]


def one(job: tuple) -> dict:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import dataclasses

    from artimo.motion import read_bvh
    from artimo.sim.recording.recorder import RecordConfig, simulate_clip
    from artimo.sim.tracking.presets import MOCAP_TRACK

    path, content, seconds, strict, cap, gains, previous, group = job
    m = read_bvh(path)
    if seconds is not None:
        m = m.slice(0, round(seconds * m.fps) + 1)
    track = dataclasses.replace(MOCAP_TRACK, strict=strict)
    cfg = RecordConfig(video=False)
    if previous:  # the recording of commit bf6c56b: no velocity product, no solver damping, ankles at 400
        cfg = dataclasses.replace(cfg, humanoid=dataclasses.replace(
            cfg.humanoid, gains=dataclasses.replace(cfg.humanoid.gains, kp_ankle=400.0)))
        track = dataclasses.replace(track, contact_velocity_product=False, solver_damping=False,
                                    contact=dataclasses.replace(track.contact, friction_margin=0.3))
    if cap is not None:
        track = dataclasses.replace(track, assist=dataclasses.replace(track.assist, max_force=cap))
    if gains is not None:  # the assist's own PD, as in the tracking without the root through the floor
        track = dataclasses.replace(track, contact_forces=False,
                                    assist=dataclasses.replace(track.assist, kp=gains[0], kd=gains[1]))
    cfg = dataclasses.replace(cfg, track=track)
    t0 = time.perf_counter()
    clip = simulate_clip(m, cfg)
    out = {k: clip.metrics[k] for k in KEYS}
    out.update({k: clip.metrics[k] for k in ("standing_frames", "standing_assist_mean_bw", "standing_root_speed_m_s")})
    out.update(file=Path(path).name, content=content, strict=strict, assist_cap=cap,
               assist_gains=None if gains is None else list(gains), previous=previous, group=group,
               frames=clip.metrics["frames"],
               fall=clip.metrics["fall"], fall_time_s=clip.metrics["fall_time_s"],
               total_s=time.perf_counter() - t0)
    return out


def style(file: str) -> str:
    """The take's style from its name (``dataset-2_walk_active_009.bvh`` -> ``active``)."""
    parts = Path(file).stem.split("_")
    return parts[2] if len(parts) > 3 else "?"


def summarize(rows: list[dict]) -> dict:
    if not rows:
        return {}
    s = {"clips": len(rows), "falls": int(sum(r["fall"] for r in rows))}
    for k in KEYS:
        v = np.array([r[k] for r in rows], float)
        s[k] = {"mean": float(v.mean()), "median": float(np.median(v)), "max": float(v.max())}
    for g in SKATES:  # per clip filtered/reference, median and mean; and in total (sum over sum)
        ref, sim = f"skating_{g}reference_mm", f"skating_{g}filtered_mm"
        has = [r for r in rows if r[ref] > 0]
        ratio = np.array([r[sim] / r[ref] for r in has])
        s[f"skating_{g}ratio"] = {
            "median": float(np.median(ratio)), "mean": float(ratio.mean()),
            "total": float(sum(r[sim] for r in has) / sum(r[ref] for r in has)),
            "clips_at_most_half": int(np.sum(ratio <= 0.5)),
        } if ratio.size else None  # fmt: skip
    stand = [r for r in rows if r.get("standing_frames")]  # where the reference stands still for over 1 s
    s["standing"] = {
        "clips": len(stand), "frames": int(sum(r["standing_frames"] for r in stand)),
        **{k: {"mean": float(np.average([r[k] for r in stand], weights=[r["standing_frames"] for r in stand])),
               "max": float(max(r[k] for r in stand))}
           for k in ("standing_assist_mean_bw", "standing_root_speed_m_s")},
    } if stand else None  # fmt: skip
    ft = [r["fall_time_s"] for r in rows if r["fall"]]
    s["fall_time_s"] = {"mean": float(np.mean(ft)), "max": float(np.max(ft))} if ft else None
    ok = [r for r in rows if not r["fall"]]
    half = {g: s[f"skating_{g}ratio"] is not None and max(s[f"skating_{g}ratio"]["median"],
                                                        s[f"skating_{g}ratio"]["total"]) <= 0.5
            for g in ("ankles_", "toes_")}
    still = s["standing"] or {}
    s["goals"] = {  # issue #21: the file measure, ankles and toes each at most half the reference's
        "no_falls": s["falls"] == 0,
        "skating_ankles_at_most_half_median_and_total": bool(half["ankles_"]),
        "skating_toes_at_most_half_median_and_total": bool(half["toes_"]),
        "mpjpe_under_40mm": bool(s["mpjpe_global_mm"]["mean"] < 40.0),
        "penetration_max_under_10mm": bool(s["penetration_max_mm"]["max"] < 10.0),
        "assist_mean_under_0.08_bw": bool(s["assist_force_mean_bw"]["mean"] < 0.08),
        "real_time_factor_at_least_5": bool(s["real_time_factor"]["median"] >= 5.0),
        # None: no clip where the reference stands still for over 1 s
        "standing_assist_under_0.01_bw": None if not stand else bool(still["standing_assist_mean_bw"]["mean"] < 0.01),
        "standing_root_speed_under_0.02_m_s":
            None if not stand else bool(still["standing_root_speed_m_s"]["mean"] < 0.02),
        "clips_without_fall": len(ok),
    }
    return s


def plot(result: dict, path: Path) -> None:
    """``record.png``: per content, skating (reference vs simulation) and assist for the defaults, the
    previous tracking and the held-out takes; and the assist cap's trade-off (assist against MPJPE)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from artimo.atomic import atomic_path

    contents = list(result["per_content"])
    groups = [("previous (bf6c56b)", result["previous_tracking"]), ("defaults", result["per_content"])]
    groups += [(f"held out +{k.split('_')[-1]}", v) for k, v in result.get("holdout", {}).items()]
    groups = [(n, g) for n, g in groups if all(g.get(c) for c in contents)]  # a group that did not run: none
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    x = np.arange(len(contents))
    w = 0.8 / (len(groups) + 1)
    ax = axes[0]
    ref = [result["per_content"][c]["skating_reference_mm"]["mean"] for c in contents]
    ax.bar(x - 0.4 + w / 2, ref, w, color="0.6", label="reference.bvh")
    for k, (name, g) in enumerate(groups, start=1):
        ax.bar(x - 0.4 + w / 2 + k * w, [g[c]["skating_filtered_mm"]["mean"] for c in contents], w, label=name)
    ax.set_xticks(x, contents, fontsize=8)
    ax.set_ylabel("foot skating of the BVH files, mm/frame (mean of clips)")
    ax.legend(fontsize=7)
    ax = axes[1]
    for k, (name, g) in enumerate(groups):
        ax.bar(x - 0.4 + w / 2 + k * w, [g[c]["assist_force_mean_bw"]["mean"] for c in contents], w, label=name)
    ax.axhline(0.1, color="k", lw=0.8, ls="--")
    ax.set_xticks(x, contents, fontsize=8)
    ax.set_ylabel("mean root assist, body weights (goal < 0.1)")
    ax = axes[2]
    caps = sorted(result["assist_cap_sweep"], key=float)
    pts = [(float(c), result["assist_cap_sweep"][c]) for c in caps
           if all(result["assist_cap_sweep"][c].get(k) for k in contents)]  # --sweep-per-content 0: none
    default_cap = float(result["settings"]["resolved_track"]["assist"]["max_force"])
    pts.append((default_cap, result["per_content"]))
    pts.sort(key=lambda p: p[0])
    for c in contents:
        ax.plot(
            [v[c]["assist_force_mean_bw"]["mean"] for _, v in pts],
            [v[c]["mpjpe_global_mm"]["mean"] for _, v in pts],
            "o-",
            label=c,
        )
    for cap, v in pts:
        ax.annotate(
            f"cap {cap:g}" + (" (default)" if v is result["per_content"] else ""),
            (v[contents[0]]["assist_force_mean_bw"]["mean"], v[contents[0]]["mpjpe_global_mm"]["mean"]),
            fontsize=7,
            xytext=(3, 3),
            textcoords="offset points",
        )
    ax.axvline(0.1, color="k", lw=0.8, ls="--")
    ax.axhline(60, color="k", lw=0.8, ls=":")
    ax.set_xlabel("mean root assist, body weights")
    ax.set_ylabel("MPJPE, mm (goal < 60)")
    ax.legend(fontsize=7)
    ax.set_title("assist cap trade-off", fontsize=9)
    fig.suptitle(
        f"benchmarks/record.py: {result['all']['clips']} shared clips, {result['all']['falls']} falls with the defaults"
    )
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def _default(r: dict, group: str = "main") -> bool:
    return (not r["strict"] and r["assist_cap"] is None and r["assist_gains"] is None and not r["previous"]
            and r["group"] == group)


def main() -> None:
    from artimo.config import config_to_dict
    from artimo.sim.recording.recorder import RecordConfig

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-content", type=int, default=20)
    ap.add_argument("--strict-per-content", type=int, default=3, help="clips also run with PD alone")
    ap.add_argument("--seconds", type=float, default=None, help="cap each clip at this many seconds")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--contents", nargs="+", default=list(CONTENTS))
    ap.add_argument("--cap-sweep", type=float, nargs="*", default=[0.1, 0.2, 0.3],
                    help="also run these assist force caps (body weights) on --sweep-per-content clips")
    ap.add_argument("--gain-sweep", nargs="*", default=[],
                    help="also run these assist gains KP:KD (s^-2:s^-1) on --sweep-per-content clips (the PD assist "
                         "of the previous tracking; the root-through-floor tracking does not use them)")
    ap.add_argument("--previous-per-content", type=int, default=20,
                    help="clips also run with the previous recording (commit bf6c56b, see the module doc), "
                         "the same-run baseline")
    ap.add_argument("--sweep-per-content", type=int, default=10)
    ap.add_argument("--holdout-offsets", type=int, nargs="*", default=[1, 2, 3, 4, 5],
                    help="also run the defaults on the takes this many places after the benchmark's (held out "
                         "from any tuning on the benchmark's own clips)")
    ap.add_argument("--single", type=int, default=2, help="clips timed alone in this process first (RTF, one core)")
    ap.add_argument("--plot-only", action="store_true", help="redraw record.png from record.json and stop")
    args = ap.parse_args()
    if args.plot_only:
        import json

        plot(json.loads((RESULTS / "record.json").read_text()), RESULTS / "record.png")
        return

    gain_sweep = [tuple(float(x) for x in g.split(":")) for g in args.gain_sweep]
    jobs = []
    for c in args.contents:
        files = pick(c, args.per_content, args.data)
        jobs += [(str(f), c, args.seconds, False, None, None, False, "main") for f in files]
        jobs += [(str(f), c, args.seconds, True, None, None, False, "main") for f in files[: args.strict_per_content]]
        jobs += [(str(f), c, args.seconds, False, None, None, True, "main") for f in files[: args.previous_per_content]]
        for cap in args.cap_sweep:
            jobs += [
                (str(f), c, args.seconds, False, cap, None, False, "main") for f in files[: args.sweep_per_content]
            ]
        for gs in gain_sweep:
            jobs += [(str(f), c, args.seconds, False, None, gs, False, "main") for f in files[: args.sweep_per_content]]
        for off in args.holdout_offsets:
            held = pick(c, args.per_content, args.data, off)
            jobs += [(str(f), c, args.seconds, False, None, None, False, f"holdout_{off}") for f in held]
            jobs += [(str(f), c, args.seconds, False, None, None, True, f"holdout_{off}")
                     for f in held[: args.previous_per_content]]
    info = machine_info(threads=1, packages=("numpy", "mujoco"))
    single = []
    plain = [j for j in jobs if not j[3] and j[4] is None and j[5] is None and not j[6]]
    for job in plain[:: max(1, args.per_content)][: args.single]:
        r = one(job)
        rp = one(job[:6] + (True, "main"))  # the previous tracking on the same clip, right after
        single.append(
            {
                "file": r["file"],
                "real_time_factor": r["real_time_factor"],
                "real_time_factor_previous_tracking": rp["real_time_factor"],
                "loadavg_1min": os.getloadavg()[0],
            }
        )
        print(f"alone: {r['file']}: physics {r['real_time_factor']:.1f}x real time "
              f"(previous tracking {rp['real_time_factor']:.1f}x)", flush=True)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.processes) as pool:
        rows = []
        for i, r in enumerate(pool.map(one, jobs)):
            rows.append(r)
            tag = " strict" if r["strict"] else f" cap {r['assist_cap']}" if r["assist_cap"] is not None else \
                f" gains {r['assist_gains']}" if r["assist_gains"] is not None else " previous" if r["previous"] else \
                f" {r['group']}" if r["group"] != "main" else ""
            print(f"[{i + 1}/{len(jobs)}] {r['file']}{tag}: "
                  f"MPJPE {r['mpjpe_global_mm']:.0f} mm, assist {r['assist_force_mean_bw']:.3f} bw, "
                  f"skate ankles {r['skating_ankles_reference_mm']:.2f}->{r['skating_ankles_filtered_mm']:.2f} "
                  f"toes {r['skating_toes_reference_mm']:.2f}->{r['skating_toes_filtered_mm']:.2f}, "
                  f"fall {r['fall_time_s']}, rtf {r['real_time_factor']:.1f}", flush=True)
    wall = time.perf_counter() - t0
    styles = sorted({style(r["file"]) for r in rows if _default(r)})
    result = {
        "benchmark": "record",
        "machine": info,
        "processes": args.processes,
        "loadavg_1min_at_end": os.getloadavg()[0],
        "wall_s": wall,
        "settings": {
            "per_content": args.per_content,
            "seconds_cap": args.seconds,
            "strict_per_content": args.strict_per_content,
            "config": "RecordConfig() defaults, no video",
            "resolved_track": config_to_dict(RecordConfig(video=False).track),
            "resolved_humanoid": config_to_dict(RecordConfig(video=False).humanoid),
            "fit_soles": RecordConfig().fit_soles,
            "notes": "strict_pd_alone: no assist at all; with the root through the floor its corner-force "
            "feed-forward still acts (no external force either way). previous_tracking: the same "
            "clips with the recording of commit bf6c56b (the contact rows without their velocity-product "
            "acceleration, the damping outside the contact solve, the mocap ankles at 400 "
            "N m/rad instead of 300, corner forces at 0.3 of the friction instead of 0.4); "
            "also on the held-out takes. "
            "assist_cap_sweep: MOCAP_TRACK with lower caps on the assist.",
        },
        "physics_alone_one_core": single,
        "per_content": {c: summarize([r for r in rows if r["content"] == c and _default(r)]) for c in args.contents},
        "strict_pd_alone": {
            c: summarize([r for r in rows if r["content"] == c and r["strict"]]) for c in args.contents
        },
        "previous_tracking": {
            c: summarize(
                [
                    r
                    for r in rows
                    if r["content"] == c and r["previous"] and r["assist_gains"] is None and r["group"] == "main"
                ]
            )
            for c in args.contents
        },
        "previous_tracking_all": summarize(
            [r for r in rows if r["previous"] and r["assist_gains"] is None and r["group"] == "main"]
        ),
        "assist_cap_sweep": {
            str(cap): {
                c: summarize([r for r in rows if r["content"] == c and r["assist_cap"] == cap]) for c in args.contents
            }
            for cap in args.cap_sweep
        },
        "assist_gain_sweep": {
            f"{g[0]:g}:{g[1]:g}": {
                c: summarize([r for r in rows if r["content"] == c and r["assist_gains"] == list(g)])
                for c in args.contents
            }
            for g in gain_sweep
        },
        "all": summarize([r for r in rows if _default(r)]),
        "per_style": {st: summarize([r for r in rows if _default(r) and style(r["file"]) == st]) for st in styles},
        "previous_tracking_per_style": {
            st: summarize([r for r in rows if r["previous"] and r["group"] == "main" and style(r["file"]) == st])
            for st in styles
        },
        "holdout": {
            f"offset_{off}": {
                "all": summarize([r for r in rows if _default(r, f"holdout_{off}")]),
                "previous_tracking_all": summarize(
                    [r for r in rows if r["previous"] and r["group"] == f"holdout_{off}"]
                ),
                **{
                    c: summarize([r for r in rows if _default(r, f"holdout_{off}") and r["content"] == c])
                    for c in args.contents
                },
            }
            for off in args.holdout_offsets
        },
        "clips": rows,
    }
    old = Path(__file__).resolve().parent / "results" / "record.json"
    if old.exists():  # measurements of options added beside the benchmark's own runs are kept
        import json

        prev = json.loads(old.read_text())
        for key in ("option_runs", "option_runs_contact"):
            if key in prev:
                result[key] = prev[key]
    path = write_result("record", result)
    plot(result, RESULTS / "record.png")
    print(f"wrote {path} and record.png")


if __name__ == "__main__":
    main()

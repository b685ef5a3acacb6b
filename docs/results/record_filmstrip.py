"""``record_demo.png``: the main job (``artimo record`` on its defaults) as a filmstrip.

Generates the default control script's 20 s with the shipped model, tracks it as ``artimo record``
does (``GENERATED_RECORD``), and renders eight instants: the kinematic reference on top, the
simulated (physically filtered) body below, with the clip's metrics in the title. Everything drawn is
generated motion (no frame of the licensed capture). Usage:
``MUJOCO_GL=egl python docs/results/record_filmstrip.py [--out docs/results/record_demo.png]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from artimo.atomic import atomic_path
    from artimo.control.script import default_control_script
    from artimo.sim.recording.generated import generated_reference
    from artimo.sim.recording.recorder import GENERATED_RECORD, simulate_clip
    from artimo.sim.recording.render import RenderConfig, render_frames

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "record_demo.png")
    ap.add_argument("--instants", type=int, default=8)
    args = ap.parse_args()

    motion, _ = generated_reference(default_control_script(), None)
    clip = simulate_clip(motion, GENERATED_RECORD)
    F = clip.result.qpos.shape[0]
    pick = np.linspace(15, F - 1, args.instants).round().astype(int)
    cfg = RenderConfig(width=320, height=400, distance=3.2)
    rows = []
    for qpos in (clip.reference.qpos, clip.result.qpos):
        frames = list(render_frames(clip.humanoid.model, qpos, cfg))  # the camera follows the whole clip
        rows.append(np.concatenate([frames[f] for f in pick], axis=1))
    m = clip.metrics
    fig, axes = plt.subplots(2, 1, figsize=(2.0 * args.instants, 5.6))
    for ax, img, name in zip(
        axes, rows, ("kinematic reference (generated)", "physically filtered (MuJoCo, 480 Hz)"), strict=True
    ):
        ax.imshow(img)
        ax.set_axis_off()
        ax.set_title(name, fontsize=10, loc="left")
    for k, f in enumerate(pick):
        axes[1].text((k + 0.5) * cfg.width, cfg.height + 18, f"{f / clip.reference.fps:.1f} s", ha="center", fontsize=8)
    fig.suptitle(f"artimo record (defaults): {m['frames']} frames, MPJPE {m['mpjpe_global_mm']:.0f} mm, foot skating "
                 f"{m['skating_reference_mm']:.2f} -> {m['skating_filtered_mm']:.2f} mm/frame, root assist "
                 f"{m['assist_force_mean_bw']:.3f} body weight, {'a fall' if m['fall'] else 'no fall'}", fontsize=10)
    fig.tight_layout()
    with atomic_path(args.out) as tmp:
        fig.savefig(tmp, dpi=80, format="png")
    plt.close(fig)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

"""Train, evaluate and ship the default model: ``src/artimo/data/models/transformer.safetensors``.

One command does everything (about two hours on the 2-core development machine)::

    python scripts/ship_model.py --data prepared/bandai.npz

1. budgets the epochs so training fits ``--budget-h`` hours: the transformer's measured training
   speed (``benchmarks/results/train_step.json``, samples/s of a full D + G step at batch 128)
   times the training split's size, plus 10 % for validation and checkpoints;
2. ``artimo train --model transformer`` into ``--run`` (paper settings; resumable with --resume);
3. ``artimo evaluate`` of that run (Table 1 metrics per epoch, Figure 6, Figure A1);
4. exports the last checkpoint without optimizer state, attaches the character (the skeleton and
   the first frame of ``--character-take``) and writes it to the package's model folder;
5. generates the default control script with it and runs ``benchmarks/controller.py``;
6. writes ``MODEL_CARD.md`` (data and licence, command, config, curves, evaluation, controller
   numbers) and copies the curves next to it.

The motion data (CC BY-NC-ND) stays outside the repository; the shipped weights are derived from it
and carry its licence (see the model card).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODELS = ROOT / "src" / "artimo" / "data" / "models"
MODELS = DEFAULT_MODELS
DATA = ROOT.parent / "shared" / "data" / "bandai-namco-2"


def budget_epochs(n_train: int, budget_h: float, samples_per_s: float, overhead: float = 1.1) -> tuple[int, float]:
    """Epochs that fit ``budget_h`` hours and the seconds one epoch takes (at most the paper's 100)."""
    epoch_s = n_train / samples_per_s * overhead
    return max(1, min(100, math.floor(budget_h * 3600 / epoch_s))), epoch_s


def measured_speed(path: Path) -> float:
    """samples/s of the transformer's training step as the trainer runs it (median step time).

    Reads ``timings["transformer/<default_path>"]`` (the layout of benchmarks/train_step.py), or
    an older ``results`` list; falls back to the fastest transformer variant measured.
    """
    data = json.loads(path.read_text())
    timings = data.get("timings")
    if isinstance(timings, dict):
        key = f"transformer/{data.get('default_path', '')}"
        if key in timings:
            return float(timings[key]["samples_per_s"])
        rows = [v for k, v in timings.items() if k.startswith("transformer/")]
    else:
        rows = [r for r in data.get("results", []) if r.get("model") == "transformer"]
    rows = [r for r in rows if r.get("samples_per_s")]
    if not rows:
        raise SystemExit(f"{path}: no transformer timing; run python benchmarks/train_step.py or pass --samples-per-s")
    return max(float(r["samples_per_s"]) for r in rows)


def run(cmd: list[str]) -> None:
    print("+", shlex.join(cmd), flush=True)
    subprocess.run(cmd, check=True, cwd=ROOT)


def table(report: Path) -> str:
    md = report / "table1_final.md"
    return md.read_text() if md.exists() else "(evaluation table missing: see the evaluate report)"


def main() -> None:
    global MODELS
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=ROOT / "prepared" / "bandai.npz", help="prepared dataset")
    ap.add_argument("--run", type=Path, default=ROOT / "runs" / "shipped-transformer", help="run folder")
    ap.add_argument("--budget-h", type=float, default=2.0, help="training time budget in hours")
    ap.add_argument("--epochs", type=int, help="override the budgeted number of epochs")
    ap.add_argument("--threads", type=int, default=2, help="training threads")
    ap.add_argument("--speed", type=Path, default=ROOT / "benchmarks" / "results" / "train_step.json")
    ap.add_argument("--samples-per-s", type=float, help="training speed to budget with (default: from --speed)")
    ap.add_argument("--character-take", type=Path, default=DATA / "data" / "dataset-2_walk_normal_001.bvh",
                    help="BVH whose skeleton and first frame become the shipped character")
    ap.add_argument("--resume", action="store_true", help="continue an interrupted run")
    ap.add_argument("--skip-train", action="store_true", help="ship the run as it is")
    ap.add_argument("--recon-weight", type=float, default=0.0,
                    help="weight of the L1 reconstruction term beside BCE (default 0: the paper's loss)")
    ap.add_argument("--max-steps", type=int, help="cap on steps per epoch (smoke runs of this script only)")
    ap.add_argument("--models-dir", type=Path, default=MODELS, help="where to write the model (default: the package)")
    ap.add_argument("--rollout-s", type=float, default=600.0, help="long rollout of the controller benchmark (s)")
    args = ap.parse_args()

    import numpy as np

    from artimo.motion import BANDAI, read_bvh
    from artimo.policy.models.checkpoint import export_generator, latest_checkpoint, read_checkpoint
    from artimo.policy.runtime.character import Character, attach_character

    with np.load(args.data, allow_pickle=False) as f:
        n_train = int((f["split"] == 0).sum())
    sps = args.samples_per_s or measured_speed(args.speed)
    budgeted, epoch_s = budget_epochs(n_train, args.budget_h, sps)
    epochs = args.epochs or budgeted
    print(f"{n_train} training samples at {sps:.0f} samples/s: {epoch_s / 60:.1f} min per epoch -> {budgeted} epochs "
          f"budgeted, {epochs} to train")
    args.budgeted = budgeted
    train_cmd = [sys.executable, "-m", "artimo.cli", "train", "--model", "transformer", "--data", str(args.data),
                 "--out", str(args.run), "--epochs", str(epochs), "--threads", str(args.threads)]
    if args.resume:
        train_cmd.append("--resume")
    if args.max_steps:
        train_cmd += ["--max-steps", str(args.max_steps)]
    if args.recon_weight:
        train_cmd += ["--recon-weight", str(args.recon_weight)]
    MODELS = args.models_dir
    t0 = time.time()
    if not args.skip_train:
        run(["nice", *train_cmd])
    train_s = time.time() - t0
    report = args.run / "report"
    run([sys.executable, "-m", "artimo.cli", "evaluate", str(args.run), "--data", str(args.data), "--out", str(report)])

    last = latest_checkpoint(args.run)
    if last is None:
        raise SystemExit(f"{args.run}: no checkpoint")
    MODELS.mkdir(parents=True, exist_ok=True)
    tmp = MODELS / ".generator.safetensors"
    export_generator(last, tmp)
    character = Character.from_motion(read_bvh(args.character_take), BANDAI)
    shipped = attach_character(tmp, character, MODELS / "transformer.safetensors")
    tmp.unlink()
    ckpt = read_checkpoint(shipped)
    curves = args.run / "curves.png"
    if curves.exists():
        shutil.copy(curves, MODELS / "transformer_curves.png")
    for name in ("figure6_metrics.png", "figureA1_losses.png"):
        if (report / name).exists():
            shutil.copy(report / name, MODELS / f"transformer_{name}")

    clip = ROOT / "clips" / "shipped_default.bvh"
    name = "controller" if MODELS == DEFAULT_MODELS else "controller_ship_smoke"
    bench: dict = {}
    clip_m: dict = {}
    try:  # a model that cannot drive the controller is still shipped, with the failure in its card
        run([sys.executable, "-m", "artimo.cli", "generate", "--out", str(clip), "--checkpoint", str(shipped),
             "--no-progress"])
        clip_m = json.loads(clip.with_suffix(".metrics.json").read_text())
        run(
            [
                sys.executable,
                str(ROOT / "benchmarks" / "controller.py"),
                "--checkpoint",
                str(shipped),
                "--name",
                name,
                "--rollout-s",
                str(args.rollout_s),
                "--note",
                f"shipped model ({ckpt.epoch} epochs, scripts/ship_model.py)",
            ]
        )
        bench = json.loads((ROOT / "benchmarks" / "results" / f"{name}.json").read_text())
    except subprocess.CalledProcessError as exc:
        clip_m = clip_m or {"error": f"{shlex.join(exc.cmd)} failed with exit code {exc.returncode}"}
        bench = {"error": f"{shlex.join(exc.cmd)} failed with exit code {exc.returncode}"}
    write_card(args, ckpt, shlex.join(train_cmd), epochs, epoch_s, sps, n_train, train_s, table(report), bench, clip_m,
               shipped)
    print(f"shipped {shipped} ({shipped.stat().st_size / 1e6:.1f} MB) and {MODELS / 'MODEL_CARD.md'}")


def write_card(args, ckpt, command, epochs, epoch_s, sps, n_train, train_s, eval_table, bench, clip_m, shipped) -> None:
    lat = bench.get("latency", {})
    roll = bench.get("rollout", {})
    resp = bench.get("responsiveness", {})
    head = bench.get("heading", {})
    lines = [
        "# Model card: artimo's shipped transformer generator",
        "",
        f"`{shipped.name}` ({shipped.stat().st_size / 1e6:.1f} MB, safetensors, generator weights only) is the default",
        "model of `artimo generate`, `artimo record --control` and the controller. It stores its layout,",
        "normalization statistics, training config and history, and the character (Bandai skeleton and a",
        "standing start pose) in its metadata.",
        "",
        "## Data and licence",
        "",
        "Trained on the Bandai Namco Research Motion dataset 2 (876 takes of walking, turning and running in 7",
        "styles: active, elderly, exhausted, feminine, masculine, normal, youthful; 30 fps), with mirrored copies,",
        "prepared by `artimo prepare`. The dataset is licensed CC BY-NC-ND 4.0 by Bandai Namco Research Inc.;",
        "these weights are derived from it and are provided under the same terms: **non-commercial use only,",
        "attribution to Bandai Namco Research Inc. required**. The motion data itself is not in this repository.",
        "The copy of the dataset used here names CC BY-NC-ND 4.0 in its README and attribution file, while its",
        "LICENSE file holds the CC BY-NC 4.0 text; artimo follows the stricter BY-NC-ND terms.",
        "",
        "## Style gaits",
        "",
        "The layout carries each style's walking and running speed and turn rate in the training takes",
        "(`artimo.policy.data.style_gaits`); a full stick moves at the default style's 1.2 / 2.8 m/s times",
        "the asked style's speed over the default style's in this table:",
        "",
        "| style | walk m/s (10-90 %) | run m/s | turn deg/s |",
        "|---|---|---|---|",
        *[f"| {g.style} | {g.walk} ({g.walk_p10}-{g.walk_p90}) | {g.run} | {g.turn_deg_s} |"
          for g in ckpt.layout.style_gaits],
        "",
        "## Training",
        "",
        f"- command: `{command}` (run by `python scripts/ship_model.py`)",
        f"- budget: {n_train} training samples at {sps:.0f} samples/s (benchmarks/results/train_step.json) =",
        f"  {epoch_s / 60:.1f} min per epoch -> {args.budgeted} epochs fit a {args.budget_h:g} h budget; {epochs} were",
        f"  requested; training wall time {sum(h.get('time_s', 0.0) for h in ckpt.history) / 3600:.2f} h (the epochs'",
        f"  times in the run's log, {ckpt.history[-1].get('samples_per_s', 0):.0f} samples/s in the last epoch)"
        if ckpt.history else f"  requested; training wall time {train_s / 3600:.2f} h",
        f"- epochs trained: {ckpt.epoch}; paper settings otherwise (BCE cGAN, Adam, lr G 1e-4 / D 1e-5, batch 128)",
        "",
        "Resolved config:",
        "",
        "```json",
        json.dumps(ckpt.config, indent=2),
        "```",
        "",
        "Training curves (per-epoch losses):",
        "",
        "![training curves](transformer_curves.png)",
        "",
        "Paper metrics per epoch (Figure 6) and losses (Figure A1):",
        "",
        "![metrics per epoch](transformer_figure6_metrics.png) ![losses](transformer_figureA1_losses.png)",
        "",
        "## Evaluation (validation split, paper metrics)",
        "",
        eval_table,
        "",
        "## Run-time controller (benchmarks/controller.py, 1 thread)",
        "",
        "`onnx` (onnxruntime, float32) is the controller's default engine; `onnx-int8` (`--backend onnx-int8`)",
        "quantizes the weights to int8 (faster, not bit-exact). The five models trained on the same data are",
        "compared, with an earlier shipped model beside them, in docs/results/README.md.",
        "",
        "| measure | value |",
        "|---|---|",
    ]
    for k in ("network_torch", "network_onnx", "network_onnx_int8", "frame_torch", "frame_onnx", "frame_onnx_int8"):
        if k in lat:
            lines.append(f"| {k} latency p50 / p99 | {lat[k]['p50_ms']:.3f} / {lat[k]['p99_ms']:.3f} ms |")
    for k, v in {**resp, **head}.items():
        lines.append(f"| {k} | {v:.3f} |")
    for k in (
        "collapse",
        "frozen_fraction",
        "frozen_fraction_while_moving",
        "extent_drift",
        "foot_skating_mm_per_frame",
        "foot_skating_height_contacts_mm_per_frame",
        "bone_length_error_mm",
    ):
        if k in roll:
            v = roll[k]
            lines.append(f"| {roll.get('duration_s', 0) / 60:.3g} min rollout: {k} | "
                         f"{v if isinstance(v, str) else f'{v:.3f}'} |")
    if "error" in bench:
        lines.append(f"| benchmark | {bench['error']} |")
    lines += ["", f"Default control script clip: {json.dumps(clip_m)}", ""]
    (MODELS / "MODEL_CARD.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()

"""Per-epoch evaluation of training runs with the paper's metrics, its Figure 6, Figure A1 and Table 1.

For every checkpoint of every run, the generator predicts Y for a fixed, seeded subset of the
dataset's validation conditions (the same subset for every checkpoint and run), and
:mod:`artimo.policy.metrics` compares the predictions with the real Y of those conditions:

- ``mmd2``: MMD² (biased, equation A4) on the full Y normalized by the dataset's training
  statistics, Gaussian kernel with a median-heuristic ``gamma`` fixed from the real subset;
  ``mmd2_paper``: the same with the paper's kernel ``exp(-||a - b||²)`` (``gamma = 1``);
- ``mivo``: MiVo on the same normalized Y, Euclidean distances;
- ``dtw``: mean over samples of the multivariate DTW between generated and real future-state
  series (future trajectory keys plus phase keys, summed; parts ``dtw_trajectory``, ``dtw_phases``);
- ``l2``: mean over samples of the Euclidean distance between the normalized pose blocks;
- ``pose_err_cm``: mean per-joint position error of the pose in centimetres (not in the paper).

A ``floor`` row scores real training-split samples against the validation subset with MMD² and
MiVo: what a model that reproduced the training distribution exactly would get.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from artimo.atomic import atomic_path, atomic_write_json, atomic_write_text
from artimo.errors import CheckpointError, ConfigError
from artimo.policy import metrics as M
from artimo.policy.dataset import TRAIN, VALIDATION, PreparedDataset
from artimo.policy.layout import Layout
from artimo.policy.normalization import Normalization

__all__ = [
    "METRICS",
    "EvalReference",
    "EvaluateConfig",
    "GeneratorLoader",
    "RunResult",
    "evaluate_checkpoint",
    "evaluate_run",
    "list_checkpoints",
    "metrics_table",
    "plot_losses",
    "plot_metrics",
    "predict",
    "read_losses",
    "run_label",
    "select_checkpoints",
    "write_report",
]

log = logging.getLogger(__name__)

#: Metrics of the paper's Figure 6 / Table 1, in its order, and their report labels.
METRICS: dict[str, str] = {"mmd2": "MMD²", "mivo": "MiVo", "dtw": "DTW", "l2": "L2"}
#: Further columns written to the tables (not plotted).
EXTRA_METRICS: dict[str, str] = {
    "mmd2_paper": "MMD² (γ=1)",
    "dtw_trajectory": "DTW traj.",
    "dtw_phases": "DTW phases",
    "pose_err_cm": "pose err. cm",
}

#: ``path -> (generator, layout, normalization)``; default :func:`artimo.policy.checkpoint.load_generator`.
GeneratorLoader = Callable[[Path], tuple[Any, Layout, Normalization]]

_EPOCH = re.compile(r"epoch_(\d+)\.safetensors$")


@dataclasses.dataclass(frozen=True)
class EvaluateConfig:
    """Settings of ``artimo evaluate``.

    Attributes:
        split: which split's conditions are scored.
        max_samples: conditions per checkpoint (and real samples); the metrics handle 20,000.
        seed: seed of the subset and of the generators' noise.
        batch_size: conditions per generator call.
        every: evaluate every n-th epoch (the last epoch always).
        mmd_gamma: kernel parameter of ``mmd2``; ``None`` = median heuristic on the real subset.
        block_bytes: memory budget of one distance block in the pairwise metrics.
        dropout: keep dropout active at inference (the paper's transformer has no latent and
            draws its variety from dropout); ``False`` = ``generator.eval()``.
        table_epoch: the epoch Table 1 ("final") reports for every run, so that runs of different
            lengths compare at the same epoch; 0 = each run's last evaluated epoch.
        latent: ``"sample"`` draws ``z ~ N(0, 1)`` (seeded) for the latent models, so MMD and MiVo
            see their distribution; ``"zero"`` uses the mean latent (their deterministic path).
    """

    split: Literal["validation", "train"] = "validation"
    max_samples: int = 4000
    seed: int = 0
    batch_size: int = 1024
    every: int = 1
    mmd_gamma: float | None = None
    block_bytes: int = M.BLOCK_BYTES
    dropout: bool = False
    latent: Literal["sample", "zero"] = "sample"
    table_epoch: int = 0

    def __post_init__(self) -> None:
        if self.max_samples < 2 or self.batch_size < 1 or self.every < 1:
            raise ConfigError(f"EvaluateConfig: max_samples >= 2, batch_size >= 1, every >= 1 expected, got {self}")


@dataclasses.dataclass
class EvalReference:
    """The fixed real side of the evaluation: a seeded subset of one split, and cached kernel sums.

    Attributes:
        layout: the dataset's layout (checkpoints must match it).
        norm: the dataset's normalization, in which every metric is computed.
        x: ``(n, dx)`` raw conditions; y: ``(n, dy)`` normalized real Y of those conditions.
        gamma: kernel parameter of ``mmd2``.
        kyy, kyy_paper: kernel sums of y with itself for ``gamma`` and for 1.
        floor: MMD² and MiVo of real training-split samples against ``y``.
    """

    layout: Layout
    norm: Normalization
    x: np.ndarray
    y: np.ndarray
    gamma: float
    kyy: float
    kyy_paper: float
    floor: dict[str, float]

    @classmethod
    def build(cls, data: PreparedDataset, cfg: EvaluateConfig) -> EvalReference:
        """Draw the subset and cache everything that does not depend on the generator."""
        rng = np.random.default_rng(cfg.seed)
        split = VALIDATION if cfg.split == "validation" else TRAIN
        idx = data.indices(split)
        if len(idx) < 2:
            raise M.MetricError(f"the dataset's {cfg.split} split holds {len(idx)} samples; need at least 2")
        idx = np.sort(rng.choice(idx, min(cfg.max_samples, len(idx)), replace=False))
        y = data.norm.normalize_y(data.y[idx]).astype(np.float64)
        gamma = cfg.mmd_gamma if cfg.mmd_gamma is not None else M.median_gamma(y, seed=cfg.seed)
        kyy = M.kernel_sum(y, y, gamma, block_bytes=cfg.block_bytes)
        kyy_paper = M.kernel_sum(y, y, 1.0, block_bytes=cfg.block_bytes)
        floor: dict[str, float] = {}
        other = data.indices(TRAIN if split == VALIDATION else VALIDATION)
        if len(other):
            o = np.sort(rng.choice(other, min(len(idx), len(other)), replace=False))
            yo = data.norm.normalize_y(data.y[o]).astype(np.float64)
            floor = {
                "mmd2": M.mmd2(yo, y, gamma, yy_sum=kyy, block_bytes=cfg.block_bytes),
                "mmd2_paper": M.mmd2(yo, y, 1.0, yy_sum=kyy_paper, block_bytes=cfg.block_bytes),
                "mivo": M.mivo(yo, y, block_bytes=cfg.block_bytes),
            }
        log.info("evaluation subset: %d %s samples, MMD gamma %.4g", len(idx), cfg.split, gamma)
        return cls(data.layout, data.norm, data.x[idx], y, float(gamma), kyy, kyy_paper, floor)


@dataclasses.dataclass
class RunResult:
    """Per-epoch metrics and losses of one run folder.

    Attributes:
        run_dir: the run folder; label: its name in plots and tables; model: the model kind.
        epochs: evaluated epochs; metrics: one dict per evaluated epoch (keys of METRICS and more).
        losses: the run's ``log.jsonl`` records.
    """

    run_dir: Path
    label: str
    model: str
    epochs: list[int]
    metrics: list[dict[str, float]]
    losses: list[dict[str, Any]]

    def final(self, epoch: int = 0) -> dict[str, float]:
        """Metrics of the last evaluated epoch (or of ``epoch`` if > 0), with its ``epoch``."""
        if epoch > 0:
            if epoch not in self.epochs:
                raise M.MetricError(f"{self.label}: epoch {epoch} was not evaluated (epochs {self.epochs})")
            i = self.epochs.index(epoch)
            return {"epoch": epoch, **self.metrics[i]}
        return {"epoch": self.epochs[-1], **self.metrics[-1]}

    def best(self) -> dict[str, dict[str, float]]:
        """Per metric, the lowest value over epochs and the epoch it was reached."""
        out = {}
        for key in self.metrics[0]:
            vals = [m[key] for m in self.metrics]
            i = int(np.nanargmin(vals))
            out[key] = {"value": vals[i], "epoch": self.epochs[i]}
        return out


def list_checkpoints(run_dir: str | Path) -> list[tuple[int, Path]]:
    """``(epoch, path)`` of every ``checkpoints/epoch_NNNN.safetensors`` in a run, by epoch."""
    run_dir = Path(run_dir)
    found = []
    for p in (run_dir / "checkpoints").glob("epoch_*.safetensors"):
        m = _EPOCH.search(p.name)
        if m:
            found.append((int(m.group(1)), p))
    if not found:
        raise CheckpointError(f"{run_dir}: no checkpoints/epoch_NNNN.safetensors found (is it a run folder?)")
    return sorted(found)


def select_checkpoints(run_dir: str | Path, every: int = 1) -> list[tuple[int, Path]]:
    """Every ``every``-th checkpoint of a run, always including the last."""
    ckpts = list_checkpoints(run_dir)
    return [c for i, c in enumerate(ckpts) if i % every == every - 1 or i == len(ckpts) - 1]


def read_losses(run_dir: str | Path) -> list[dict[str, Any]]:
    """The records of a run's ``log.jsonl`` (one JSON object a line); [] if there is none."""
    path = Path(run_dir) / "log.jsonl"
    if not path.exists():
        return []
    records = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if line.strip():
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError as exc:
                raise CheckpointError(f"{path}:{n}: not a JSON line ({exc.msg})") from exc
    return records


def run_label(run_dir: str | Path) -> tuple[str, str]:
    """``(label, model kind)`` of a run, the kind read from its ``config.json`` where it says."""
    run_dir = Path(run_dir)
    model = run_dir.name
    try:
        cfg = json.loads((run_dir / "config.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        cfg = {}
    for key in ("model", "generator", "kind", "architecture"):
        v = cfg.get(key)
        if isinstance(v, dict):
            v = v.get("kind") or v.get("name") or v.get("type")
        if isinstance(v, str):
            model = v
            break
    label = model if model == run_dir.name else f"{model} ({run_dir.name})"
    return label, model


def _default_loader(path: Path) -> tuple[Any, Layout, Normalization]:
    from artimo.policy.checkpoint import load_generator

    return load_generator(path)


def predict(generator: Any, x_norm: np.ndarray, cfg: EvaluateConfig, *, where: str = "generator") -> np.ndarray:
    """Normalized predictions ``(n, dy)`` of ``generator`` for normalized conditions ``(n, dx)``.

    Raises:
        MetricError: if the generator returns nothing, the wrong shape, or non-finite values.
    """
    import torch

    if hasattr(generator, "train"):
        generator.train(cfg.dropout)
    torch.manual_seed(cfg.seed)  # dropout masks
    noise = torch.Generator().manual_seed(cfg.seed)
    sample = cfg.latent == "sample" and int(getattr(generator, "latent_size", 0) or 0) > 0
    outs = []
    with torch.no_grad():
        for start in range(0, len(x_norm), cfg.batch_size):
            xb = torch.from_numpy(np.ascontiguousarray(x_norm[start : start + cfg.batch_size], dtype=np.float32))
            if sample:
                z = torch.randn(len(xb), generator.latent_size, generator=noise).to(next(generator.parameters()).device)
                yb = generator(xb.to(z.device), z)
            else:
                yb = generator(xb)
            yb = yb.detach().cpu().numpy() if hasattr(yb, "detach") else np.asarray(yb)
            outs.append(yb.astype(np.float64))
    if not outs or sum(len(o) for o in outs) == 0:
        raise M.MetricError(f"{where}: produced no predictions for {len(x_norm)} conditions")
    y = np.concatenate(outs)
    if y.ndim != 2 or len(y) != len(x_norm):
        raise M.MetricError(f"{where}: expected predictions of shape ({len(x_norm)}, dy), got {y.shape}")
    bad = ~np.isfinite(y)
    if bad.any():
        i, j = (int(v) for v in np.argwhere(bad)[0])
        raise M.MetricError(
            f"{where}: predictions hold {int(bad.sum())} non-finite values (first at sample {i}, channel {j}); "
            "the generator has diverged"
        )
    return y


def evaluate_checkpoint(
    path: str | Path, ref: EvalReference, cfg: EvaluateConfig, loader: GeneratorLoader | None = None
) -> dict[str, float]:
    """All metrics of one checkpoint against ``ref`` (see the module docstring for definitions)."""
    path = Path(path)
    generator, layout, norm = (loader or _default_loader)(path)
    ref.layout.check_compatible(layout, what=f"checkpoint {path}")
    y_model = predict(generator, norm.normalize_x(ref.x), cfg, where=str(path))
    if y_model.shape[1] != ref.layout.y.size:
        raise M.MetricError(f"{path}: predictions have {y_model.shape[1]} channels, the layout {ref.layout.y.size}")
    # into the dataset's normalization (the same statistics when the model was trained on this data)
    y = ref.norm.normalize_y(norm.denormalize_y(y_model.astype(np.float32))).astype(np.float64)
    paired = M.PairedScores.compute(y, ref.y, ref.layout)
    pose = ref.layout.y["pose"].slice
    std = ref.norm.y_std[pose].reshape(-1, 12)[:, :3]
    err = ((y[:, pose] - ref.y[:, pose]).reshape(len(y), -1, 12)[:, :, :3] * std) ** 2
    out = {
        "mmd2": M.mmd2(y, ref.y, ref.gamma, yy_sum=ref.kyy, block_bytes=cfg.block_bytes),
        "mivo": M.mivo(y, ref.y, block_bytes=cfg.block_bytes),
        "dtw": float(paired.dtw.mean()),
        "l2": float(paired.l2.mean()),
        "mmd2_paper": M.mmd2(y, ref.y, 1.0, yy_sum=ref.kyy_paper, block_bytes=cfg.block_bytes),
        "pose_err_cm": float(np.sqrt(err.sum(-1)).mean() * 100.0),
    }
    for name, part in paired.dtw_parts.items():
        out[f"dtw_{name}"] = float(part.mean())
    return out


def evaluate_run(
    run_dir: str | Path,
    ref: EvalReference,
    cfg: EvaluateConfig,
    loader: GeneratorLoader | None = None,
    on_checkpoint: Callable[[Path], None] | None = None,
) -> RunResult:
    """Evaluate every ``cfg.every``-th checkpoint of a run (and the last one)."""
    run_dir = Path(run_dir)
    chosen = select_checkpoints(run_dir, cfg.every)
    label, model = run_label(run_dir)
    epochs, rows = [], []
    for epoch, path in chosen:
        rows.append(evaluate_checkpoint(path, ref, cfg, loader))
        epochs.append(epoch)
        log.info("%s epoch %d: %s", label, epoch, {k: round(v, 4) for k, v in rows[-1].items()})
        if on_checkpoint:
            on_checkpoint(path)
    return RunResult(run_dir, label, model, epochs, rows, read_losses(run_dir))


def _savefig(fig: Any, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")


def plot_metrics(results: Sequence[RunResult], path: str | Path, ref: EvalReference | None = None) -> None:
    """Figure 6: MMD², MiVo, L2 and DTW against epoch, one line per run, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    for ax, key in zip(axes.flat, ("mivo", "mmd2", "l2", "dtw")):
        for r in results:
            ax.plot(r.epochs, [m[key] for m in r.metrics], marker="o" if len(r.epochs) < 15 else None, label=r.label)
        if ref is not None and key in ref.floor:
            ax.axhline(ref.floor[key], color="grey", ls="--", lw=1, label="real train vs val.")
        vals = [v for r in results for v in (m[key] for m in r.metrics) if np.isfinite(v) and v > 0]
        if vals and max(vals) / min(vals) > 100:
            ax.set_yscale("log")  # runs orders of magnitude apart: keep every line visible
        ax.set_title(METRICS[key] + (f" (γ={ref.gamma:.3g})" if key == "mmd2" and ref else ""))
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    fig.suptitle("Metrics per epoch on the validation subset (lower is better)")
    fig.tight_layout()
    _savefig(fig, Path(path))
    plt.close(fig)


#: The losses of Figure A1 where a run logs them (the trainer's names), else every key with "loss".
FIGURE_A1_LOSSES = ("loss_g", "loss_d", "val_loss_adv", "val_loss_d", "loss_mse", "val_mse")


def _loss_series(records: list[dict[str, Any]]) -> tuple[list[float], dict[str, list[float]]]:
    first = records[0] if records else {}
    keys = [k for k in FIGURE_A1_LOSSES if isinstance(first.get(k), (int, float))]
    if "loss_g" in keys:  # a GAN: G and D losses as in the paper (its validation MSE dwarfs them)
        keys = [k for k in keys if k in ("loss_g", "loss_d", "val_loss_adv", "val_loss_d")]
    if not keys:
        keys = [k for k, v in first.items() if isinstance(v, (int, float)) and "loss" in k]
    epochs = [float(r.get("epoch", i + 1)) for i, r in enumerate(records)]
    return epochs, {k: [float(r.get(k, math.nan)) for r in records] for k in keys}


def plot_losses(results: Sequence[RunResult], path: str | Path) -> None:
    """Figure A1: the loss curves of each run's ``log.jsonl`` (every key containing "loss"), as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = max(1, len(results))
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.5 * cols, 3.4 * rows), squeeze=False)
    for ax, r in zip(axes.flat, results):
        epochs, series = _loss_series(r.losses)
        for k, v in series.items():
            ax.plot(epochs, v, label=k)
        ax.set_title(r.label, fontsize=9)
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
        if series:
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "no log.jsonl losses", ha="center", transform=ax.transAxes)
    for ax in list(axes.flat)[len(results) :]:
        ax.axis("off")
    fig.suptitle("Training losses per epoch")
    fig.tight_layout()
    _savefig(fig, Path(path))
    plt.close(fig)


def metrics_table(
    results: Sequence[RunResult], which: Literal["final", "best"] = "final", epoch: int = 0
) -> tuple[str, dict]:
    """Table 1 as ``(markdown, json-ready dict)``: metrics as rows, runs as columns, best in bold.

    ``which="final"`` reports each run's last evaluated epoch, or ``epoch`` for all if > 0.
    """
    keys = list(METRICS) + [k for k in EXTRA_METRICS if all(k in r.metrics[0] for r in results)]
    labels = {**METRICS, **EXTRA_METRICS}
    cells: dict[str, dict[str, float]] = {}
    epochs: dict[str, dict[str, int]] = {}
    for r in results:
        if which == "final":
            f = r.final(epoch)
            cells[r.label] = {k: f[k] for k in keys}
            epochs[r.label] = {k: f["epoch"] for k in keys}
        else:
            b = r.best()
            cells[r.label] = {k: b[k]["value"] for k in keys}
            epochs[r.label] = {k: b[k]["epoch"] for k in keys}
    names = [r.label for r in results]
    lines = ["| metric | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for k in keys:
        vals = [cells[n][k] for n in names]
        lo = np.nanmin(vals)
        row = []
        for n, v in zip(names, vals):
            s = f"{v:.4g}" + (f" (ep {epochs[n][k]})" if which == "best" else "")
            row.append(f"**{s}**" if v == lo and len(names) > 1 else s)
        lines.append(f"| {labels[k]} | " + " | ".join(row) + " |")
    if which == "final":
        lines.append("| epoch | " + " | ".join(str(epochs[r.label][keys[0]]) for r in results) + " |")
    return "\n".join(lines) + "\n", {"which": which, "values": cells, "epochs": epochs}


def write_report(
    results: Sequence[RunResult],
    ref: EvalReference,
    cfg: EvaluateConfig,
    out_dir: str | Path,
    extra: dict[str, Any] | None = None,
) -> list[Path]:
    """Write ``figure6_metrics.png``, ``figureA1_losses.png``, ``table1_{final,best}.{md,json}`` and
    ``metrics.json`` (every epoch of every run, the floor, gamma and the config) to ``out_dir``."""
    from artimo.config import config_to_dict

    if not results:
        raise M.MetricError("no runs to report")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "figure6_metrics.png", out / "figureA1_losses.png"]
    plot_metrics(results, written[0], ref)
    plot_losses(results, written[1])
    for which in ("final", "best"):
        md, js = metrics_table(results, which, cfg.table_epoch if which == "final" else 0)  # type: ignore[arg-type]
        js["floor"] = ref.floor
        atomic_write_text(out / f"table1_{which}.md", md)
        atomic_write_json(out / f"table1_{which}.json", js)
        written += [out / f"table1_{which}.md", out / f"table1_{which}.json"]
    summary = {
        "config": config_to_dict(cfg),
        "samples": len(ref.y),
        "mmd_gamma": ref.gamma,
        "floor_real_train_vs_eval": ref.floor,
        "runs": [
            {"label": r.label, "model": r.model, "run_dir": str(r.run_dir), "epochs": r.epochs, "metrics": r.metrics}
            for r in results
        ],
        **(extra or {}),
    }
    atomic_write_json(out / "metrics.json", summary)
    written.append(out / "metrics.json")
    return written

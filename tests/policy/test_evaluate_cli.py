"""``artimo evaluate`` end to end on tiny runs of the real trainer (synthetic data, seconds)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from artimo.cli import main
from artimo.policy.data.dataset import save_dataset
from artimo.policy.models.discriminator import DiscriminatorConfig
from artimo.policy.models.moe import MoEConfig
from artimo.policy.models.registry import ModelConfig
from artimo.policy.models.regression import RegressionConfig
from artimo.policy.models.synthetic import synthetic_dataset, synthetic_layout
from artimo.policy.training.train import TrainConfig, train


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("evalcli")
    data = root / "data.npz"
    save_dataset(data, synthetic_dataset(256, synthetic_layout(joints=4, sensors=2, styles=2)))
    model = ModelConfig(
        moe=MoEConfig(experts=2, width=32, gate_hidden=16, latent=4),
        regression=RegressionConfig(experts=2, width=32, gate_hidden=16),
    )
    dirs = []
    for kind in ("moe", "regression"):
        cfg = TrainConfig(
            data=str(data), model=ModelConfig(**{**model.__dict__, "kind": kind}),
            discriminator=DiscriminatorConfig(experts=2, width=32), epochs=3, batch_size=64,
            plot=False, threads=1, device="cpu", compile=False,
        )
        train(cfg, root / kind, progress=False)
        dirs.append(root / kind)
    return root, data, dirs


def test_evaluate_command_writes_the_report(runs, capsys):
    root, data, dirs = runs
    out = root / "report"
    rc = main(["evaluate", *map(str, dirs), "--data", str(data), "--out", str(out), "--max-samples", "64"])
    assert rc == 0
    summary = json.loads((out / "metrics.json").read_text())
    assert [r["model"] for r in summary["runs"]] == ["moe", "regression"]
    assert all(r["epochs"] == [1, 2, 3] for r in summary["runs"])
    assert summary["command"].startswith("artimo evaluate ") and "--max-samples 64" in summary["command"]
    for r in summary["runs"]:
        for m in r["metrics"]:
            assert all(np.isfinite(v) for v in m.values()) and m["l2"] > 0 and m["dtw"] > 0
    md = (out / "table1_final.md").read_text()
    assert "| metric | moe | regression |" in md and "| MiVo |" in md
    assert (out / "figure6_metrics.png").stat().st_size > 10_000
    assert (out / "figureA1_losses.png").stat().st_size > 10_000
    # the same seed gives the same numbers
    rc = main(["evaluate", str(dirs[0]), "--data", str(data), "--out", str(root / "again"), "--max-samples", "64"])
    again = json.loads((root / "again" / "metrics.json").read_text())
    assert again["runs"][0]["metrics"] == summary["runs"][0]["metrics"]


def test_evaluate_refuses_another_layout(runs, tmp_path, capsys):
    _, _, dirs = runs
    other = tmp_path / "other.npz"
    save_dataset(other, synthetic_dataset(128, synthetic_layout(joints=5, sensors=2, styles=2)))
    rc = main(["evaluate", str(dirs[0]), "--data", str(other), "--out", str(tmp_path / "r")])
    assert rc == 1
    err = capsys.readouterr().err
    assert "layout does not match the data" in err and "epoch_0001" in err
    assert not (tmp_path / "r" / "metrics.json").exists()


def test_evaluate_quality_report(tmp_path):
    from _evaluate_synth import make_styled_dataset

    data = tmp_path / "styled.npz"
    save_dataset(data, make_styled_dataset(takes_per_style=6, frames=120))
    model = ModelConfig(kind="regression", regression=RegressionConfig(experts=2, width=32, gate_hidden=16))
    train(TrainConfig(data=str(data), model=model, epochs=1, batch_size=64, plot=False, threads=1, device="cpu",
                      compile=False),
          tmp_path / "reg", progress=False)
    out = tmp_path / "report"
    rc = main(["evaluate", str(tmp_path / "reg"), "--data", str(data), "--out", str(out), "--max-samples", "64",
               "--quality", "--clips", "2", "--clip-seconds", "2", "--seeds", "2"])
    assert rc == 0
    q = json.loads((out / "quality.json").read_text())
    (label,) = q["models"]
    assert label == "regression (reg) ep 1"
    m = q["models"][label]
    assert set(m["style_accuracy_requested"]) == {"happy", "angry"}
    assert m["quality"]["clips"] == 2 and np.isfinite(m["quality"]["jitter_jerk"])
    assert q["real"]["style_accuracy"]["happy"] > 0.8  # the classifier recognises the real takes
    assert (out / "style_classifier.safetensors").exists()
    assert "| foot skating (mm/frame in contact) |" in (out / "quality.md").read_text()
    assert "--quality --clips 2" in json.loads((out / "metrics.json").read_text())["command"]
    # the style fidelity needs a character with hands, hips and shoulders: this layout has none, so it is
    # skipped with the reason, in the JSON and the Markdown
    why = q["style_fidelity"][label]["skipped"]
    assert "does not fit the model" in why and "state joints" in why
    assert f"## Style fidelity: {label}\n\nSkipped: " in (out / "quality.md").read_text()

"""Tests of the shared core: configs round-trip through JSON, atomic writes leave nothing half-written."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

import numpy as np
import pytest

from artimo.atomic import atomic_path, atomic_write_text
from artimo.config import config_from_dict, config_to_dict, load_config, save_config
from artimo.errors import ArtimoError, BVHError, ConfigError, ServoError, check_finite, check_shape


@dataclasses.dataclass(frozen=True)
class Inner:
    gain: float = 1.5
    names: tuple[str, ...] = ("a", "b")


@dataclasses.dataclass(frozen=True)
class Outer:
    inner: Inner = Inner()
    mode: Literal["fast", "slow"] = "fast"
    out: Path | None = None
    steps: int = 3


def test_config_round_trip(tmp_path: Path) -> None:
    cfg = Outer(inner=Inner(gain=2.0, names=("x",)), mode="slow", out=Path("/tmp/x"), steps=7)
    save_config(tmp_path / "c.json", cfg)
    assert load_config(Outer, tmp_path / "c.json") == cfg
    assert config_to_dict(cfg)["inner"] == {"gain": 2.0, "names": ["x"]}


def test_config_rejects_unknown_and_wrong_types() -> None:
    with pytest.raises(ConfigError, match="unknown keys"):
        config_from_dict(Outer, {"stepz": 1})
    with pytest.raises(ConfigError, match=r"config\.steps: expected an integer"):
        config_from_dict(Outer, {"steps": "3"})
    with pytest.raises(ConfigError, match="expected one of"):
        config_from_dict(Outer, {"mode": "medium"})


def test_atomic_write_keeps_old_file_on_error(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    atomic_write_text(target, "old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash mid-write")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_error_messages_name_the_place() -> None:
    assert str(BVHError("bad value", "a.bvh", 12)) == "a.bvh:12: bad value"
    assert str(ServoError("no reply", servo_id=3, joint="r_knee")) == "joint 'r_knee' / servo ID 3: no reply"
    assert issubclass(BVHError, ArtimoError) and issubclass(ServoError, ArtimoError)
    with pytest.raises(ArtimoError, match=r"expected shape \(\*, 3\), got \(4, 2\)"):
        check_shape("positions", np.zeros((4, 2)), (None, 3))
    with pytest.raises(ArtimoError, match=r"index \(1, 0\)"):
        check_finite("x", np.array([[0.0, 1.0], [np.nan, 2.0]]))

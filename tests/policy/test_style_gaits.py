"""Per-style walking / running speeds and turn rates (issue 22), and the stick that follows them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from artimo.control.command import Control, ControlConfig, resolve_control
from artimo.errors import ConfigError, DatasetError
from artimo.policy.data.style_gaits import StyleGait, content_gait, gaits_from_json, gaits_to_json, measure_style_gaits

FPS = 30.0


def _take(speed: float, frames: int, yaw_deg_s: float = 0.0, edge_speed: float = 0.0) -> np.ndarray:
    """Root updates (dx, dyaw, dz) per frame: ``speed`` m/s along z, ``edge_speed`` in the first and last second."""
    ru = np.zeros((frames, 3))
    ru[:, 2] = speed / FPS
    ru[:30, 2] = ru[-30:, 2] = edge_speed / FPS
    ru[:, 1] = math.radians(yaw_deg_s) / FPS
    return ru


def test_each_styles_speeds_and_turn_rate_are_measured_without_the_ends_and_the_mirrors():
    takes = [("a", "walk", _take(1.0, 150)), ("a", "run", _take(3.0, 150)),
             ("a", "walk-turn-left", _take(0.9, 150, 30)), ("b", "walk", _take(0.5, 150, edge_speed=4.0))]
    ru, take, frame, mirrored = [], [], [], []
    for i, (_, _, r) in enumerate(takes):
        for m in (False, True):  # a mirrored copy with a nonsense speed must not count
            ru.append(r if not m else r * 10)
            take.append(np.full(len(r), i))
            frame.append(np.arange(len(r)))
            mirrored.append(np.full(len(r), m))
    gaits = measure_style_gaits(np.concatenate(ru), np.concatenate(take), np.concatenate(frame),
                                np.concatenate(mirrored), [t[0] for t in takes], [t[1] for t in takes], FPS)
    a, b = gaits
    assert a.style == "a" and b.style == "b"
    # a's straight walk: 90 frames at 1.0 m/s (frames 30..119 of 0..149); its turning walk (0.9) is not
    # what a full stick forward asks for
    assert a.walk == pytest.approx(1.0) and a.walk_p10 == pytest.approx(1.0) and a.walk_p90 == pytest.approx(1.0)
    assert a.walk_samples == 90 and a.run == pytest.approx(3.0) and a.run_samples == 90
    assert a.turn_deg_s == pytest.approx(30.0)
    assert b.walk == pytest.approx(0.5) and b.walk_p90 == pytest.approx(0.5)  # the 4 m/s ends are trimmed
    assert b.run is None and b.run_samples == 0 and b.turn_deg_s is None
    # a style with turning walks only: its walking speed comes from them
    only = measure_style_gaits(_take(0.9, 150, 30), np.zeros(150, int), np.arange(150), np.zeros(150, bool), ["c"],
                               ["walk-turn-right"], FPS)[0]
    assert only.walk == pytest.approx(0.9) and only.turn_deg_s == pytest.approx(30.0)


def test_content_labels_name_their_gait():
    assert [content_gait(c) for c in ("walk", "walk-turn-left", "run", "FR", "SW", "TR2", "ID", "")] == [
        "walk", "walk", "run", "run", "walk", "walk", None, None]


def test_gaits_round_trip_and_bad_entries_are_named():
    g = (StyleGait("elderly", 0.8, 0.7, 0.9, 2.0, 1.8, 2.2, 25.0, 100, 50),)
    assert gaits_from_json(gaits_to_json(g)) == g
    with pytest.raises(DatasetError, match=r"style_gaits\[0\]\.walk: expected a finite number"):
        gaits_from_json([{"style": "x", "walk": -1.0}])
    with pytest.raises(DatasetError, match=r"style_gaits\[0\]: unknown keys \['speed'\]"):
        gaits_from_json([{"style": "x", "speed": 1.0}])


def test_the_layout_carries_the_gaits_and_reads_layouts_without_them(tmp_path):
    import dataclasses
    import json

    from _controller_oracle import tiny_checkpoint

    from artimo.policy.data.layout import Layout
    from artimo.policy.models.checkpoint import read_checkpoint

    layout = read_checkpoint(tiny_checkpoint(tmp_path)).layout
    assert layout.style_gaits == ()  # a checkpoint made before the gaits
    gaits = (StyleGait(layout.styles[0], 0.8, 0.7, 0.9, None, None, None, None, 10, 0),)
    with_gaits = dataclasses.replace(layout, style_gaits=gaits)
    text = with_gaits.to_json()
    assert Layout.from_json(text) == with_gaits
    assert "style_gaits" not in json.loads(layout.to_json())


def test_a_full_stick_moves_at_the_asked_styles_speed():
    cfg = ControlConfig(style_speeds=(("elderly", 0.8, 1.9), ("active", 1.5, 3.2)))
    walk = resolve_control(Control(stick=(0.0, 1.0), styles={"elderly": 1.0}), ("active", "elderly", "normal"), cfg)
    assert walk.speed == pytest.approx(0.8)
    run = resolve_control(Control(stick=(0.0, 0.5), run=True, styles={"active": 1.0}), ("active", "elderly"), cfg)
    assert run.speed == pytest.approx(1.6)
    mix = resolve_control(Control(stick=(0.0, 1.0), styles={"elderly": 0.25, "active": 0.75}), ("active", "elderly"),
                          cfg)
    assert mix.speed == pytest.approx(0.25 * 0.8 + 0.75 * 1.5)
    other = resolve_control(Control(stick=(0.0, 1.0), styles={"normal": 1.0}), ("elderly", "normal"), cfg)
    assert other.speed == pytest.approx(1.2)  # not in the table: the default walk speed
    given = resolve_control(Control(velocity=(0.0, 2.0), styles={"elderly": 1.0}), ("elderly",), cfg)
    assert given.speed == pytest.approx(2.0)  # a velocity in m/s is taken as given
    with pytest.raises(ConfigError, match="style_speeds"):
        ControlConfig(style_speeds=(("x", 2.0, 1.0),))


def test_the_controller_takes_the_speeds_from_the_checkpoints_gaits(tmp_path):
    import dataclasses

    from _controller_oracle import tiny_checkpoint

    from artimo.policy.models.checkpoint import read_checkpoint
    from artimo.policy.runtime.controller import with_style_speeds
    from artimo.policy.runtime.controller_config import ControllerConfig

    layout = read_checkpoint(tiny_checkpoint(tmp_path)).layout
    s0, s1 = layout.styles[:2]
    layout = dataclasses.replace(layout, style_gaits=(StyleGait(s0, 0.8, 0.7, 0.9, None, None, None, None),
                                                      StyleGait(s1, 1.5, 1.3, 1.7, 3.1, 2.9, 3.3, 20.0)))
    cfg = with_style_speeds(ControllerConfig(), layout)
    # the default style (normal) keeps 1.2 / 2.8 m/s; s0 walks 0.8 / 1.5 of it, and has no runs: the
    # default run speed; a style without gaits ("tired") is not in the table (the default speeds)
    assert s1 == "normal" and len(layout.styles) == 3
    assert cfg.control.style_speeds == ((s0, 0.64, 2.8), (s1, 1.2, 2.8))
    assert with_style_speeds(ControllerConfig(style_speeds=False), layout).control.style_speeds == ()
    given = ControllerConfig(control=ControlConfig(style_speeds=((s0, 1.0, 2.0),)))
    assert with_style_speeds(given, layout) == given  # speeds given by the user win


def _shipped_controller():
    from artimo.policy.runtime.generate import GenerateConfig, default_checkpoint, load_controller

    if not default_checkpoint().exists():
        pytest.fail(f"the shipped model is missing at {default_checkpoint()}")
    return load_controller(GenerateConfig())


def test_the_shipped_models_gaits_match_the_capture_measured_independently(bandai_dir):
    # the table in the shipped checkpoint against the raw takes: the hips' horizontal speed over 1 s
    # windows in the middle of a few straight walks per style, read with the BVH reader, not the features
    from artimo.motion import read_bvh

    gaits = {g.style: g for g in _shipped_controller().layout.style_gaits}
    assert set(gaits) == {"active", "elderly", "exhausted", "feminine", "masculine", "normal", "youthful"}
    for style in ("elderly", "normal", "active"):
        speeds = []
        for path in sorted((bandai_dir / "data").glob(f"dataset-2_walk_{style}_*.bvh"))[:6]:
            m = read_bvh(path)
            _, p = m.global_transforms()
            hips = p[:, m.skeleton.index("Hips")][:, [0, 2]]
            w = round(m.fps)
            speeds += list(np.linalg.norm(hips[2 * w :: w][1:] - hips[2 * w :: w][:-1], axis=1)[:-1])
        measured = float(np.median(speeds))
        assert measured == pytest.approx(gaits[style].walk, rel=0.15), (style, measured, gaits[style].walk)
    assert gaits["elderly"].walk < gaits["normal"].walk < gaits["active"].walk
    assert gaits["elderly"].run < gaits["normal"].run < gaits["active"].run


def test_the_shipped_model_walks_each_style_at_its_own_speed():
    # issue 22: every style walked at about 1.2-1.3 m/s (elderly 1.31 m/s at 156 steps/min; real elderly
    # 0.78-0.88 m/s at 120-129); with the per-style stick, a full stick is normal's 1.2 m/s times the
    # style's speed over normal's in the data
    ctl = _shipped_controller()
    gaits = {g.style: g for g in ctl.layout.style_gaits}
    table = {name: walk for name, walk, _ in ctl.config.control.style_speeds}
    assert table["normal"] == pytest.approx(1.2)
    assert table["elderly"] == pytest.approx(1.2 * gaits["elderly"].walk / gaits["normal"].walk, abs=1e-3)
    for style in ("elderly", "active"):
        ctl.reset()
        roots = []
        for _ in range(240):
            ctl.step(Control(stick=(0.0, 1.0), styles={style: 1.0}))
            roots.append(ctl.root.copy())
        r = np.array(roots)[120:]  # the last 4 s
        speed = float(np.linalg.norm(r[-1, [0, 2]] - r[0, [0, 2]]) / ((len(r) - 1) / ctl.fps))
        assert speed == pytest.approx(table[style], rel=0.2), (style, speed, table[style])

"""Style mixing by blending the network's outputs (``ControllerConfig.style_mixing="outputs"``): the blend is the
weighted blend of the single-style outputs, a pure style is the labels path bit for bit, a blend moves a
statistic monotonically, the frame graph refuses it, and the batched networks match single calls."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import torch
from _controller_oracle import STYLES, character_and_layout, identity_norm, oracle_network

from artimo.control.command import Control
from artimo.errors import ControlError
from artimo.policy.data.features import split_y
from artimo.policy.models.registry import ModelConfig, build_generator
from artimo.policy.models.transformer import TransformerConfig
from artimo.policy.runtime.controller import Controller, ControllerConfig
from artimo.policy.runtime.frame_graph import ControllerFrame
from artimo.policy.runtime.generate import TorchNetwork


@pytest.fixture(scope="module")
def setup():
    return character_and_layout()


@pytest.fixture(scope="module")
def small_model(setup):
    _, lay = setup
    torch.manual_seed(3)
    g = build_generator(ModelConfig(transformer=TransformerConfig(blocks=1, width=32, dense_layers=2)), lay)
    with torch.no_grad():
        for prm in g.parameters():
            prm.mul_(0.05)  # outputs near the (identity) mean: a plausible pose
    return g


def make(setup, net, mixing: str) -> Controller:
    ch, lay = setup
    return Controller(net, lay, identity_norm(lay), ch, ControllerConfig(style_mixing=mixing))  # type: ignore[arg-type]


def one_hot_rows(x: np.ndarray, lay, styles: list[int]) -> np.ndarray:
    """``x (dx,)`` once per style with that style's one-hot label on every key (an independent rebuild)."""
    act = lay.x["actions"]
    a = act.size // lay.keys
    rows = []
    for s in styles:
        r = x.copy()
        keys = r[act.start : act.stop].reshape(lay.keys, a)  # a view
        keys[:, 5:] = 0.0
        keys[:, 5 + s] = 1.0
        rows.append(r)
    return np.stack(rows)


def test_outputs_mix_is_the_weighted_blend_of_the_single_style_outputs(setup, small_model):
    _, lay = setup
    single = TorchNetwork(small_model, jit=False)
    calls: list[np.ndarray] = []

    def spy(x):
        calls.append(np.array(x, copy=True))
        return single(x)

    ctl = make(setup, spy, "outputs")
    mix = Control(stick=(0.0, 1.0), styles={"happy": 0.25, "tired": 0.5})  # weights normalized: 1/3, 2/3
    for _ in range(12):
        ctl.step(Control(stick=(0.0, 1.0), styles={"normal": 1.0}))
    for _ in range(5):
        before = copy.deepcopy(ctl)
        calls.clear()
        ctl.step(mix)
        assert len(calls) == 1 and calls[0].shape == (2, lay.x.size)  # one batched call, a row per style
        # the rows: the labels path's condition with each style's one-hot label on every key
        spy_x: list[np.ndarray] = []
        ref = copy.deepcopy(before)
        ref.config = dataclasses.replace(ref.config, style_mixing="labels")
        ref.network = lambda x, seen=spy_x: (seen.append(np.array(x, copy=True)), single(x))[1]
        ref.step(mix)
        rows = one_hot_rows(spy_x[0], lay, [STYLES.index("happy"), STYLES.index("tired")])
        np.testing.assert_allclose(calls[0], rows, atol=1e-6)
        # the blend, each style's output computed alone (batch 1)
        y = (np.stack([single(r) for r in rows]).astype(np.float64).T @ [1 / 3, 2 / 3]).astype(np.float32)
        # reading that blend as the one output gives the outputs-mixed frame
        blended = copy.deepcopy(before)
        blended.config = dataclasses.replace(blended.config, style_mixing="labels")
        blended.network = lambda x, y=y: y
        want = blended.step(mix)
        np.testing.assert_allclose(ctl.pos, want.positions, atol=1e-5)
        np.testing.assert_allclose(ctl.root, want.root_position, atol=1e-6)


def test_a_pure_style_is_the_labels_path_bit_for_bit(setup, small_model):
    net = TorchNetwork(small_model)
    script = ([Control(stick=(0.0, 1.0), styles={"tired": 1.0})] * 20 + [Control(stick=(0.5, 0.5))] * 10
              + [Control(stick=(0.0, 1.0), styles={"happy": 1.0, "tired": 0.0})] * 10)
    a = make(setup, net, "labels").run(script)
    b = make(setup, TorchNetwork(small_model), "outputs").run(script)
    for name in ("positions", "root_position", "local", "contacts"):
        np.testing.assert_array_equal(a.array(name), b.array(name))


def test_blending_moves_a_statistic_monotonically(setup):
    """A synthetic network whose style ``tired`` adds a forward step the others do not: the walking speed of a
    mix is the weighted blend of the parents', for every weight, hence between them and monotonic."""
    _, lay = setup
    oracle = oracle_network(lay)
    act = lay.x["actions"]
    a = act.size // lay.keys
    tired = 5 + STYLES.index("tired")
    bias = 0.01  # m/frame for a pure "tired"

    def net(x):
        x = np.asarray(x)
        if x.ndim == 2:
            return np.stack([net(r) for r in x])
        y = oracle(x)
        w = x[act.start : act.stop].reshape(lay.keys, a)[lay.pivot, tired]  # the pivot key's label
        y[lay.y["root_update"].start + 2] += bias * w
        return y

    speeds = []
    for w in (0.0, 0.25, 0.5, 0.75, 1.0):
        styles = {"normal": 1.0 - w, "tired": w}
        ro = make(setup, net, "outputs").run([Control(stick=(0.0, 1.0), styles=styles)] * 90)
        r = ro.array("root_position")
        speeds.append(np.linalg.norm(r[-1] - r[-31]) / 1.0)
    speeds_a = np.array(speeds)
    assert np.all(np.diff(speeds_a) > 0)  # monotonic
    gap = speeds_a[-1] - speeds_a[0]
    np.testing.assert_allclose(speeds_a[1:-1], speeds_a[0] + gap * np.array([0.25, 0.5, 0.75]), rtol=0,
                               atol=0.01 * gap)  # linear in the weight
    assert speeds_a[-1] - speeds_a[0] > 0.5 * bias * 30  # the parents differ (by most of the bias at 30 fps)


def test_invalid_options_and_the_frame_graph_are_refused(setup, small_model):
    with pytest.raises(ControlError, match=r"style_mixing must be one of \['labels', 'outputs'\], got 'weights'"):
        ControllerConfig(style_mixing="weights")  # type: ignore[arg-type]
    ctl = make(setup, TorchNetwork(small_model), "outputs")
    with pytest.raises(ControlError, match=r"frame graph .* labels only; .*style_mixing='outputs'"):
        ControllerFrame(ctl, small_model)
    _, lay = setup

    oracle = oracle_network(lay)

    def unbatched(x):  # a network that ignores the batch: one row back
        return oracle(np.asarray(x).reshape(-1, lay.x.size)[0])

    bad = make(setup, unbatched, "outputs")
    bad.step(Control(styles={"happy": 1.0}))  # a pure style: one row, fine
    with pytest.raises(ControlError, match=r"frame 1: the network returned shape \(\d+,\)"):
        bad.step(Control(styles={"happy": 0.5, "tired": 0.5}))
    assert bad.frame == 1  # nothing of the bad frame applied


def test_batched_torch_network_rows_equal_single_calls(setup, small_model):
    _, lay = setup
    x = np.random.default_rng(0).standard_normal((3, lay.x.size)).astype(np.float32)
    for jit in (False, True):
        net = TorchNetwork(small_model, jit=jit)
        batch = net(x)
        assert batch.shape == (3, lay.y.size)
        np.testing.assert_allclose(batch, np.stack([net(r) for r in x]), atol=1e-5)
        assert net(x[0]).shape == (lay.y.size,)
    assert split_y(batch[0].astype(np.float64), lay).pose.shape[-1] > 0

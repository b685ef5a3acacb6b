"""Style mixing by blending the network's outputs (``style_mixing="outputs"``) or time-warped pure-style rollouts
(``"rollouts"``): a blend is the weighted blend of the single styles' outputs or poses computed independently,
a pure style is the labels path bit for bit, a blend moves a statistic monotonically, the rollouts stay in
phase at the blended rate, the frame graph refuses both, and the batched networks match single calls."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import torch
from _controller_oracle import STYLES, character_and_layout, identity_norm, oracle_network

from artimo.control.command import Control
from artimo.errors import ControlError
from artimo.motion import forward_kinematics
from artimo.policy.data.features import split_y
from artimo.policy.models.registry import ModelConfig, build_generator
from artimo.policy.models.transformer import TransformerConfig
from artimo.policy.runtime.controller import Controller, ControllerConfig
from artimo.policy.runtime.frame_graph import ControllerFrame
from artimo.policy.runtime.generate import TorchNetwork
from artimo.policy.runtime.onnx_export import OnnxNetwork, export_onnx_model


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


@pytest.mark.parametrize("mixing", ["outputs", "rollouts"])
def test_a_pure_style_is_the_labels_path_bit_for_bit(setup, small_model, mixing):
    net = TorchNetwork(small_model)
    script = ([Control(stick=(0.0, 1.0), styles={"tired": 1.0})] * 20 + [Control(stick=(0.5, 0.5))] * 10
              + [Control(stick=(0.0, 1.0), styles={"happy": 1.0, "tired": 0.0})] * 10)
    a = make(setup, net, "labels").run(script)
    b = make(setup, TorchNetwork(small_model), mixing).run(script)
    for name in ("positions", "root_position", "local", "contacts"):
        np.testing.assert_array_equal(a.array(name), b.array(name))


@pytest.mark.parametrize("mixing", ["outputs", "rollouts"])
def test_blending_moves_a_statistic_monotonically(setup, mixing):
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
        ro = make(setup, net, mixing).run([Control(stick=(0.0, 1.0), styles=styles)] * 90)
        r = ro.array("root_position")
        speeds.append(np.linalg.norm(r[-1] - r[-31]) / 1.0)
    speeds_a = np.array(speeds)
    assert np.all(np.diff(speeds_a) > 0)  # monotonic
    gap = speeds_a[-1] - speeds_a[0]
    np.testing.assert_allclose(speeds_a[1:-1], speeds_a[0] + gap * np.array([0.25, 0.5, 0.75]), rtol=0,
                               atol=0.01 * gap)  # linear in the weight
    assert speeds_a[-1] - speeds_a[0] > 0.5 * bias * 30  # the parents differ (by most of the bias at 30 fps)


def test_invalid_options_and_the_frame_graph_are_refused(setup, small_model):
    with pytest.raises(ControlError, match=r"style_mixing must be one of \['labels', 'outputs', 'rollouts'\], got 'w'"):
        ControllerConfig(style_mixing="w")  # type: ignore[arg-type]
    for mixing in ("outputs", "rollouts"):
        ctl = make(setup, TorchNetwork(small_model), mixing)
        with pytest.raises(ControlError, match=rf"frame graph .* labels only; .*style_mixing='{mixing}'"):
            ControllerFrame(ctl, small_model)
    ControllerFrame(make(setup, TorchNetwork(small_model), "labels"), small_model)  # labels: fine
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


def test_batched_onnx_network_rows_equal_single_calls(setup, small_model, tmp_path):
    _, lay = setup
    path = export_onnx_model(small_model, lay, identity_norm(lay), tmp_path / "g.onnx", normalized=True)
    net = OnnxNetwork(path)
    x = np.random.default_rng(1).standard_normal((2, lay.x.size)).astype(np.float32)
    batch = net(x)
    assert batch.shape == (2, lay.y.size) and net(x[1]).shape == (lay.y.size,)
    np.testing.assert_allclose(batch, np.stack([net(r) for r in x]), atol=1e-5)
    np.testing.assert_allclose(batch, TorchNetwork(small_model, jit=False)(x), atol=1e-5)


def _style_rate_network(lay, slow: float, fast: float):
    """The oracle, its phases advancing ``slow + (fast - slow) * w_tired`` cycles per frame (the pivot's label)."""
    act = lay.x["actions"]
    a = act.size // lay.keys
    tired = 5 + STYLES.index("tired")
    nets = {}

    def net(x):
        x = np.asarray(x)
        if x.ndim == 2:
            return np.stack([net(r) for r in x])
        w = round(float(x[act.start : act.stop].reshape(lay.keys, a)[lay.pivot, tired]), 3)
        if w not in nets:
            nets[w] = oracle_network(lay, phase_step=slow + (fast - slow) * w)
        return nets[w](x)

    return net


def test_rollouts_are_the_pure_rollouts_blended_and_stay_in_phase_at_the_blended_rate(setup):
    ch, lay = setup
    # equal phase rates: each rollout is exactly its pure style's controller, frame for frame
    net = _style_rate_network(lay, 1 / 30, 1 / 30)
    walk = Control(stick=(0.0, 1.0), heading=0.0)
    mix = dataclasses.replace(walk, styles={"happy": 0.75, "tired": 0.25})
    ctl = make(setup, net, "rollouts")
    pure = {s: make(setup, net, "labels") for s in ("happy", "tired")}
    for _ in range(40):
        got = ctl.step(mix)
        p = {s: c.step(dataclasses.replace(walk, styles={s: 1.0})) for s, c in pure.items()}
        r0 = ctl.body.start_pos[0] * np.array([1, 0, 1])
        want_root = r0 + 0.75 * (p["happy"].root_position - r0) + 0.25 * (p["tired"].root_position - r0)
        np.testing.assert_allclose(got.root_position, want_root, atol=1e-9)
        rel = {s: pure[s].pos[0] - pure[s].root for s in pure}  # the hips, relative to the root (same yaw)
        np.testing.assert_allclose(ctl.pos[0] - ctl.root, 0.75 * rel["happy"] + 0.25 * rel["tired"], atol=1e-9)
    # different rates: each rollout's clock runs at blend / own rate, and their phases stay together
    slow, fast = 1 / 30, 1.5 / 30
    ctl = make(setup, _style_rate_network(lay, slow, fast), "rollouts")
    frames = 150
    for _ in range(frames):
        ctl.step(dataclasses.replace(walk, styles={"normal": 0.5, "tired": 0.5}))
    blend = ctl._blend
    assert blend is not None
    r_normal, r_tired = blend.rollouts
    f = 0.5 * slow + 0.5 * fast
    assert r_normal.tau / frames == pytest.approx(f / slow, rel=0.02)  # the slow style runs ahead in its time
    assert r_tired.tau / frames == pytest.approx(f / fast, rel=0.02)
    lag = np.mod(r_normal.ctl.phi[0] - r_tired.ctl.phi[0] + 0.5, 1.0) - 0.5
    assert np.abs(lag).max() < 0.05  # cycles: in phase
    # the mix ends: the controller goes on from the blended pose, the root without a jump
    before = ctl.root.copy()
    after = ctl.step(dataclasses.replace(walk, styles={"tired": 1.0}))
    assert ctl._blend is None
    assert np.linalg.norm(after.root_position - before) < 0.1  # one frame of walking, no teleport
    ro = ctl.run([dataclasses.replace(walk, styles={"tired": 1.0})] * 30)
    assert np.isfinite(ro.array("positions")).all()


def test_rollouts_of_a_real_model_keep_bone_lengths_and_blend_the_hands(setup, small_model):
    """Two styles of a small random model: the mix's pose keeps every bone's length (its hands and ankles
    where the blend puts them, elbows and knees placed by two-bone IK), and its motion matches the BVH."""
    ch, lay = setup
    ctl = make(setup, TorchNetwork(small_model), "rollouts")
    ro = ctl.run([Control(stick=(0.0, 1.0), styles={"happy": 0.6, "tired": 0.4})] * 40)
    pos = ro.array("positions")
    js = list(ch.state_joints())
    parents = ch.skeleton.parents
    kids = js[1:]
    idx = {j: i for i, j in enumerate(js)}
    lengths = np.linalg.norm(pos[:, [idx[j] for j in kids]] - pos[:, [idx[parents[j]] for j in kids]], axis=-1)
    np.testing.assert_allclose(lengths, np.linalg.norm(ch.translations[kids], axis=-1)[None].repeat(len(pos), 0),
                               atol=1e-9)
    _, fk = forward_kinematics(ch.skeleton, ro.motion().rotations, ro.motion().translations)
    np.testing.assert_allclose(fk[:, js], pos, atol=1e-9)
    blend = ctl._blend
    assert blend is not None and len(blend.limbs) == 4  # both hands, both ankles

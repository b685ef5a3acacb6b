"""Many characters, one call per frame: :class:`CrowdController` runs :class:`ControllerFrame` for all of them.

Each frame the controls of the ``N`` characters are resolved and packed (``control (N, 8 + S)``,
:data:`~artimo.policy.runtime.frame_graph.CONTROL_FIELDS`), and one call of the frame graph, in
onnxruntime (:class:`OnnxFrame`, the exported graph of :mod:`controller_export`) or in torch
(:class:`TorchFrame`), advances every character's packed state. Each character has its own
control, style mix and seed (the per-frame latent draws of latent models; the transformer has no
latent and is deterministic, so its seeds change nothing). A character that becomes non-finite
stops the crowd with :class:`~artimo.errors.ControlError` naming it, and nothing of that frame is
applied, as in :meth:`Controller.step <artimo.policy.runtime.controller.Controller.step>`.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from artimo.control.command import Control, resolve_control
from artimo.control.script import ControlScript
from artimo.errors import ControlError
from artimo.policy.runtime.command_ramp import ramp_packed
from artimo.policy.runtime.controller import Controller
from artimo.policy.runtime.frame_graph import ControllerFrame
from artimo.policy.runtime.frame_state import StateLayout
from artimo.policy.runtime.pose import Pose, Rollout

if TYPE_CHECKING:
    from artimo.policy.runtime.generate import GenerateConfig

__all__ = ["CrowdController", "CrowdPoses", "FrameRunner", "OnnxFrame", "TorchFrame", "check_controller_parity",
           "load_crowd", "pack_controls"]

log = logging.getLogger(__name__)

#: ``(state (N, S) float64, control (N, 8 + S) float64, z (N, latent) float32 or None)`` -> outputs
#: ``next_state, local, translations, contacts, x, y, ok`` (see :mod:`frame_graph`).
FrameRunner = Callable[[np.ndarray, np.ndarray, "np.ndarray | None"], tuple[np.ndarray, ...]]


class TorchFrame:
    """The frame module run by PyTorch (``inference_mode``)."""

    def __init__(self, frame: ControllerFrame) -> None:
        self.frame = frame.eval()

    def __call__(self, state: np.ndarray, control: np.ndarray, z: np.ndarray | None) -> tuple[np.ndarray, ...]:
        with torch.inference_mode():
            zt = None if z is None else torch.from_numpy(z)
            out = self.frame(torch.from_numpy(state), torch.from_numpy(control), zt)
        return tuple(o.numpy() for o in out)


class OnnxFrame:
    """An exported frame graph (:func:`~artimo.policy.runtime.controller_export.export_controller_onnx`) in onnxruntime.

    Args:
        path: the ``.onnx`` file (or its bytes).
        threads: intra-op threads (1: the real-time setting).
    """

    def __init__(self, path, threads: int = 1) -> None:
        from artimo.policy.runtime.onnx_export import _session

        self.session = _session(path, threads)
        inputs = {i.name: i for i in self.session.get_inputs()}
        self.latent = int(inputs["z"].shape[1]) if "z" in inputs else 0  # latent size (0: none)

    def __call__(self, state: np.ndarray, control: np.ndarray, z: np.ndarray | None) -> tuple[np.ndarray, ...]:
        feed = {"state": state, "control": control}
        if self.latent:
            if z is None:
                raise ControlError("crowd: the graph of a latent model needs z (N, latent) each frame")
            feed["z"] = z
        return tuple(self.session.run(None, feed))


def pack_controls(controls: Sequence[Control], controller: Controller) -> np.ndarray:
    """``(N, 8 + S)`` float64 resolved controls (a control without styles gets the default style)."""
    styles = controller.styles
    out = np.zeros((len(controls), 8 + len(styles)))
    for i, control in enumerate(controls):
        if not control.styles:
            control = dataclasses.replace(control, styles={controller.default_style: 1.0})
        cmd = resolve_control(control, styles, controller.config.control)
        row = out[i]
        row[0:3], row[3] = cmd.velocity, cmd.speed
        if cmd.facing is not None:
            row[4:7], row[7] = cmd.facing, 1.0
        row[8:] = cmd.styles
    return out


@dataclasses.dataclass
class CrowdPoses:
    """The characters at one frame (leading axis: character).

    Attributes:
        local: ``(N, J, 3, 3)`` local rotations; translations: ``(N, J, 3)`` local translations (m).
        root: ``(N, 3)`` roots (m); yaw: ``(N,)`` root yaws (rad).
        positions: ``(N, Js, 3)`` world positions of the state joints (m); contacts: ``(N, C)``.
    """

    local: np.ndarray
    translations: np.ndarray
    root: np.ndarray
    yaw: np.ndarray
    positions: np.ndarray
    contacts: np.ndarray

    def pose(self, i: int) -> Pose:
        """Character ``i`` as a :class:`Pose`."""
        return Pose(self.local[i], self.translations[i], self.root[i].copy(), float(self.yaw[i]),
                    self.positions[i].copy(), self.contacts[i])


class CrowdController:
    """``count`` characters of ``controller``'s model advanced by one ``runner`` call per frame.

    Args:
        runner: :class:`OnnxFrame` or :class:`TorchFrame` of the same model and configuration.
        controller: the reference controller (start state, styles, control settings).
        count: number of characters.
        seeds: per-character seeds of the latent draws (default ``config.seed + i``).
        latent: latent size of the model (0: none).
    """

    def __init__(self, runner: FrameRunner, controller: Controller, count: int,
                 seeds: Sequence[int] | None = None, latent: int = 0) -> None:
        if count < 1:
            raise ControlError(f"crowd: needs at least one character, got {count}")
        if controller.config.style_mixing != "labels":
            raise ControlError(
                f"crowd: the frame graph mixes styles by their labels; the reference controller has style_mixing="
                f"{controller.config.style_mixing!r} (give it ControllerConfig(style_mixing='labels'))"
            )
        seeds = list(seeds) if seeds is not None else [controller.config.seed + i for i in range(count)]
        if len(seeds) != count:
            raise ControlError(f"crowd: {count} characters but {len(seeds)} seeds")
        self.runner, self.controller, self.count, self.seeds, self.latent = runner, controller, count, seeds, latent
        self.layout = StateLayout.of(controller)
        self.stochastic = controller.config.stochastic
        self.reset()

    def reset(self) -> None:
        """Every character back to the controller's start pose (and its seed)."""
        self.controller.reset()
        self.state = self.layout.pack(self.layout.controller_state(self.controller), self.count)
        self.frame = 0
        self.command_velocity = np.zeros((self.count, 3))  # the ramped commanded velocities (config.command_ramp)
        self.x: np.ndarray | None = None  # (N, dx) the raw network condition of the last frame
        self._rngs = [np.random.default_rng(s) for s in self.seeds]
        self._held: np.ndarray | None = None  # (N, latent) the held draws (config.latent_hold)
        self.poses = self._poses_now()

    def _poses_now(self) -> CrowdPoses:
        f = self.layout.unpack(self.state)
        body = self.controller.body
        local, trans = zip(*(body.local_pose(r, p) for r, p in zip(f["rot"], f["pos"], strict=True)), strict=True)
        con = np.tile(self.controller.contacts, (self.count, 1))
        return CrowdPoses(np.stack(local), np.stack(trans), f["root"].copy(), f["yaw"].copy(), f["pos"].copy(), con)

    def _latent(self) -> np.ndarray | None:
        if not self.latent:
            return None
        if not self.stochastic:
            return np.zeros((self.count, self.latent), np.float32)
        if self._held is not None:
            return self._held
        z = np.concatenate([r.standard_normal((1, self.latent)) for r in self._rngs])  # (N, latent)
        z = (z * self.controller.config.variation).astype(np.float32)
        self._held = z if self.controller.config.latent_hold else None
        return z

    def step_packed(self, control: np.ndarray) -> CrowdPoses:
        """Advance every character one frame under packed controls ``(N, 8 + S)`` (:func:`pack_controls`).

        Raises:
            ControlError: controls of the wrong shape, or a character whose network input or output
                became non-finite (nothing of the frame is applied).
        """
        if control.shape != (self.count, 8 + len(self.controller.styles)):
            want = (self.count, 8 + len(self.controller.styles))
            raise ControlError(f"crowd: controls of shape {control.shape}, expected {want}")
        control, velocity = ramp_packed(control, self.command_velocity, self.controller.config.command_ramp,
                                        self.controller.fps)
        nxt, local, trans, contacts, x, _y, ok = self.runner(self.state, np.ascontiguousarray(control, np.float64),
                                                               self._latent())
        if not ok.all():
            bad = np.flatnonzero(ok < 0.5)
            raise ControlError(
                f"frame {self.frame}: characters {bad.tolist()[:8]} became non-finite (network input or output NaN or "
                "infinity); the crowd is stopped and nothing of this frame is used"
            )
        self.state, self.x, self.command_velocity = nxt, x, velocity
        self.frame += 1
        root, yaw, pos = self.layout.pose_fields(nxt)
        self.poses = CrowdPoses(local, trans, root, yaw, pos, contacts)
        return self.poses

    def step(self, controls: Sequence[Control]) -> CrowdPoses:
        """Advance every character one frame, character ``i`` under ``controls[i]``."""
        if len(controls) != self.count:
            raise ControlError(f"crowd: {len(controls)} controls for {self.count} characters")
        return self.step_packed(pack_controls(controls, self.controller))

    def run(self, scripts: Sequence[ControlScript], progress: Callable[[int], None] | None = None) -> list[Rollout]:
        """Run one script per character from the current state; the shorter scripts hold their last control.

        Returns one :class:`Rollout` per character (the first pose is the current one), each as long
        as its own script.
        """
        if len(scripts) != self.count:
            raise ControlError(f"crowd: {len(scripts)} scripts for {self.count} characters")
        fps = self.controller.fps
        lists = [list(s.controls(fps)) for s in scripts]
        frames = max(len(c) for c in lists)
        poses: list[list[Pose]] = [[self.poses.pose(i)] for i in range(self.count)]
        for t in range(frames):
            now = self.step([c[min(t, len(c) - 1)] if c else Control() for c in lists])
            for i, c in enumerate(lists):
                if t < len(c):
                    poses[i].append(now.pose(i))
            if progress is not None:
                progress(t)
        return [Rollout(self.controller.character, fps, p) for p in poses]


def _no_network(x: np.ndarray) -> np.ndarray:
    raise ControlError("crowd: the reference controller's network is not used; the frame graph runs the network")


def load_crowd(config: GenerateConfig, count: int, seeds: Sequence[int] | None = None,
               threads: int = 1) -> CrowdController:
    """A :class:`CrowdController` of ``count`` characters for ``config`` (checkpoint, character, backend).

    ``config.backend``: ``onnx`` (the exported frame graph in onnxruntime), ``onnx-int8`` (its
    network's large matrices quantized by :func:`~artimo.policy.runtime.onnx_export.quantize_int8`)
    or ``torch`` (the frame module in PyTorch). Seeds default to ``config.controller.seed + i``. The
    frame graph mixes styles by their labels: a ``config.controller.style_mixing`` other than
    ``"labels"`` is replaced by it (logged).
    """
    import tempfile

    from artimo.policy.models.checkpoint import load_generator
    from artimo.policy.runtime.generate import checkpoint_path, load_character

    ckpt = checkpoint_path(config.checkpoint)
    generator, layout, norm = load_generator(ckpt)
    cc = config.controller
    if cc.style_mixing != "labels":
        log.info("crowd: the frame graph mixes styles by their labels; style_mixing=%r is the single Python "
                 "controller's only", cc.style_mixing)
        cc = dataclasses.replace(cc, style_mixing="labels")
    reference = Controller(_no_network, layout, norm, load_character(config, ckpt), cc)
    frame = ControllerFrame(reference, generator)
    runner: FrameRunner
    if config.backend in ("onnx", "onnx-int8"):
        from artimo.policy.runtime.controller_export import export_controller_onnx
        from artimo.policy.runtime.onnx_export import quantize_int8

        with tempfile.TemporaryDirectory(prefix="artimo-crowd-") as tmp:  # the session keeps the model in memory
            path = export_controller_onnx(frame, reference, Path(tmp) / "controller.onnx")
            if config.backend == "onnx-int8":
                path = quantize_int8(path, Path(tmp) / "controller.int8.onnx")
            runner = OnnxFrame(path, threads)
    elif config.backend == "torch":
        runner = TorchFrame(frame)
    else:
        raise ControlError(f"backend must be 'onnx', 'onnx-int8' or 'torch', got {config.backend!r}")
    return CrowdController(runner, reference, count, seeds, frame.latent)


def check_controller_parity(path: str | Path, controller: Controller, controls: list, threads: int = 1) -> dict:
    """Run the exported graph ``path`` and ``controller`` (with its own network) side by side over ``controls``.

    Both start from the controller's start pose. Returns the largest absolute differences over
    all frames: ``positions_m`` (state joints and root, m), ``local`` (local rotation matrices),
    ``yaw_rad``, ``contacts`` and ``x`` (the normalized, clipped network input, whose float32
    rounding of the controller's makes 6e-8 the floor). For a latent model the controller's network
    must be an :class:`~artimo.policy.runtime.onnx_export.OnnxNetwork` with the controller's seed
    (the crowd draws ``z`` the same way).
    """
    runner = OnnxFrame(path, threads)
    crowd = CrowdController(runner, controller, 1, [controller.config.seed], runner.latent)
    seen: list[np.ndarray] = []
    network = controller.network

    def spy(x: np.ndarray) -> np.ndarray:
        seen.append(np.array(x, copy=True))
        return network(x)

    controller.network = spy
    worst = {"positions_m": 0.0, "local": 0.0, "yaw_rad": 0.0, "contacts": 0.0, "x": 0.0}
    norm, clip = controller.norm, controller.config.input_clip
    try:
        controller.reset()
        crowd.reset()
        for control in controls:
            a, b = controller.step(control), crowd.step([control]).pose(0)
            assert crowd.x is not None
            xn = norm.normalize_x(crowd.x[0])
            if clip > 0:
                xn = np.clip(xn, -clip, clip)
            diffs = {"positions_m": max(np.abs(a.positions - b.positions).max(),
                                        np.abs(a.root_position - b.root_position).max()),
                     "local": np.abs(a.local - b.local).max(), "yaw_rad": abs(a.root_yaw - b.root_yaw),
                     "contacts": np.abs(a.contacts - b.contacts).max(), "x": np.abs(seen[-1] - xn).max()}
            worst = {k: max(v, float(diffs[k])) for k, v in worst.items()}
    finally:
        controller.network = network
        controller.reset()
    return worst

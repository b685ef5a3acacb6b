"""Headless generation: a checkpoint + a character + a control script -> a clip (``artimo generate``).

The shipped model (``artimo/data/models/transformer.safetensors``, with its character) is the
default everywhere; :func:`default_checkpoint` finds it.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from importlib.resources import files
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from artimo.control.script import ControlScript, default_control_script, load_control_script
from artimo.errors import ControlError
from artimo.motion import BVHConfig, Motion, detect_profile, get_profile, read_bvh
from artimo.policy.models.checkpoint import load_generator
from artimo.policy.models.generator import Generator
from artimo.policy.runtime.character import Character, read_character
from artimo.policy.runtime.controller import Controller, ControllerConfig, Rollout

__all__ = ["GenerateConfig", "TorchNetwork", "check_styles", "checkpoint_path", "default_checkpoint", "generate",
           "load_character", "load_controller", "model_styles", "motion_from_script", "run_script"]

log = logging.getLogger(__name__)

SHIPPED_MODEL = "transformer.safetensors"


def default_checkpoint() -> Path:
    """Path of the shipped model inside the package (it may be absent in a source checkout)."""
    return Path(str(files("artimo") / "data" / "models" / SHIPPED_MODEL))


class TorchNetwork:
    """A generator as a controller network: normalized ``x (dx,)`` -> normalized ``y (dy,)``.

    Args:
        generator: the model, put in eval mode.
        seed: seed of the per-frame latent draws (latent models only).
        stochastic: draw ``z ~ N(0, 1)`` each frame (latent models); else ``z = 0``.
        variation: scale of the draws (``z ~ N(0, variation^2)``).
        hold: draw once, on the first call, and reuse that draw on every later call.
        jit: run a frozen TorchScript trace of the model (same numbers, about a third less
            per-call overhead at batch 1); falls back to eager mode if tracing fails.
    """

    def __init__(self, generator: Generator, seed: int = 0, stochastic: bool = True, jit: bool = True,
                 variation: float = 1.0, hold: bool = False) -> None:
        self.generator = generator.eval()
        self.variation = float(variation)
        self.hold = hold
        self._held: torch.Tensor | None = None
        self.rng = torch.Generator().manual_seed(int(seed))
        self.stochastic = stochastic and generator.latent_size > 0
        self.latent_size = generator.latent_size
        self.module: Callable = self.generator
        if jit:
            self.module = self._trace()

    def _trace(self) -> Callable:
        import warnings

        dx = self.generator.layout.x.size
        args: tuple = (torch.zeros(1, dx),)
        if self.latent_size:
            args += (torch.zeros(1, self.latent_size),)
        try:
            with warnings.catch_warnings(), torch.no_grad():
                warnings.simplefilter("ignore")
                return torch.jit.freeze(torch.jit.trace(self.generator, args).eval())
        except Exception as exc:  # noqa: BLE001 (tracing is an optimization only)
            log.warning("TorchScript tracing of %s failed (%s); running eager", type(self.generator).__name__, exc)
            return self.generator

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """``x (dx,)`` -> ``y (dy,)``, or a batch ``(B, dx)`` -> ``(B, dy)`` (the rows of one frame: one latent
        draw shared by every row, so a frame draws the same whatever its batch)."""
        with torch.inference_mode():
            xt = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))
            xt = xt.reshape(-1, xt.shape[-1])  # (B, dx)
            if self.latent_size:
                z = torch.zeros(1, self.latent_size)  # (1, latent)
                if self.stochastic and self._held is not None:
                    z = self._held
                elif self.stochastic:
                    z = torch.randn(1, self.latent_size, generator=self.rng) * self.variation
                    self._held = z if self.hold else None
                y = self.module(xt, z.expand(len(xt), -1))
            else:
                y = self.module(xt)
            return y.numpy().reshape(*np.shape(x)[:-1], -1)  # (dy,) or (B, dy)


@dataclasses.dataclass
class GenerateConfig:
    """What ``artimo generate`` does (saved beside the clip as ``<clip>.config.json``).

    Attributes:
        control: the control script (empty: the one shipped with the package).
        checkpoint: a checkpoint file or run folder (None: the shipped model).
        character: a BVH file whose skeleton and first frame start the rollout (None: the
            character stored in the checkpoint).
        profile: skeleton profile name for ``character`` (None: detected).
        up_axis: up axis of ``character`` (``"auto"``: told from the figure; see :class:`BVHConfig`).
        backend: ``onnx`` (onnxruntime on an in-memory export of the generator: the real-time
            default, about 0.5 ms per network call on one thread against 0.8 ms for ``torch``; see
            benchmarks/results/controller.json), ``onnx-int8`` (the same export quantized to int8
            by :func:`~artimo.policy.runtime.onnx_export.quantize_int8`: about half float32's network
            time, not bit-exact but the same numbers on every CPU; walk speed, distance and
            foot skating within 2 % of float32's) or ``torch`` (PyTorch, traced).
        controller: the control loop's settings (``controller.seed`` seeds the latent draws).
    """

    control: str = ""
    checkpoint: str | None = None
    character: str | None = None
    profile: str | None = None
    up_axis: Literal["auto", "y", "z"] = "auto"
    backend: str = "onnx"
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)


def load_character(config: GenerateConfig, checkpoint: Path) -> Character:
    """The character of ``config`` (its BVH) or, by default, the one stored in ``checkpoint``."""
    if config.character:
        motion = read_bvh(config.character, BVHConfig(up_axis=config.up_axis))
        profile = get_profile(config.profile) if config.profile else detect_profile(motion.skeleton)
        return Character.from_motion(motion, profile)
    ch = read_character(checkpoint)
    if ch is None:
        raise ControlError(
            f"{checkpoint}: the checkpoint stores no character (skeleton and starting pose); pass "
            "--character FILE.bvh (a take of the training data) or use a model made by scripts/ship_model.py"
        )
    return ch


def checkpoint_path(checkpoint: str | Path | None) -> Path:
    """The checkpoint to load (None: the shipped model); :class:`ControlError` naming it if it is missing."""
    if checkpoint:
        ckpt = Path(checkpoint)
        if not ckpt.exists():
            raise ControlError(
                f"--checkpoint {ckpt}: model not found, no such file or folder (give a .safetensors checkpoint or a "
                "run folder written by `artimo train`)"
            )
        return ckpt
    ckpt = default_checkpoint()
    if not ckpt.exists():
        raise ControlError(
            f"{ckpt}: the shipped model is missing (it is built by `python scripts/ship_model.py`); "
            "pass --checkpoint RUN_DIR (a run of `artimo train`)"
        )
    return ckpt


def model_styles(checkpoint: str | Path | None) -> tuple[str, ...]:
    """The style names of a checkpoint (None: the shipped model), read from its metadata (no network built)."""
    from artimo.policy.models.checkpoint import read_checkpoint

    return tuple(read_checkpoint(checkpoint_path(checkpoint)).layout.styles)


def load_controller(config: GenerateConfig) -> Controller:
    """Load the checkpoint, character and network of ``config`` into a :class:`Controller`."""
    ckpt = checkpoint_path(config.checkpoint)
    generator, layout, norm = load_generator(ckpt)
    character = load_character(config, ckpt)
    if config.backend in ("onnx", "onnx-int8"):
        import tempfile

        from artimo.policy.runtime.onnx_export import OnnxNetwork, export_onnx_model, quantize_int8

        with tempfile.TemporaryDirectory(prefix="artimo-onnx-") as tmp:  # the session keeps the model in memory
            path = export_onnx_model(generator, layout, norm, Path(tmp) / "generator.onnx", normalized=True)
            if config.backend == "onnx-int8":
                path = quantize_int8(path, Path(tmp) / "generator.int8.onnx")
            network: Callable[[np.ndarray], np.ndarray] = OnnxNetwork(
                path, seed=config.controller.seed, stochastic=config.controller.stochastic,
                variation=config.controller.variation, hold=config.controller.latent_hold,
            )
    elif config.backend == "torch":
        network = TorchNetwork(generator, config.controller.seed, config.controller.stochastic,
                               variation=config.controller.variation, hold=config.controller.latent_hold)
    else:
        raise ControlError(f"backend must be 'onnx', 'onnx-int8' or 'torch', got {config.backend!r}")
    return Controller(network, layout, norm, character, config.controller)


def generate(config: GenerateConfig, progress: Callable[[int], None] | None = None) -> Rollout:
    """Run the control script of ``config`` through the controller; returns the rollout."""
    script = load_control_script(config.control or default_control_script())
    return run_script(load_controller(config), script, progress)


def check_styles(script: ControlScript, styles: tuple[str, ...] | list[str]) -> None:
    """Refuse a script naming a style the model does not know (:class:`ControlError` listing the known ones)."""
    for i, seg in enumerate(script.segments):
        for name in seg.styles or {}:
            if name not in styles:
                raise ControlError(
                    f"{script.source}: segments[{i}].styles: style {name!r} unknown to the model; "
                    f"it knows {list(styles)}"
                )


def run_script(controller: Controller, script: ControlScript, progress: Callable[[int], None] | None = None) -> Rollout:
    """Run ``script`` through ``controller`` from its current state (every style checked first)."""
    check_styles(script, controller.styles)
    log.info(
        "generating %.2f s (%d frames at %g fps) from %s",
        script.duration,
        script.num_frames(controller.fps),
        controller.fps,
        script.source,
    )
    return controller.run(script.controls(controller.fps), progress)


def motion_from_script(path: str | Path, checkpoint: str | Path | None = None) -> Motion:
    """Generated motion for a control script with the shipped model (``artimo record --control``)."""
    return generate(
        GenerateConfig(control=str(path), checkpoint=None if checkpoint is None else str(checkpoint))
    ).motion()

"""Checkpoints: one safetensors file per epoch, written atomically, loaded without pickle.

A checkpoint holds, as tensors: the generator's weights (``generator.*``), and for a training
checkpoint the discriminator's (``discriminator.*``), both optimizers' state (``opt_g.*``,
``opt_d.*``), the RNG states (``rng.*``) and the normalization statistics (``norm.*``). Its JSON
metadata holds the resolved training config, the layout, the epoch, the loss history, the optimizer
hyper-parameters and a SHA-256 of every tensor, so that a corrupted file is refused instead of
silently loading damaged weights.

``load_generator(path)`` accepts a run folder (its latest checkpoint), a ``checkpoints/`` folder or
a file, and returns ``(generator, layout, normalization)`` in eval mode.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import random
import re
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save
from torch import nn

from artimo.atomic import atomic_write_bytes
from artimo.config import config_from_dict
from artimo.errors import ArtimoError, CheckpointError
from artimo.policy.data.layout import Layout
from artimo.policy.data.normalization import Normalization
from artimo.policy.models.generator import Generator
from artimo.policy.models.registry import ModelConfig, build_generator

__all__ = [
    "FORMAT",
    "Checkpoint",
    "checkpoint_path",
    "export_generator",
    "latest_checkpoint",
    "load_generator",
    "load_module_state",
    "load_optimizer_state",
    "read_checkpoint",
    "rng_state",
    "save_checkpoint",
    "set_rng_state",
    "widen_state",
]

log = logging.getLogger(__name__)

FORMAT = "artimo-checkpoint"
VERSION = 1


@dataclasses.dataclass
class Checkpoint:
    """The content of a checkpoint file.

    Attributes:
        path: the file it was read from.
        tensors: every stored tensor by name.
        config: the resolved training config as a JSON dict.
        layout: the dataset layout.
        norm: the normalization statistics.
        epoch: the last completed epoch (0 for an exported generator without training state).
        history: the per-epoch log records up to ``epoch``.
        extra: the remaining metadata (optimizer hyper-parameters, RNG scalars).
    """

    path: Path
    tensors: dict[str, torch.Tensor]
    config: dict[str, Any]
    layout: Layout
    norm: Normalization
    epoch: int
    history: list[dict[str, Any]]
    extra: dict[str, Any]

    def group(self, prefix: str) -> dict[str, torch.Tensor]:
        """The tensors named ``prefix.*``, with the prefix removed."""
        p = prefix + "."
        return {k[len(p) :]: v for k, v in self.tensors.items() if k.startswith(p)}

    @property
    def model_config(self) -> ModelConfig:
        """The generator's :class:`ModelConfig`."""
        try:
            return config_from_dict(ModelConfig, self.config["model"], where=f"{self.path}:config.model")
        except (KeyError, ArtimoError) as exc:
            raise CheckpointError(f"{self.path}: unusable model config in the checkpoint ({exc})") from exc


def checkpoint_path(run_dir: str | Path, epoch: int) -> Path:
    """``RUN_DIR/checkpoints/epoch_0001.safetensors`` for epoch 1."""
    return Path(run_dir) / "checkpoints" / f"epoch_{epoch:04d}.safetensors"


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The checkpoint of the highest epoch in a run folder (or its ``checkpoints/``), None if none."""
    run_dir = Path(run_dir)
    folder = run_dir / "checkpoints" if (run_dir / "checkpoints").is_dir() else run_dir
    found = sorted(p for p in folder.glob("epoch_*.safetensors") if re.fullmatch(r"epoch_\d+\.safetensors", p.name))
    return found[-1] if found else None


def _digest(tensors: dict[str, torch.Tensor]) -> str:
    h = hashlib.sha256()
    for name in sorted(tensors):
        t = tensors[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def _optimizer_tensors(prefix: str, opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    sd = opt.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, Any] = {}
    for idx, state in sd["state"].items():
        for key, value in state.items():
            if torch.is_tensor(value):
                tensors[f"{prefix}.state.{idx}.{key}"] = value.detach().cpu().contiguous().clone()
            else:
                scalars[f"{idx}.{key}"] = value
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def rng_state() -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """The torch, numpy and Python global RNG states as tensors plus JSON scalars."""
    np_state = cast(tuple[Any, ...], np.random.get_state())  # legacy=True (the default): the tuple form
    py_state = random.getstate()
    tensors = {
        "rng.torch": torch.get_rng_state().clone(),
        "rng.numpy": torch.from_numpy(np.asarray(np_state[1], dtype=np.int64)),
        "rng.python": torch.tensor(py_state[1], dtype=torch.int64),
    }
    scalars = {
        "numpy": [np_state[0], int(np_state[2]), int(np_state[3]), float(np_state[4])],
        "python": [py_state[0], py_state[2]],
    }
    return tensors, scalars


def set_rng_state(ckpt: Checkpoint) -> None:
    """Restore the global RNG states saved by :func:`rng_state` in ``ckpt``."""
    try:
        torch.set_rng_state(ckpt.tensors["rng.torch"])
        name, pos, has_gauss, cached = ckpt.extra["rng"]["numpy"]
        np.random.set_state((name, ckpt.tensors["rng.numpy"].numpy().astype(np.uint32), pos, has_gauss, cached))
        version, gauss_next = ckpt.extra["rng"]["python"]
        random.setstate((version, tuple(int(v) for v in ckpt.tensors["rng.python"].tolist()), gauss_next))
    except (KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise CheckpointError(f"{ckpt.path}: no usable RNG state ({exc}); it is not a training checkpoint") from exc


def save_checkpoint(
    path: str | Path,
    *,
    config: dict[str, Any],
    layout: Layout,
    norm: Normalization,
    generator: nn.Module,
    discriminator: nn.Module | None = None,
    opt_g: torch.optim.Optimizer | None = None,
    opt_d: torch.optim.Optimizer | None = None,
    epoch: int = 0,
    history: list[dict[str, Any]] | None = None,
    rng: tuple[dict[str, torch.Tensor], dict[str, Any]] | None = None,
) -> Path:
    """Write a checkpoint atomically; pass the optimizers and ``rng`` for a resumable one."""
    tensors: dict[str, torch.Tensor] = {}
    extra: dict[str, Any] = {}
    for prefix, module in (("generator", generator), ("discriminator", discriminator)):
        if module is not None:
            for k, v in module.state_dict().items():
                tensors[f"{prefix}.{k}"] = v.detach().cpu().contiguous().clone()
    for prefix, opt in (("opt_g", opt_g), ("opt_d", opt_d)):
        if opt is not None:
            t, meta = _optimizer_tensors(prefix, opt)
            tensors.update(t)
            extra[prefix] = meta
    if rng is not None:
        tensors.update(rng[0])
        extra["rng"] = rng[1]
    for k, v in norm.to_arrays().items():
        tensors[f"norm.{k}"] = torch.from_numpy(np.ascontiguousarray(v, dtype=np.float32))
    metadata = {
        "format": FORMAT,
        "version": str(VERSION),
        "config": json.dumps(config),
        "layout": layout.to_json(),
        "epoch": str(epoch),
        "history": json.dumps(history or []),
        "extra": json.dumps(extra),
        "sha256": _digest(tensors),
    }
    path = Path(path)
    atomic_write_bytes(path, st_save(tensors, metadata=metadata))
    log.debug("wrote checkpoint %s (%d tensors)", path, len(tensors))
    return path


def read_checkpoint(path: str | Path) -> Checkpoint:
    """Read and verify a checkpoint file; a damaged or foreign file raises :class:`CheckpointError`."""
    path = Path(path)
    if path.is_dir():
        found = latest_checkpoint(path)
        if found is None:
            raise CheckpointError(f"{path}: no checkpoints/epoch_*.safetensors in this folder")
        path = found
    if not path.exists():
        raise CheckpointError(f"{path}: checkpoint file not found")
    data = path.read_bytes()
    try:
        tensors = st_load(data)
        header_len = int.from_bytes(data[:8], "little")
        meta = json.loads(data[8 : 8 + header_len]).get("__metadata__") or {}
    except Exception as exc:  # safetensors raises its own error type for damaged headers
        raise CheckpointError(f"{path}: not a readable safetensors checkpoint (truncated or corrupted: {exc})") from exc
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an artimo checkpoint (format {meta.get('format')!r}, expected {FORMAT!r})")
    if int(meta.get("version", -1)) > VERSION:
        raise CheckpointError(f"{path}: checkpoint version {meta.get('version')} is newer than supported ({VERSION})")
    if _digest(tensors) != meta.get("sha256"):
        raise CheckpointError(f"{path}: checksum mismatch: the tensor data is corrupted")
    try:
        layout = Layout.from_json(meta["layout"], where=f"{path}:layout")
        norm = Normalization.from_arrays(
            {k[len("norm.") :]: v.numpy() for k, v in tensors.items() if k.startswith("norm.")}, where=str(path)
        )
        return Checkpoint(
            path=path,
            tensors=tensors,
            config=json.loads(meta["config"]),
            layout=layout,
            norm=norm,
            epoch=int(meta["epoch"]),
            history=json.loads(meta["history"]),
            extra=json.loads(meta["extra"]),
        )
    except (KeyError, ValueError, ArtimoError) as exc:
        raise CheckpointError(f"{path}: incomplete checkpoint metadata ({exc})") from exc


def load_module_state(module: nn.Module, state: dict[str, torch.Tensor], what: str, path: Path) -> None:
    """``module.load_state_dict(state)`` that reports missing, unexpected or mis-shaped weights clearly."""
    own = module.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = [
        f"{k}: {tuple(state[k].shape)} vs model {tuple(v.shape)}"
        for k, v in own.items()
        if k in state and state[k].shape != v.shape
    ]
    if missing or unexpected or shapes:
        raise CheckpointError(
            f"{path}: the {what} weights do not match the model: missing {missing[:5]}, "
            f"unexpected {unexpected[:5]}, shape mismatches {shapes[:5]}"
        )
    module.load_state_dict(state)


def widen_state(module: nn.Module, state: dict[str, torch.Tensor], what: str, path: Path) -> list[str]:
    """Load ``state`` into ``module`` where the module may take more inputs than the saved weights did.

    A weight matrix ``(out, in)`` saved as ``(out, in0)`` with ``in0 < in`` (a latent appended to a
    layer's input) is copied into the first ``in0`` columns and the new columns are zeroed, so the
    widened module computes exactly the saved one's function for any value of the new inputs. Every
    other tensor must match in name and shape (:class:`CheckpointError` otherwise).

    Returns:
        The names of the widened tensors.
    """
    merged, widened = dict(state), []
    for k, v in module.state_dict().items():
        saved = state.get(k)
        if saved is not None and saved.ndim == v.ndim == 2 and saved.shape[0] == v.shape[0] \
                and saved.shape[1] < v.shape[1]:
            w = torch.zeros_like(v)  # (out, in)
            w[:, : saved.shape[1]] = saved
            merged[k] = w
            widened.append(k)
    load_module_state(module, merged, what, path)
    return widened


def load_optimizer_state(opt: torch.optim.Optimizer, ckpt: Checkpoint, prefix: str) -> None:
    """Restore an optimizer saved under ``prefix`` (``opt_g`` or ``opt_d``)."""
    meta = ckpt.extra.get(prefix)
    if meta is None:
        raise CheckpointError(f"{ckpt.path}: no {prefix} optimizer state; it is not a training checkpoint")
    state: dict[int, dict[str, Any]] = {}
    for name, value in ckpt.group(f"{prefix}.state").items():
        idx, key = name.split(".", 1)
        state.setdefault(int(idx), {})[key] = value.clone()
    for name, value in meta["scalars"].items():
        idx, key = name.split(".", 1)
        state.setdefault(int(idx), {})[key] = value
    groups = [{k: (tuple(v) if isinstance(v, list) and k != "params" else v) for k, v in g.items()}
              for g in meta["param_groups"]]  # JSON turned tuples (betas) into lists
    try:
        opt.load_state_dict({"state": state, "param_groups": groups})
    except (ValueError, KeyError) as exc:
        raise CheckpointError(f"{ckpt.path}: {prefix} optimizer state does not match the model ({exc})") from exc


def load_generator(
    path: str | Path, *, device: str | torch.device = "cpu", expected_layout: Layout | None = None
) -> tuple[Generator, Layout, Normalization]:
    """Load the generator of a run folder or checkpoint file, in eval mode.

    Args:
        path: a run folder (its latest checkpoint), its ``checkpoints/`` folder, or a ``.safetensors`` file.
        device: where to put the model.
        expected_layout: if given, the checkpoint's layout must equal it (else :class:`CheckpointError`).
    """
    ckpt = read_checkpoint(path)
    if expected_layout is not None:
        try:
            expected_layout.check_compatible(ckpt.layout)
        except ArtimoError as exc:
            raise CheckpointError(f"{ckpt.path}: {exc}") from exc
    generator = build_generator(ckpt.model_config, ckpt.layout)
    load_module_state(generator, ckpt.group("generator"), "generator", ckpt.path)
    return generator.to(device).eval(), ckpt.layout, ckpt.norm


def export_generator(src: str | Path, dst: str | Path) -> Path:
    """Write a generator-only checkpoint (no discriminator, optimizer or RNG state) from ``src``."""
    ckpt = read_checkpoint(src)
    generator = build_generator(ckpt.model_config, ckpt.layout)
    load_module_state(generator, ckpt.group("generator"), "generator", ckpt.path)
    return save_checkpoint(
        dst,
        config=ckpt.config,
        layout=ckpt.layout,
        norm=ckpt.norm,
        generator=generator,
        epoch=ckpt.epoch,
        history=ckpt.history,
    )

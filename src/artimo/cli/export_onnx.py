"""``artimo export-onnx``: export a generator to ONNX (raw features in and out) and check it.

Examples::

    artimo export-onnx --out transformer.onnx                     # the shipped model
    artimo export-onnx --checkpoint runs/moe --out moe.onnx --normalized
    artimo export-onnx --controller --out controller.onnx        # the whole controller frame, for engines

The graph takes ``x (B, dx)`` (and ``z (B, latent)`` for latent models) and returns ``y (B, dy)``;
the layout JSON is in the model's metadata (``artimo.layout``). After export the command compares
onnxruntime with PyTorch on random conditions and fails if they differ by more than --tolerance.

With --controller the graph is the whole controller frame (control blend, features, network,
output parsing, pose and state update) for a batch of characters: ``state (n, S)`` and ``control
(n, 8 + styles)`` in, ``next_state`` and the pose out (docs/onnx-controller.md). Beside it go
``<name>.state.safetensors`` (the start state) and ``<name>.json`` (inputs, outputs, the packing of
state and control, joint and style names). The command then runs the graph and the Python
controller side by side over --check-seconds of the shipped control script (looped) and fails if
positions (m) or network inputs differ by more than --tolerance. The graph mixes styles by their
labels (the paper's ``ControllerConfig.style_mixing="labels"``), and so does the Python controller it
is checked against: the other mixing methods run the network once per style of a mix.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

__all__ = ["register", "run"]

log = logging.getLogger(__name__)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``export-onnx`` subcommand."""
    p = sub.add_parser("export-onnx", help="export a generator to ONNX, with a parity check", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", type=Path, help="checkpoint file or run folder (default: the shipped model)")
    p.add_argument("--out", type=Path, required=True, help="the .onnx file to write")
    p.add_argument("--normalized", action="store_true", help="export the bare network (normalized features)")
    p.add_argument("--tolerance", type=float, default=1e-4, help="max abs difference to PyTorch (default 1e-4)")
    p.add_argument("--controller", action="store_true",
                   help="export the whole controller frame (batched over characters) with its start state")
    p.add_argument("--int8", action="store_true", help="with --controller: quantize the network's large matrices")
    p.add_argument("--check-seconds", type=float, default=60.0,
                   help="with --controller: seconds of the shipped script run against the Python controller "
                   "(default 60)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Export and verify; exit 1 when the parity check fails."""
    from artimo.errors import CheckpointError
    from artimo.policy.models.checkpoint import load_generator
    from artimo.policy.runtime.generate import default_checkpoint
    from artimo.policy.runtime.onnx_export import check_parity, export_onnx_model

    ckpt = args.checkpoint or default_checkpoint()
    if args.controller:
        return _controller(args, ckpt)
    generator, layout, norm = load_generator(ckpt)
    export_onnx_model(generator, layout, norm, args.out, normalized=args.normalized)
    diff = check_parity(generator, norm, args.out, normalized=args.normalized)
    if not diff <= args.tolerance:
        args.out.unlink(missing_ok=True)
        raise CheckpointError(f"{args.out}: onnxruntime differs from PyTorch by {diff:.3g} > {args.tolerance}; removed")
    log.info("wrote %s (dx=%d, dy=%d); onnxruntime vs PyTorch max abs difference %.2e", args.out, layout.x.size,
             layout.y.size, diff)
    return 0


def _controller(args: argparse.Namespace, ckpt: Path) -> int:
    """Export the controller frame, then check it against the Python controller."""
    import tempfile

    from artimo.control.script import default_control_script, load_control_script
    from artimo.errors import CheckpointError
    from artimo.policy.models.checkpoint import load_generator
    from artimo.policy.runtime.controller import Controller, ControllerConfig
    from artimo.policy.runtime.controller_export import write_controller_bundle
    from artimo.policy.runtime.crowd import check_controller_parity
    from artimo.policy.runtime.frame_graph import ControllerFrame
    from artimo.policy.runtime.generate import GenerateConfig, load_character
    from artimo.policy.runtime.onnx_export import OnnxNetwork, export_onnx_model, quantize_int8

    generator, layout, norm = load_generator(ckpt)
    character = load_character(GenerateConfig(checkpoint=str(ckpt)), ckpt)
    with tempfile.TemporaryDirectory(prefix="artimo-export-") as tmp:
        net_path = export_onnx_model(generator, layout, norm, Path(tmp) / "network.onnx", normalized=True)
        if args.int8:
            net_path = quantize_int8(net_path, Path(tmp) / "network.int8.onnx")
        controller = Controller(OnnxNetwork(net_path), layout, norm, character, ControllerConfig(style_mixing="labels"))
    if ControllerConfig().style_mixing != "labels":
        log.info("the controller graph mixes styles by their labels (style_mixing='labels'); the Python controller's "
                 "default, %r, is not available in the graph", ControllerConfig().style_mixing)
    frame = ControllerFrame(controller, generator)
    files = write_controller_bundle(frame, controller, args.out)
    if args.int8:
        quantize_int8(args.out, args.out)
    script = load_control_script(default_control_script())
    one = list(script.controls(layout.fps))
    controls = [one[i % len(one)] for i in range(round(args.check_seconds * layout.fps))]
    worst = check_controller_parity(args.out, controller, controls)
    if not max(worst["positions_m"], worst["x"]) <= args.tolerance:
        for path in files.values():
            path.unlink(missing_ok=True)
        raise CheckpointError(f"{args.out}: the graph differs from the Python controller over {args.check_seconds:g} s "
                              f"({worst}) by more than {args.tolerance}; removed")
    log.info("wrote %s, %s and %s; over %g s against the Python controller: positions within %.2e m, network "
             "inputs within %.2e", files["onnx"], files["state"], files["json"], args.check_seconds,
             worst["positions_m"], worst["x"])
    return 0

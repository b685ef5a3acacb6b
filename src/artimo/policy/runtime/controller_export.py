"""The whole controller frame as one ONNX graph (``artimo export-onnx --controller``), for engines and crowds.

:func:`export_controller_onnx` exports :class:`~artimo.policy.runtime.frame_graph.ControllerFrame`
(control blend, feature assembly, normalization and clipping, the network, output parsing, pose
reading and the state update) with a dynamic batch axis ``n`` (characters). An engine then needs
the ``.onnx`` file and a state tensor, not Python: feed ``state (n, S)`` float64 and ``control (n,
8 + styles)`` float64, read the pose outputs and feed ``next_state`` back as the next frame's
``state``. :func:`write_controller_bundle` writes beside the graph the start state
(``<name>.state.safetensors``: ``state (1, S)`` and each field) and ``<name>.json``, which
describes every input and output, the packing of the state and of the control, the skeleton's
joint names and the styles (docs/onnx-controller.md).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import warnings
from pathlib import Path

import numpy as np
import torch

from artimo import __version__
from artimo.atomic import atomic_path, atomic_write_bytes, atomic_write_json
from artimo.policy.runtime.controller import Controller
from artimo.policy.runtime.frame_graph import ControllerFrame
from artimo.policy.runtime.frame_state import CONTROL_FIELDS, STATE_GROUPS, StateLayout

__all__ = ["OUTPUTS", "controller_description", "export_controller_onnx", "write_controller_bundle"]

log = logging.getLogger(__name__)

#: Output names of the graph, in order (see :mod:`artimo.policy.runtime.frame_graph`).
OUTPUTS: tuple[str, ...] = ("next_state", "local", "translations", "contacts", "x", "y", "ok")


def controller_description(frame: ControllerFrame, controller: Controller) -> dict:
    """What an engine needs to drive the graph: inputs, outputs, state and control packing, names."""
    lay = controller.layout
    sk = controller.character.skeleton
    styles = list(lay.styles)
    j, c = sk.num_joints, len(lay.contact_sensors)
    inputs = {"state": {"shape": ["n", frame.layout.size], "dtype": "float64"},
              "control": {"shape": ["n", 8 + len(styles)], "dtype": "float64"}}
    if frame.latent:
        inputs["z"] = {"shape": ["n", frame.latent], "dtype": "float32", "meaning": "latent draw, N(0, 1)"}
    outputs = {
        "next_state": {"shape": ["n", frame.layout.size], "dtype": "float64", "meaning": "the next frame's state"},
        "local": {"shape": ["n", j, 3, 3], "dtype": "float64", "meaning": "local joint rotation matrices"},
        "translations": {"shape": ["n", j, 3], "dtype": "float64", "meaning": "local joint translations (m)"},
        "contacts": {"shape": ["n", c], "dtype": "float64", "meaning": "foot contacts in [0, 1]"},
        "x": {"shape": ["n", lay.x.size], "dtype": "float64", "meaning": "the network's raw condition"},
        "y": {"shape": ["n", lay.y.size], "dtype": "float32", "meaning": "the network's denormalized output"},
        "ok": {"shape": ["n"], "dtype": "float64", "meaning": "1 where x and y are finite; else stop"},
    }
    lay_s = frame.layout
    state = [{"group": group, "start": a, "stop": b, "shape": [*lay_s.lead[group], lay_s.group_width(group)],
              "columns": {f: list(cols) for f, cols in lay_s.columns(group).items()}}
             for (group, _), (a, b) in zip(STATE_GROUPS, lay_s.slices().values(), strict=True)]
    control, pos = [], 0
    for name, width in CONTROL_FIELDS:
        w = len(styles) if width == "S" else int(width)
        control.append({"name": name, "start": pos, "stop": pos + w})
        pos += w
    return {
        "format": "artimo.controller_frame", "version": 1, "artimo": __version__, "fps": lay.fps,
        "inputs": inputs, "outputs": outputs, "state": state, "control": control, "styles": styles,
        "default_style": controller.default_style, "joints": list(sk.names), "parents": list(map(int, sk.parents)),
        "state_joints": list(lay.joints), "contact_sensors": list(lay.contact_sensors),
        "controller_config": json.loads(json.dumps(dataclasses.asdict(controller.config))),
    }


def export_controller_onnx(frame: ControllerFrame, controller: Controller, path: str | Path) -> Path:
    """Export ``frame`` to the ONNX file ``path`` (atomic; opset 17, dynamic batch ``n``); returns the path."""
    import onnx

    from artimo.policy.runtime.onnx_export import OPSET

    frame = frame.eval()
    lay = StateLayout.of(controller)
    controller.reset()
    state = torch.from_numpy(lay.pack(lay.controller_state(controller), 2))
    control = torch.zeros(2, 8 + len(controller.styles), dtype=torch.float64)
    args: tuple = (state, control)
    names = ["state", "control"]
    if frame.latent:
        args += (torch.zeros(2, frame.latent),)
        names.append("z")
    axes = {name: {0: "n"} for name in (*names, *OUTPUTS)}
    path = Path(path)
    with atomic_path(path) as tmp, warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        torch.onnx.export(frame, args, str(tmp), dynamo=False, input_names=names, output_names=list(OUTPUTS),
                          dynamic_axes=axes, opset_version=OPSET)
        model = onnx.load(str(tmp))
        meta = {"artimo.controller": json.dumps(controller_description(frame, controller)),
                "artimo.layout": controller.layout.to_json(), "artimo.version": __version__}
        for key, value in meta.items():
            entry = model.metadata_props.add()
            entry.key, entry.value = key, value
        onnx.checker.check_model(model)
        onnx.save(model, str(tmp))
    log.info("exported the controller frame (state %d, %d graph nodes) to %s", lay.size, len(model.graph.node), path)
    return path


def write_controller_bundle(frame: ControllerFrame, controller: Controller, path: str | Path) -> dict[str, Path]:
    """Write the graph ``path``, its start state ``<stem>.state.safetensors`` and ``<stem>.json``."""
    from safetensors.numpy import save as st_save

    path = Path(path)
    export_controller_onnx(frame, controller, path)
    lay = StateLayout.of(controller)
    controller.reset()
    fields = lay.controller_state(controller)
    tensors = {"state": lay.pack(fields, 1)}
    tensors.update({f"field.{k}": np.ascontiguousarray(v[None]) for k, v in fields.items()})
    state_path = path.with_suffix(".state.safetensors")
    atomic_write_bytes(state_path, st_save(tensors, metadata={"artimo.version": __version__}))
    json_path = path.with_suffix(".json")
    atomic_write_json(json_path, controller_description(frame, controller))
    return {"onnx": path, "state": state_path, "json": json_path}


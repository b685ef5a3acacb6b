"""Write a prepared dataset's per-style gaits into a checkpoint made before they existed (issue 22).

``artimo prepare`` now measures each style's walking and running speeds and turn rate
(:mod:`artimo.policy.data.style_gaits`) and the layout carries them, so every new checkpoint has them.
This adds them to an older checkpoint (the shipped model was trained before) without touching its
weights: the tensors, their checksum and every other metadata entry stay as they are; the layout
must otherwise be the dataset's.

Usage: ``python scripts/add_style_gaits.py --data prepared/bandai.npz --checkpoint
src/artimo/data/models/transformer.safetensors``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from artimo.atomic import atomic_write_bytes
from artimo.errors import CheckpointError
from artimo.policy.data.dataset import load_dataset
from artimo.policy.data.layout import Layout
from artimo.policy.models.checkpoint import read_checkpoint


def add_style_gaits(data: Path, checkpoint: Path) -> Layout:
    """Rewrite ``checkpoint``'s layout with ``data``'s style gaits; returns the new layout."""
    ds = load_dataset(data)
    ckpt = read_checkpoint(checkpoint)  # verifies the checksum first
    if dataclasses.replace(ckpt.layout, style_gaits=()) != dataclasses.replace(ds.layout, style_gaits=()):
        raise CheckpointError(f"{checkpoint}: its layout is not the one of {data}; the gaits would not fit")
    raw = checkpoint.read_bytes()
    n = int.from_bytes(raw[:8], "little")
    meta = json.loads(raw[8 : 8 + n])["__metadata__"]
    layout = dataclasses.replace(ckpt.layout, style_gaits=ds.layout.style_gaits)
    meta["layout"] = layout.to_json()
    atomic_write_bytes(checkpoint, st_save(st_load(raw), metadata=meta))
    read_checkpoint(checkpoint)  # still a valid checkpoint with the same tensors
    return layout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True, help="a dataset written by `artimo prepare`")
    ap.add_argument("--checkpoint", type=Path, required=True, help="the checkpoint to update in place")
    args = ap.parse_args()
    layout = add_style_gaits(args.data, args.checkpoint)
    for g in layout.style_gaits:
        print(f"{g.style}: walk {g.walk} m/s ({g.walk_p10}-{g.walk_p90}), run {g.run} m/s, turn {g.turn_deg_s} deg/s")


if __name__ == "__main__":
    main()

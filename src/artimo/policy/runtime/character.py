"""The character a controller animates: skeleton, skeleton profile, starting pose, BVH unit scale.

A checkpoint holds the network, its layout and its normalization, but not the skeleton that the
run-time controller must pose and write as BVH. A :class:`Character` carries that: it is stored as a
one-frame BVH text plus the profile, in the ``character`` metadata entry of a checkpoint
(:func:`attach_character`, which the shipped model has), so that ``artimo generate`` works on a
fresh machine without the motion data. The tensors (and so the checkpoint's checksum) are untouched.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from artimo.atomic import atomic_write_bytes
from artimo.errors import CheckpointError, ControlError
from artimo.motion import BVHConfig, Motion, Skeleton, SkeletonProfile, format_bvh, parse_bvh
from artimo.policy.data.layout import Layout

__all__ = ["Character", "attach_character", "read_character"]

_KEY = "character"


@dataclasses.dataclass(frozen=True, eq=False)
class Character:
    """A skeleton with the roles of its joints and a starting pose.

    Attributes:
        skeleton: the joint hierarchy (J joints).
        profile: hips, shoulders, hands, feet of that skeleton.
        rotations: ``(J, 4)`` local unit quaternions of the starting pose.
        translations: ``(J, 3)`` local translations of the starting pose (m); the bone vectors the
            controller keeps for every joint below the hips.
        scale: metres per BVH file unit for the clips written (0.01: centimetres, as the source).
    """

    skeleton: Skeleton
    profile: SkeletonProfile
    rotations: np.ndarray
    translations: np.ndarray
    scale: float = 1.0

    @classmethod
    def from_motion(cls, motion: Motion, profile: SkeletonProfile, frame: int = 0) -> Character:
        """The skeleton of ``motion`` and its pose at ``frame`` (the profile is checked)."""
        profile.check(motion.skeleton)
        if not 0 <= frame < motion.num_frames:
            raise ControlError(f"character: frame {frame} outside the motion's 0..{motion.num_frames - 1}")
        return cls(motion.skeleton, profile, motion.rotations[frame].copy(), motion.translations[frame].copy(),
                   motion.scale)

    def motion(self) -> Motion:
        """The starting pose as a one-frame :class:`Motion`."""
        return Motion(self.skeleton, self.rotations[None], self.translations[None], fps=30.0, scale=self.scale)

    def state_joints(self) -> tuple[int, ...]:
        """Indices of the hips and its descendants: the joints of the character state, in order."""
        sk = self.skeleton
        root = sk.index(self.profile.root)
        keep = [j == root for j in range(sk.num_joints)]
        for j in range(root + 1, sk.num_joints):
            keep[j] = keep[sk.parents[j]]
        return tuple(j for j in range(sk.num_joints) if keep[j])

    def check_layout(self, layout: Layout) -> None:
        """Raise :class:`ControlError` unless the layout's joints and sensors are this skeleton's."""
        names = tuple(self.skeleton.names[j] for j in self.state_joints())
        if names != layout.joints:
            raise ControlError(
                f"character: the model's state joints {list(layout.joints)[:6]}... (J={len(layout.joints)}) are not "
                f"the skeleton's {list(names)[:6]}... (J={len(names)}); use the character the model was trained on"
            )
        missing = [s for s in layout.contact_sensors if s not in self.skeleton.names]
        if missing:
            raise ControlError(f"character: the skeleton lacks the model's contact sensors {missing}")

    def to_json(self) -> str:
        """JSON with the profile and a one-frame BVH of the starting pose."""
        bvh = format_bvh(self.motion(), BVHConfig(scale=self.scale, rotation_order="source"))  # the skeleton as it came
        profile = dataclasses.asdict(self.profile)
        return json.dumps({"version": 1, "profile": profile, "scale": self.scale, "bvh": bvh})

    @classmethod
    def from_json(cls, text: str, where: str = "character") -> Character:
        """Inverse of :meth:`to_json`."""
        try:
            d = json.loads(text)
            p = d["profile"]
            profile = SkeletonProfile(
                **{
                    **p,
                    "contact_joints": tuple(p["contact_joints"]),
                    "symmetry": tuple(tuple(s) for s in p["symmetry"]),
                    "signature": tuple(p.get("signature", ())),  # absent in checkpoints before it
                }
            )
            scale = float(d["scale"])
            motion = parse_bvh(d["bvh"].encode("utf-8"), where, BVHConfig(scale=scale))
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"{where}: malformed character entry ({type(exc).__name__}: {exc})") from exc
        return cls.from_motion(motion, profile)


def _header(path: Path) -> tuple[bytes, dict]:
    try:
        data = path.read_bytes()
        n = int.from_bytes(data[:8], "little")
        meta = json.loads(data[8 : 8 + n]).get("__metadata__") or {}
    except FileNotFoundError as exc:
        raise CheckpointError(f"{path}: checkpoint file not found") from exc
    except (ValueError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path}: not a readable safetensors file ({exc})") from exc
    return data, meta


def read_character(path: str | Path) -> Character | None:
    """The character stored in a checkpoint file, or None if it has none."""
    from artimo.policy.models.checkpoint import latest_checkpoint

    path = Path(path)
    if path.is_dir():
        found = latest_checkpoint(path)
        if found is None:
            raise CheckpointError(f"{path}: no checkpoints/epoch_*.safetensors in this folder")
        path = found
    _, meta = _header(path)
    text = meta.get(_KEY)
    return None if text is None else Character.from_json(text, f"{path}:character")


def attach_character(src: str | Path, character: Character, dst: str | Path) -> Path:
    """Copy checkpoint ``src`` to ``dst`` (atomically) with ``character`` in its metadata."""
    src, dst = Path(src), Path(dst)
    data, meta = _header(src)
    tensors = st_load(data)
    meta = {**meta, _KEY: character.to_json()}
    atomic_write_bytes(dst, st_save(tensors, metadata=meta))
    return dst

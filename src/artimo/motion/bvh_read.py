"""Reading BVH files into :class:`Motion` (metres, Y up, local quaternions).

Speed: the MOTION block is parsed in one call (:mod:`artimo.motion.bvh_numbers`), Euler angles are
turned into quaternions per group of joints sharing a channel order, all frames at once, and the
structure of a header is parsed once per rig (memoized on the header with its OFFSET values
blanked). Errors are diagnosed by a slow per-line pass only after the fast path fails, so every
:class:`BVHError` names the line.
"""

from __future__ import annotations

import functools
import logging
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from artimo.errors import BVHError
from artimo.motion.bvh_numbers import parse_values
from artimo.motion.bvh_parse import ParsedHierarchy, parse_hierarchy
from artimo.motion.motion import Motion
from artimo.motion.profiles import SkeletonProfile, profile_for_names
from artimo.motion.rotations import quat_from_euler, quat_from_half_angles
from artimo.motion.skeleton import Skeleton
from artimo.motion.up_axis import Z_UP_TO_Y_UP, detect_up_axis, z_up_to_y_up

__all__ = ["Z_UP_TO_Y_UP", "BVHConfig", "estimate_scale", "parse_bvh", "read_bvh", "skeleton_size"]

log = logging.getLogger(__name__)

_KNOWN_UNITS = (1.0, 0.01, 0.001, 0.0254, 0.056444)  # m, cm, mm, inch, CMU (1/0.45 inch)
_PLAUSIBLE_BONES_M = (1.0, 15.0)  # summed bone length of a human-sized skeleton, metres (Bandai: 3.8)
_MOTION_RE = re.compile(rb"^[ \t]*MOTION[ \t]*\r?$", re.MULTILINE)
_FRAMES_RE = re.compile(rb"\s*Frames:[ \t]*(\S+)[ \t]*\r?\n")
_FTIME_RE = re.compile(rb"[ \t]*Frame[ \t]+Time:[ \t]*(\S+)[ \t]*(?:\r?\n|\Z)")
_BLANK_RE = re.compile(rb"(?:[ \t]*\r?\n)*")


@dataclass(frozen=True)
class BVHConfig:
    """How BVH files are read and written.

    Attributes:
        scale: metres per file unit; None = the matching skeleton profile's ``unit_scale``, else a
            heuristic from the skeleton's size. On writing, None = the motion's recorded ``scale``.
        up_axis: the file's up axis. ``"auto"`` (reading): told from the figure, the head above the
            feet in the rest pose or else the first frame (:func:`~artimo.motion.up_axis.detect_up_axis`),
            logged when it is not Y. ``"z"`` files (Blender's exports) are turned to artimo's Y up on
            reading, skeleton and local rotations included (:func:`~artimo.motion.up_axis.z_up_to_y_up`),
            and written Z up. Writing, ``"auto"`` means Y.
        rotation_order: writing only: each joint's Euler channel order in the file. ``"source"``: the
            skeleton's. ``"auto"``: the skeleton's where its middle angle stays within 60 degrees of 0
            over the clip, else the order whose middle angle stays farthest from +-90 degrees
            (:func:`~artimo.motion.rotation_order.choose_rotation_order`): no channel then swings at
            gimbal lock. The commands write ``"auto"`` (``--rotation-order``, docs/blender.md).
    """

    scale: float | None = None
    up_axis: Literal["auto", "y", "z"] = "auto"
    rotation_order: Literal["source", "auto"] = "source"


def read_bvh(path: str | Path, config: BVHConfig = BVHConfig()) -> Motion:
    """Read a BVH file.

    Args:
        path: the ``.bvh`` file.
        config: units and up axis.

    Returns:
        A :class:`Motion` in metres, Y up, with ``scale`` = metres per file unit.

    Raises:
        BVHError: unreadable or malformed file (the message names the file and line), or a
            ``config.up_axis`` other than ``"auto"``, ``"y"`` or ``"z"``.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise BVHError(f"cannot read the file: {exc.strerror or exc}", path) from None
    return parse_bvh(data, str(path), config)


def parse_bvh(data: bytes, source: str = "<bvh>", config: BVHConfig = BVHConfig()) -> Motion:
    """Parse the bytes of a BVH file (see :func:`read_bvh`); ``source`` names it in errors."""
    if config.up_axis not in ("auto", "y", "z"):
        raise BVHError(f"BVHConfig.up_axis must be 'auto', 'y' or 'z', got {config.up_axis!r}", source)
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]  # a UTF-8 byte order mark (some Windows exporters write one)
    m = _find_motion(data)
    if m is None:
        if not data.lstrip().startswith(b"HIERARCHY"):
            raise BVHError("missing HIERARCHY and MOTION sections: not a BVH file", source, 1)
        raise BVHError("missing MOTION section after the HIERARCHY", source, data.count(b"\n") + 1)
    motion_line = data.count(b"\n", 0, m.start()) + 1
    try:
        header = data[: m.start()].decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise BVHError("HIERARCHY is not valid UTF-8 text", source, line) from None
    hier = parse_hierarchy(header, source)
    values, fps = _parse_motion_block(data, m.end(), motion_line, source, hier)
    return _build_motion(hier, values, fps, source, config)


def _find_motion(data: bytes) -> re.Match[bytes] | None:
    """``_MOTION_RE.search(data)`` (the first line that is just ``MOTION``), tried only at the lines
    holding the word (the regex alone tries every position of the header: ~25 us a file)."""
    at = data.find(b"MOTION")
    while at >= 0:
        m = _MOTION_RE.match(data, data.rfind(b"\n", 0, at) + 1)
        if m is not None:
            return m
        at = data.find(b"MOTION", at + 6)
    return None


def _parse_motion_block(
    data: bytes, pos: int, motion_line: int, source: str, hier: ParsedHierarchy
) -> tuple[np.ndarray, float]:
    """Parse ``Frames:``, ``Frame Time:`` and the ``(F, C)`` values after MOTION (file units, degrees).

    Works on offsets into ``data`` (the motion block is never copied before numpy parses it).
    """
    nl = data.find(b"\n", pos)
    pos = nl + 1 if nl >= 0 else len(data)
    line = motion_line + 1
    mf = _FRAMES_RE.match(data, pos)
    if mf is None:
        raise BVHError(
            "expected 'Frames: N' after MOTION", source, line + _leading_blank_lines(data[pos : pos + 4096])
        )
    line += data.count(b"\n", pos, mf.end()) - 1
    try:
        frames = int(mf.group(1))
    except ValueError:
        raise BVHError(
            f"expected an integer frame count, found {mf.group(1).decode(errors='replace')!r}", source, line
        ) from None
    if frames <= 0:
        raise BVHError(f"zero frames: 'Frames: {frames}' (expected at least 1)", source, line)
    pos = mf.end()
    line += 1
    blank = _BLANK_RE.match(data, pos)
    assert blank is not None  # the pattern matches the empty string
    line += data.count(b"\n", pos, blank.end())
    pos = blank.end()
    mt = _FTIME_RE.match(data, pos)
    if mt is None:
        raise BVHError("expected 'Frame Time: SECONDS' after 'Frames:'", source, line)
    try:
        frame_time = float(mt.group(1))
    except ValueError:
        frame_time = float("nan")
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise BVHError(
            f"bad Frame Time {mt.group(1).decode(errors='replace')!r}: expected seconds > 0", source, line
        )
    first = line + 1
    ncols = sum(len(c) for c in hier.channels)
    if ncols == 0:
        raise BVHError("the HIERARCHY declares no channels", source, motion_line)
    values = parse_values(data, mt.end(), frames, ncols)
    if values is None:
        block = data[mt.end() :]
        _diagnose(block, first, frames, ncols, source)
        raise BVHError(f"could not read the motion block ({frames} frames of {ncols} values)", source, first)
    fps = 1.0 / frame_time
    r = round(fps)
    if r > 0 and abs(fps - r) < 1e-4 * r:  # "0.0333333" means 30 fps
        fps = float(r)
    return values, fps


def _leading_blank_lines(b: bytes) -> int:
    n = 0
    for ln in b.split(b"\n"):
        if ln.strip():
            break
        n += 1
    return n


def _diagnose(block: bytes, first_line: int, frames: int, ncols: int, source: str) -> None:
    """Find the first bad line of a motion block and raise a :class:`BVHError` for it."""
    rows = 0
    last = first_line
    for n, raw in enumerate(block.split(b"\n"), start=first_line):
        toks = raw.split()
        if not toks:
            continue
        last = n
        rows += 1
        if rows > frames:
            raise BVHError(f"more frame lines than 'Frames: {frames}' declares", source, n)
        if len(toks) != ncols:
            raise BVHError(
                f"frame {rows} has {len(toks)} values, expected {ncols} (one per channel)", source, n
            )
        for k, t in enumerate(toks):
            try:
                v = float(t)
            except ValueError:
                raise BVHError(
                    f"non-numeric value {t.decode(errors='replace')!r} in frame {rows}, column {k + 1}",
                    source,
                    n,
                ) from None
            if not math.isfinite(v):
                raise BVHError(
                    f"non-finite value {t.decode(errors='replace')!r} in frame {rows}, column {k + 1}",
                    source,
                    n,
                )
    if rows < frames:
        raise BVHError(f"truncated motion block: {rows} frame lines, expected {frames}", source, last + 1)


def skeleton_size(offsets: np.ndarray, parents: list[int] | tuple[int, ...], skip: set[int]) -> float:
    """The longest leaf-to-leaf bone path (tree diameter) in the units of ``offsets``.

    Args:
        offsets: ``(J, 3)`` the translation of each joint (or end site) in its parent.
        parents: ``(J,)`` parent indices (-1 for the root).
        skip: joints whose offset is not a bone (e.g. a floating hips joint under a zero root).
    """
    j = len(parents)
    lengths = np.linalg.norm(np.asarray(offsets, dtype=np.float64), axis=1)
    lengths[list(skip | {0})] = 0.0
    down = np.zeros(j)  # longest path from a joint down to a leaf
    best = 0.0
    for i in range(j - 1, 0, -1):
        p = parents[i]
        cand = down[i] + lengths[i]
        best = max(best, down[p] + cand)
        down[p] = max(down[p], cand)
    return float(best)


def estimate_scale(offsets: np.ndarray, parents: list[int] | tuple[int, ...], skip: set[int]) -> float:
    """Guess metres per file unit from the skeleton's size (its longest bone path ~ 1.8 m).

    Returns the nearest (in log ratio) of metres, centimetres, millimetres, inches and CMU units.
    Arguments as for :func:`skeleton_size`.
    """
    size = max(skeleton_size(offsets, parents, skip), 1e-12)
    units = np.array(_KNOWN_UNITS)
    return float(units[np.argmin(np.abs(np.log(size * units / 1.8)))])


@functools.lru_cache(maxsize=128)
def _channel_plan(
    channels: tuple[tuple[str, ...], ...],
) -> tuple[np.ndarray, np.ndarray, dict[str, tuple[list[int], np.ndarray]]]:
    """Where each value column goes: position targets ``(joint, axis)`` with their columns, and per
    rotation order the joints and their ``(Jg, len(order))`` columns. Memoized; read-only."""
    pos_cols: list[int] = []
    pos_dst: list[int] = []  # flat index joint * 3 + axis
    groups: dict[str, tuple[list[int], list[list[int]]]] = {}
    col = 0
    for i, chans in enumerate(channels):
        rot_cols: list[int] = []
        order = ""
        for c in chans:
            if c[1] == "p":  # "Xposition"
                pos_cols.append(col)
                pos_dst.append(3 * i + "XYZ".index(c[0]))
            else:
                rot_cols.append(col)
                order += c[0]
            col += 1
        if order:
            joints, cols = groups.setdefault(order, ([], []))
            joints.append(i)
            cols.append(rot_cols)
    plan = {order: (joints, np.asarray(cols, dtype=np.intp)) for order, (joints, cols) in groups.items()}
    return np.asarray(pos_cols, dtype=np.intp), np.asarray(pos_dst, dtype=np.intp), plan


def _local_arrays(hier: ParsedHierarchy, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local translations ``(F, J, 3)`` in file units (offsets where a joint has no position channels) and
    rotations ``(F, J, 4)`` of the frame ``values`` ``(F, channels)``."""
    frames = values.shape[0]
    j = len(hier.names)
    offsets = np.asarray(hier.offsets, dtype=np.float64)
    pos_cols, pos_dst, groups = _channel_plan(tuple(hier.channels))
    if pos_dst.size == 3 * j and np.array_equal(pos_dst, np.arange(3 * j)):
        flat = values[:, pos_cols]  # every joint has X, Y, Z positions, in order (a fresh copy)
    else:
        flat = np.empty((frames, j * 3))
        flat[:] = offsets.reshape(-1)
        flat[:, pos_dst] = values[:, pos_cols]
    translations = flat.reshape(frames, j, 3)
    if len(groups) == 1 and len(next(iter(groups.values()))[0]) == j:
        order, (_, cols) = next(iter(groups.items()))
        if len(order) == 3 and len(set(order)) == 3:
            # gather, convert to half angles in rad and lay out one row per axis, in one pass
            # (3, F, J) C-ordered: the conversion's ~20 array operations then run as flat loops (the
            # gather's own layout is joints-last per axis; 10 % slower there)
            half = np.multiply(values[:, cols.T].transpose(1, 0, 2), np.pi / 360.0, order="C")
            rotations = quat_from_half_angles(half, order)  # (F, J, 4)
        else:
            rotations = quat_from_euler(np.radians(values[:, cols]), order)
    else:
        rotations = np.zeros((frames, j, 4))
        rotations[..., 0] = 1.0
        for order, (joints, cols) in groups.items():
            rotations[:, joints] = quat_from_euler(np.radians(values[:, cols]), order)
    return translations, rotations


@functools.lru_cache(maxsize=128)
def _profile_of(names: tuple[str, ...]) -> SkeletonProfile | None:
    """:func:`~artimo.motion.profiles.profile_for_names` of a rig's joint names (the built-in profiles),
    memoized: a pure function of the names, ~20 us a call otherwise."""
    return profile_for_names(names)


def _file_scale(hier: ParsedHierarchy, translations: np.ndarray, profile, source: str) -> float:
    """Metres per file unit: the matching profile's when its bones come out plausible, else estimated."""
    j = len(hier.names)
    floating = {i for i in range(1, j) if hier.parents[i] == 0 and any(c[1] == "p" for c in hier.channels[i])}
    bones = np.concatenate([translations[0], np.reshape([off for _, off in hier.end_sites], (-1, 3))])
    tree = list(hier.parents) + [p for p, _ in hier.end_sites]
    lengths = np.linalg.norm(bones, axis=1)
    lengths[[0, *floating]] = 0.0
    total = float(lengths.sum())  # all bones, file units
    if profile is not None and _PLAUSIBLE_BONES_M[0] <= total * profile.unit_scale <= _PLAUSIBLE_BONES_M[1]:
        return float(profile.unit_scale)
    scale = estimate_scale(bones, tree, floating)
    if profile is not None:
        log.warning(
            "%s: matches profile %r but its unit scale %g would make the bones %.2f m long in all;"
            " using %g metres per unit",
            source,
            profile.name,
            profile.unit_scale,
            total * profile.unit_scale,
            scale,
        )
    else:
        log.info("%s: no skeleton profile matches; guessed %g metres per unit", source, scale)
    return scale


def _build_motion(
    hier: ParsedHierarchy, values: np.ndarray, fps: float, source: str, config: BVHConfig
) -> Motion:
    translations, rotations = _local_arrays(hier, values)
    profile = _profile_of(tuple(hier.names))
    scale = config.scale
    if scale is None:
        scale = _file_scale(hier, translations, profile, source)
    if not (math.isfinite(scale) and scale > 0):
        raise BVHError(f"BVHConfig.scale must be a positive number of metres per unit, got {scale}", source)
    translations *= scale
    offsets = np.asarray(hier.offsets, dtype=np.float64) * scale
    end_off = np.reshape([off for _, off in hier.end_sites], (-1, 3)) * scale
    up = config.up_axis
    if up == "auto":
        up, evidence = detect_up_axis(
            hier.names, hier.parents, offsets, rotations[0], translations[0], profile
        )
        if up != "y":
            log.info(
                "%s: Z up (the head is above the feet along Z in the %s); turned to Y up", source, evidence
            )
    if up == "z":
        rotations, translations, offsets, end_off = z_up_to_y_up(rotations, translations, offsets, end_off)
    ends = tuple((p, tuple(off)) for (p, _), off in zip(hier.end_sites, end_off.tolist(), strict=True))
    # the parser has checked the hierarchy (unique names, parents first, one root, known channels)
    skeleton = Skeleton._trusted(
        tuple(hier.names),
        tuple(hier.parents),
        offsets,
        tuple(hier.channels),
        tuple(sorted(ends, key=lambda e: e[0])),
    )
    return Motion(skeleton, rotations, translations, fps, float(scale), source)

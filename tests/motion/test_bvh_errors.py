"""Malformed BVH files raise BVHError naming the file and the line; fuzzed files never crash otherwise."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from artimo.errors import BVHError
from artimo.motion import BVHConfig, Motion, parse_bvh, read_bvh
from motion_factory import TINY_BVH

LINES = TINY_BVH.splitlines()


def _edit(line: int, new: str | None) -> str:
    """TINY_BVH with 1-based ``line`` replaced by ``new`` (deleted when None)."""
    lines = list(LINES)
    if new is None:
        del lines[line - 1]
    else:
        lines[line - 1] = new
    return "\n".join(lines) + "\n"


CASES = {
    "truncated mid frame": (TINY_BVH[: TINY_BVH.rindex("8.0")], 30, "has 10 values, expected 12"),
    "truncated block": (_edit(30, None), 30, "truncated motion block: 2 frame lines, expected 3"),
    "extra value": (_edit(29, LINES[28] + " 1.0"), 29, "has 13 values, expected 12"),
    "missing value": (_edit(28, LINES[27].rsplit(" ", 1)[0]), 28, "has 11 values"),
    "extra frame": (TINY_BVH + LINES[-1] + "\n", 31, "more frame lines"),
    "non-numeric": (
        _edit(28, LINES[27].replace("20.0", "abc")),
        28,
        "non-numeric value 'abc' in frame 1, column 5",
    ),
    "nan": (_edit(29, LINES[28].replace("6.0", "nan", 1)), 29, "non-finite value 'nan'"),
    "inf offset": (_edit(8, "\t\tOFFSET 0.0 inf 0.0"), 8, "finite number"),
    "missing MOTION": (TINY_BVH[: TINY_BVH.index("MOTION")], 25, "missing MOTION"),
    "missing HIERARCHY": (_edit(1, None), 1, "missing HIERARCHY"),
    "not a bvh": ("hello world\n", 1, "not a BVH file"),
    "zero frames": (_edit(26, "Frames: 0"), 26, "zero frames"),
    "bad frame count": (_edit(26, "Frames: three"), 26, "integer frame count"),
    "missing Frames": (_edit(26, None), 26, "expected 'Frames: N'"),
    "bad frame time": (_edit(27, "Frame Time: -0.5"), 27, "bad Frame Time '-0.5'"),
    "nan frame time": (_edit(27, "Frame Time: nan"), 27, "bad Frame Time"),
    "missing brace": (_edit(14, None), 23, "unbalanced braces: joint 'Hips' is not closed"),
    "extra brace": (_edit(24, "}\n}"), 25, "unexpected '}' after the root"),
    "duplicate joint": (
        _edit(15, "\tJOINT Spine"),
        15,
        "duplicate joint name 'Spine' (first defined on line 6)",
    ),
    "bad channel": (
        _edit(9, "\t\tCHANNELS 3 Zrotation Yrotaton Xrotation"),
        9,
        "bad channel name 'Yrotaton'",
    ),
    "channel count": (_edit(9, "\t\tCHANNELS 4 Zrotation Yrotation Xrotation"), 10, "bad channel name 'End'"),
    "bad offset": (_edit(17, "\t\tOFFSET 10.0 x 0.0"), 17, "expected a number for joint 'Leg' OFFSET y"),
    "no offset": (_edit(17, None), 18, "expected OFFSET before its children"),
    "two roots": (_edit(24, "}\nROOT Other\n{\nOFFSET 0 0 0\n}"), 25, "second ROOT"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_malformed_file_names_file_and_line(tmp_path: Path, name: str) -> None:
    text, line, message = CASES[name]
    path = tmp_path / "broken.bvh"
    path.write_text(text)
    with pytest.raises(BVHError) as exc:
        read_bvh(path, BVHConfig(scale=0.01))
    err = exc.value
    assert err.path == str(path)
    assert message in str(err)
    assert err.line == line, str(err)
    assert str(err).startswith(f"{path}:{line}: ")


def test_missing_file_and_bad_utf8(tmp_path: Path) -> None:
    with pytest.raises(BVHError, match="cannot read the file") as exc:
        read_bvh(tmp_path / "nope.bvh")
    assert "nope.bvh" in str(exc.value)
    bad = TINY_BVH.replace("Spine", "Sp\udcffine").encode("utf-8", "surrogateescape")
    with pytest.raises(BVHError, match="not valid UTF-8") as exc:
        parse_bvh(bad, "x.bvh")
    assert exc.value.line == 6


def test_unusual_but_valid_layout_loads() -> None:
    """A byte order mark, braces on the joint line, CRLF line ends, blank lines, tabs and a joint
    name with spaces."""
    text = TINY_BVH.replace("ROOT Hips\n{", "ROOT Hips {").replace("JOINT Leg", "JOINT Left Leg")
    text = text.replace("\n", "\r\n").replace("Frame Time", "\r\nFrame Time")
    m = parse_bvh(b"\xef\xbb\xbf" + text.encode(), "crlf.bvh", BVHConfig(scale=0.01))
    assert m.skeleton.names == ("Hips", "Spine", "Left Leg") and m.num_frames == 3


# ---- property-based: mutated files either load correctly or raise BVHError -----------------------

TOKENS = [
    "",
    "0",
    "-1",
    "1e400",
    "nan",
    "inf",
    "abc",
    "{",
    "}",
    "JOINT",
    "ROOT",
    "End",
    "Site",
    "OFFSET",
    "CHANNELS",
    "6",
    "MOTION",
    "Frames:",
    "Frame Time:",
    "Xrotation",
    "Yposition",
    "HIERARCHY",
    "\t",
    "\n",
]


@st.composite
def mutated(draw: st.DrawFn) -> bytes:
    data = bytearray(TINY_BVH.encode())
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["del_byte", "del_line", "dup_line", "token", "insert"]))
        lines = bytes(data).split(b"\n")
        if kind == "del_byte" and data:
            i = draw(st.integers(0, len(data) - 1))
            del data[i]
        elif kind in ("del_line", "dup_line"):
            i = draw(st.integers(0, len(lines) - 1))
            if kind == "del_line":
                del lines[i]
            else:
                lines.insert(i, lines[i])
            data = bytearray(b"\n".join(lines))
        elif kind == "token":
            i = draw(st.integers(0, len(lines) - 1))
            toks = lines[i].split()
            if toks:
                k = draw(st.integers(0, len(toks) - 1))
                toks[k] = draw(st.sampled_from(TOKENS)).encode()
                lines[i] = b" ".join(toks)
            data = bytearray(b"\n".join(lines))
        else:
            i = draw(st.integers(0, len(data)))
            data[i:i] = draw(st.binary(min_size=1, max_size=4))
    return bytes(data)


@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_files_load_or_raise_bvherror(data: bytes) -> None:
    try:
        m = parse_bvh(data, "fuzz.bvh")
    except BVHError as exc:
        assert str(exc).startswith("fuzz.bvh")
        return
    assert isinstance(m, Motion)
    f, j = m.num_frames, m.skeleton.num_joints
    assert f >= 1 and j >= 1
    assert m.rotations.shape == (f, j, 4) and m.translations.shape == (f, j, 3)
    assert np.isfinite(m.rotations).all() and np.isfinite(m.translations).all()
    np.testing.assert_allclose(np.linalg.norm(m.rotations, axis=-1), 1.0, atol=1e-9)
    assert np.isfinite(m.fps) and m.fps > 0 and m.scale > 0

"""The fixed-point motion-block parser gives numpy.loadtxt's values to the bit, or declines."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from artimo.motion import bvh_read, read_bvh
from artimo.motion.bvh_numbers import parse_any, parse_fixed_point, parse_values
from artimo.motion.bvh_read import _MOTION_RE, _find_motion

# what precedes a motion block: bytes of any value (the words before the first dot read them), then LF
PREFIX = b"HIERARCHY \xc3\xa9\xff\x80 9999\nFrame Time: 0.0333333\n"


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _check(block: bytes, frames: int, ncols: int) -> np.ndarray | None:
    """Both paths on ``block``; asserts the fast one is loadtxt's result or None; returns the fast one."""
    data = PREFIX + block
    old = parse_any(data, len(PREFIX), frames, ncols)
    fast = parse_fixed_point(data, len(PREFIX), frames, ncols)
    if fast is not None:
        assert _same(fast, old), (block[:200], frames, ncols)
    assert _same(parse_values(data, len(PREFIX), frames, ncols), old)
    return fast


@st.composite
def blocks(draw: st.DrawFn) -> tuple[bytes, int, int, bool]:
    """A motion block as exporters write it, with random formatting; True where the fast path must
    take it (plain fixed-point values with the same decimals)."""
    frames = draw(st.integers(1, 6))
    ncols = draw(st.integers(1, 7))
    magnitude = draw(st.sampled_from([1e-7, 1e-3, 1.0, 180.0, 1e4, 1e6, 1e9]))
    values = draw(
        st.lists(
            st.floats(-magnitude, magnitude, allow_nan=False) | st.sampled_from([0.0, -0.0, 0.5, -90.0]),
            min_size=frames * ncols,
            max_size=frames * ncols,
        )
    )
    style = draw(st.sampled_from(["fixed", "fixed", "g", "e", "int", "mixed"]))
    decimals = draw(st.integers(0, 8))
    fmt = {"fixed": f"%.{decimals}f", "g": "%g", "e": "%.4e", "int": "%.0f", "mixed": "%.4g"}[style]
    sep = draw(st.sampled_from([" ", " ", "  ", "\t"]))
    eol = draw(st.sampled_from(["\n", "\n", " \n", "\r\n", "\n\n", "\n   \n"]))
    lead = draw(st.sampled_from(["", "", " ", "\t"]))
    toks = [fmt % v for v in values]
    if draw(st.booleans()):  # leading zeros or a plus sign on one value
        i = draw(st.integers(0, len(toks) - 1))
        toks[i] = draw(st.sampled_from(["0", "00", "+"])) + toks[i].lstrip("-")
    lines = [lead + sep.join(toks[r * ncols : (r + 1) * ncols]) for r in range(frames)]
    text = eol.join(lines) + draw(st.sampled_from(["", "\n", "\n\n", " "]))
    int_digits = max(len(t.lstrip("-").split(".")[0]) for t in toks)
    plain = all(t.lstrip("-")[:1].isdigit() for t in toks)
    fast = style == "fixed" and 1 <= decimals <= 6 and int_digits <= 6 and plain
    return text.encode(), frames, ncols, fast


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(blocks())
def test_generated_blocks_match_loadtxt(case: tuple[bytes, int, int, bool]) -> None:
    block, frames, ncols, fast = case
    got = _check(block, frames, ncols)
    if fast:
        assert got is not None, block[:200]  # the path must actually be taken where it applies


MUTATIONS = [b"", b" ", b"\n", b"-", b".", b"/", b"0", b"5", b"e", b"+", b"\r", b"\t", b"\x00", b"\x0b", b"\xff"]


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(blocks(), st.lists(st.tuples(st.integers(0, 10_000), st.sampled_from(MUTATIONS), st.booleans()), max_size=3))
def test_mutated_blocks_match_loadtxt(case: tuple[bytes, int, int, bool], edits) -> None:
    """Inserted or replaced bytes, wrong counts: the fast path declines or agrees with loadtxt."""
    block, frames, ncols, _ = case
    data = bytearray(block)
    for pos, byte, replace in edits:
        i = pos % (len(data) + 1)
        data[i : i + (1 if replace else 0)] = byte
    _check(bytes(data), frames, ncols)
    _check(bytes(data), frames + 1, ncols)
    if ncols > 1:
        _check(bytes(data), frames, ncols - 1)


@pytest.mark.parametrize(
    ("block", "frames"),
    [
        (b"-0.000000 0.000000\n", 1),  # negative zero keeps its sign
        (b"1.50 2.25\n-3.12 4.00", 2),  # no line end at the end of the file
        (b"999999.999999 -999999.999999\n", 1),  # the largest value the path takes
        (b"0.1 0.2\n0.3 0.7\n", 2),  # decimals that are not binary fractions
        (b"0.1 0.2\r\n\r\n0.3\t0.7 \r\n", 2),  # CRLF, a blank line, a tab, a trailing blank
        (b"0.1 0.2\n\n0.3 0.4", 2),  # a blank line and no line end at the end
    ],
)
def test_edge_values(block: bytes, frames: int) -> None:
    got = _check(block, frames, 2)
    assert got is not None
    assert np.signbit(got).ravel().tolist() == [t.startswith(b"-") for t in block.split()]


@pytest.mark.parametrize(
    "block",
    [
        b"1.0 2.0\n3.0\n",  # a short line
        b"1.0 2.0 3.0\n",  # three values on the line of two
        b"1.0 2.0\n3.0 4.0\n5.0 6.0\n",  # a line more than the frames
        b"1.0 2.0.0\n",  # two dots in one value
        b"1.0 -2\n",  # no dot
        b"1.0 --2.0\n",  # two signs
        b"1.0 2-2.0\n",  # a sign inside a value
        b"1.0 1234567.0\n",  # 7 integer digits
        b"1.0 .5\n",  # no integer digit
        b"1.0 2.0e1\n",  # an exponent
        b"1.00 2.0\n",  # decimals that differ
    ],
)
def test_declines_what_it_does_not_prove(block: bytes) -> None:
    assert parse_fixed_point(PREFIX + block, len(PREFIX), 1, 2) is None


def test_real_takes_match_the_loadtxt_reader(bandai_files: list[Path], monkeypatch) -> None:
    """A few real takes: the fast path is taken and the whole reader's output is bit-identical."""
    picks = bandai_files[:: max(1, len(bandai_files) // 6)][:6]
    fast = [read_bvh(f) for f in picks]
    for f in picks:
        data = f.read_bytes()
        start = data.index(b"\n", data.index(b"Frame Time:")) + 1
        frames = int(data[data.index(b"Frames:") + 7 : data.index(b"Frame Time:")])
        ncols = data[:start].count(b"position") + data[:start].count(b"rotation")
        assert parse_fixed_point(data, start, frames, ncols) is not None, f
    monkeypatch.setattr(bvh_read, "parse_values", parse_any)
    for f, m in zip(picks, fast, strict=True):
        old = read_bvh(f)
        for a, b in ((m.rotations, old.rotations), (m.translations, old.translations)):
            assert a.tobytes() == b.tobytes(), f
        assert m.skeleton.offsets.tobytes() == old.skeleton.offsets.tobytes()


@pytest.mark.parametrize("pad", range(8))
@pytest.mark.parametrize("end", [b"", b"\n", b" ", b"\n\n"])
def test_values_at_every_alignment_and_at_the_end_of_the_data(pad: int, end: bytes) -> None:
    """The words around each dot are put together from aligned 8-byte words; the values whose 16
    bytes reach past the last whole word are read from the bytes: every alignment, every ending."""
    block = b"-1.250000 22.000001 -333.999999\n4.000000 -0.000000 999999.999999" + end
    data = PREFIX + b"#" * pad + b"\n" + block
    start = len(data) - len(block)
    fast = parse_fixed_point(data, start, 2, 3)
    assert fast is not None
    assert _same(fast, parse_any(data, start, 2, 3))
    assert fast.ravel().tolist() == [-1.25, 22.000001, -333.999999, 4.0, -0.0, 999999.999999]


def test_motion_is_the_first_line_of_just_that_word() -> None:
    """The MOTION line is found only among the lines holding the word: a joint named after it and a
    word that merely contains it come first, and are skipped as the regex alone would skip them."""
    data = b"HIERARCHY\nROOT MOTIONLESS\n{\n  OFFSET 0 0 0\n  xMOTION\n}\n  MOTION \r\nFrames: 1\nMOTION\n"
    got, want = _find_motion(data), _MOTION_RE.search(data)
    assert got is not None and want is not None and got.span() == want.span()
    assert _find_motion(b"HIERARCHY\nROOT MOTIONLESS\n") is None

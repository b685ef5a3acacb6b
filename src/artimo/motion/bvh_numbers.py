"""Parsing a BVH MOTION block's numbers into an ``(F, C)`` float64 array.

Two paths, the same result to the bit:

- :func:`parse_fixed_point`: blocks written the way exporters write them (``-?d.ddd``: an optional
  minus, 1 to 6 integer digits, a dot and the same 1 to 6 decimals in every value, separated by
  spaces, tabs and newlines). It finds the dots with numpy, reads the 8 bytes either side of each as
  a ``uint64`` word, checks and converts the digits in those words with SWAR arithmetic (all values
  at once, no per-value Python and no ``strtod``), and proves the layout with counts: the value
  spans it read are disjoint and their lengths add up to the block's non-blank bytes, so nothing
  else is there, and every line holds exactly ``C`` of them. The integer ``N`` of all the digits is
  exact (``N < 10**12``), and so is ``10**D``; one IEEE division ``N / 10**D`` is therefore the
  correctly rounded value of the decimal, which is what ``strtod`` (``numpy.loadtxt``) returns.
- :func:`parse_any` (``numpy.loadtxt``, any float syntax): everything the first path declines.

docs/tuning-bvh.md has the alternatives measured (``numpy.fromstring``, ``bytes.split``, ...).
"""

from __future__ import annotations

import io
import warnings

import numpy as np

__all__ = ["parse_any", "parse_fixed_point", "parse_values"]

_U = np.uint64
_HIGH = _U(0x8080808080808080)  # the high bit of every byte
_ZEROS = _U(0x3030303030303030)  # "00000000"
_P50 = _U(0x5050505050505050)  # + 0x50 sets a byte's high bit iff the byte is >= "0" (bytes <= 0x7F)
_M = _U(0x000000FF000000FF)
_C1 = _U(100 + (1000000 << 32))
_C2 = _U(1 + (10000 << 32))
_MAX_DECIMALS = 6  # the dot, the decimals and the blank after them fit one 8-byte word
_TWO52 = float(2**52)
_TWO52_BITS = _U(0x4330000000000000)  # the float64 2**52
_WORD = np.dtype("<u8")  # the byte order the SWAR arithmetic assumes, on any machine


def parse_values(data: bytes, start: int, frames: int, ncols: int) -> np.ndarray | None:
    """``(frames, ncols)`` finite values of the motion block ``data[start:]`` (any float syntax), or
    None if it does not hold exactly that (the caller then diagnoses the first bad line)."""
    values = parse_fixed_point(data, start, frames, ncols)
    if values is None:
        values = parse_any(data, start, frames, ncols)
    return values


def parse_any(data: bytes, start: int, frames: int, ncols: int) -> np.ndarray | None:
    """As :func:`parse_values`, with ``numpy.loadtxt`` (any float syntax, ~50-190 MB/s of one core)."""
    # single spaces (most exporters) parse ~3 % faster with an explicit delimiter; anything else
    # (tabs, runs of spaces, leading or trailing blanks) fails there and is read as any whitespace
    for delimiter in (" ", None):
        stream = io.BytesIO(data)  # shares the bytes' buffer: no copy
        stream.seek(start)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # an empty block warns
                values = np.loadtxt(
                    stream, dtype=np.float64, ndmin=2, comments=None, delimiter=delimiter, quotechar=None
                )
        except (ValueError, TypeError, OverflowError):
            continue
        if values.shape == (frames, ncols) and np.isfinite(values).all():
            return values
    return None


def parse_fixed_point(data: bytes, start: int, frames: int, ncols: int) -> np.ndarray | None:
    """As :func:`parse_values` for blocks of ``-?d.ddd`` values with the same number of decimals;
    None for anything else (another syntax, or a block that is not ``frames`` lines of ``ncols``)."""
    block = np.frombuffer(data, np.uint8)[start:]
    nonblank = _count_nonblank(data, block)
    count = frames * ncols
    if nonblank < 0 or count <= 0:
        return None
    dots = np.flatnonzero(block == 46)  # "."
    if dots.size != count:
        return None
    dots += start
    if dots[0] < 8 or start < 1 or data[start - 1] not in b"\n":
        return None
    if not _lines_hold(block, dots, start, frames, ncols):
        return None
    buf = np.frombuffer(data, np.uint8)
    if dots[-1] + 8 > buf.size:  # the last value ends the file: pad it with a blank
        buf = np.concatenate([buf, np.full(8, 32, np.uint8)])
    # words[i]: the 8 bytes from i on, as a little-endian uint64 (byte 0 = data[i]), read-only views;
    # after[i] = words[i + 8]
    words = np.ndarray((buf.size - 15,), _WORD, buf, 0, (1,))
    after = np.ndarray((buf.size - 15,), _WORD, buf, 8, (1,))
    dots -= 8  # where the 8 bytes before each dot start
    fraction, decimals = _fractions(after, dots)
    if fraction is None:
        return None
    parsed = _integer_parts(words, dots)
    if parsed is None:
        return None
    number, signs, span = parsed  # N = integer part, then the decimals appended below
    if span + count * (1 + decimals) != nonblank:
        return None  # something outside the values' spans: another syntax, or junk
    number *= _U(10**decimals)
    number += fraction
    # to float64 in place and exactly (N < 2**52): the bits of 2**52 + N, minus 2**52
    number |= _TWO52_BITS
    values = number.view(np.float64)
    values -= _TWO52
    values /= float(10**decimals)  # exact / exact: the correctly rounded decimal
    number |= signs  # the sign bit: "-0.000000" is -0.0, as strtod reads it
    return values.reshape(frames, ncols)


def _count_nonblank(data: bytes, block: np.ndarray) -> int:
    """The block's bytes other than space, tab, CR and LF, when all of them are ``-./0-9`` (and every
    CR starts a CRLF); else -1."""
    nonblank = int(np.count_nonzero(np.subtract(block, 45, dtype=np.uint8) < 13))  # "-./0123456789"
    blank = int(np.count_nonzero(block == 32)) + int(np.count_nonzero(block == 10))
    if nonblank + blank != block.size:
        start = len(data) - block.size
        tabs, crs = data.count(b"\t", start), data.count(b"\r", start)
        if nonblank + blank + tabs + crs != block.size or crs != data.count(b"\r\n", start):
            return -1
    return nonblank


def _lines_hold(block: np.ndarray, dots: np.ndarray, start: int, frames: int, ncols: int) -> bool:
    """Whether ``frames`` lines hold ``ncols`` dots each and all other lines none (blank lines)."""
    ends = np.flatnonzero(block == 10)
    ends += start
    if ends.size in (frames - 1, frames):  # no blank lines: line r ends after its last dot, before the next
        last, first = dots[ncols - 1 :: ncols], dots[ncols::ncols]
        if (last[: ends.size] < ends).all() and (ends[: frames - 1] < first).all():
            return True  # else count per line (a blank line and no LF at the end)
    per_line = np.diff(np.searchsorted(dots, ends), prepend=0, append=dots.size)
    return int(np.count_nonzero(per_line == ncols)) == frames and int(np.count_nonzero(per_line)) == frames


def _swar8(v: np.ndarray, scratch: np.ndarray) -> np.ndarray:
    """In place: 8 ASCII digits per word (byte 0 the most significant) -> their integer value."""
    v -= _ZEROS
    np.right_shift(v, _U(8), out=scratch)
    v *= _U(10)
    v += scratch  # pairs of digits in every other byte
    np.right_shift(v, _U(16), out=scratch)
    scratch &= _M
    scratch *= _C2
    v &= _M
    v *= _C1
    v += scratch
    v >>= _U(32)
    return v


def _fractions(after: np.ndarray, before: np.ndarray) -> tuple[np.ndarray | None, int]:
    """The decimals after every dot (at ``before + 8``) as integers ``(K,)``, and their count D (the
    same for all, at most 6, each value followed by a blank); None if the values differ in that or have
    no digit there."""
    lo = after[before]  # ".ddddddX": the dot, its decimals and what follows
    first = int(lo[0])
    decimals = 0
    while decimals < 7 and 48 <= (first >> (8 * (decimals + 1))) & 0xFF <= 57:
        decimals += 1
    if not 1 <= decimals <= _MAX_DECIMALS:
        return None, 0
    # bytes 1..D must be digits (>= "0": + 0x50 sets the high bit), byte D + 1 a blank (< "-": + 0x53
    # leaves it clear); no carries, as every byte of the block is <= "9"
    add = _U(int.from_bytes(b"\x00" + b"\x50" * decimals + b"\x53", "little"))
    mask = _U(int.from_bytes(b"\x00" + b"\x80" * (decimals + 1), "little"))
    want = _U(int.from_bytes(b"\x00" + b"\x80" * decimals, "little"))
    scratch = np.add(lo, add)
    scratch &= mask
    scratch ^= want
    if scratch.any():
        return None, 0
    # the decimals to the top bytes, "0" below them: an 8-digit word of value ddd
    below = _U((1 << (8 * (8 - decimals))) - 1)
    lo <<= _U(8 * (7 - decimals))
    lo &= ~below
    lo |= _ZEROS & below
    return _swar8(lo, scratch), decimals


def _integer_parts(words: np.ndarray, before: np.ndarray) -> tuple[np.ndarray, np.ndarray, int] | None:
    """The digits before every dot (at ``before + 8``) as integers ``(K,)``, the sign bits ``(K,)``
    (bit 63 where a "-" precedes them) and the summed length of the values' integer parts with their
    signs; None if a value has no digit or more than 6 there."""
    hi = words[before]  # "  -12345": the 8 bytes before the dot
    scratch = np.add(hi, _P50)
    np.invert(scratch, out=scratch)
    scratch &= _HIGH  # the high bit of the bytes that are not digits
    # the highest such byte j (the byte before the digits) from the float exponent: bit 8 j + 7
    top = scratch.astype(np.float64).view(np.int64)
    top >>= 52
    top -= 1023
    if int(top.min()) < 15 or int(top.max()) > 55:  # 1 to 6 digits (none would read as -1023)
        return None
    shift = top.view(np.uint64)
    shift -= _U(7)  # 8 j
    digits = int(before.size * 7 - int(shift.sum()) // 8)  # sum of 7 - j
    sign = np.right_shift(hi, shift, out=scratch)
    sign &= _U(0xFF)
    sign ^= _U(45)  # 0 where the byte before the digits is "-"
    sign -= _U(1)
    sign >>= _U(63)  # 1 there, else 0
    negatives = int(np.count_nonzero(sign))
    sign <<= _U(63)
    # everything up to byte j becomes "0" (0xFF there, then xor 0xCF): the digits' word
    low = np.left_shift(_U(256), shift, out=shift)
    low -= _U(1)
    hi |= low
    low &= ~_ZEROS
    hi ^= low
    return _swar8(hi, low), sign, digits + negatives

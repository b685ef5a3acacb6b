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
_U8_MINUS, _U8_13 = np.uint8(45), np.uint8(13)  # "-", and the number of bytes "-./0123456789"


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
    count = frames * ncols
    if count <= 0 or start < 1 or data[start - 1] != 10:  # the block starts a line
        return None
    block = np.frombuffer(data, np.uint8)[start:]
    mask = np.equal(block, 46)  # "."; the one byte-sized temporary, reused by _scan
    dots = np.flatnonzero(mask)
    if dots.size != count:
        return None
    scanned = _scan(data, block, mask)
    if scanned is None:
        return None
    nonblank, ends = scanned
    del mask  # freed before the word arrays are made: fewer fresh pages
    dots += start
    if dots[0] < 8 or not _lines_hold(dots, ends, frames, ncols):
        return None
    hi, lo, scratch = _words(data, dots)  # the 8 bytes before each dot and the 8 from it on
    decimals = _fractions(lo, scratch)
    if decimals == 0:
        return None
    parsed = _integer_parts(hi, scratch, dots.view(np.float64))  # dots: free after _words
    if parsed is None:
        return None
    signs, span = parsed  # hi: N = the integer part, the decimals appended below
    if span + count * (1 + decimals) != nonblank:
        return None  # something outside the values' spans: another syntax, or junk
    number = hi
    number *= _U(10**decimals)
    number += lo
    # to float64 in place and exactly (N < 2**52): the bits of 2**52 + N, minus 2**52
    number |= _TWO52_BITS
    values = number.view(np.float64)
    values -= _TWO52
    values /= float(10**decimals)  # exact / exact: the correctly rounded decimal
    number |= signs  # the sign bit: "-0.000000" is -0.0, as strtod reads it
    return values.reshape(frames, ncols)


def _scan(data: bytes, block: np.ndarray, mask: np.ndarray) -> tuple[int, np.ndarray] | None:
    """The number of the block's bytes other than space, tab, CR and LF and the positions in ``data``
    of its LFs, when all of them are ``-./0-9`` (and every CR starts a CRLF); else None. ``mask`` (a
    bool array of the block's size) is overwritten."""
    shifted = mask.view(np.uint8)
    np.subtract(block, _U8_MINUS, out=shifted)  # wraps around: "-./0123456789" become 0..12
    np.less(shifted, _U8_13, out=mask)
    nonblank = int(np.count_nonzero(mask))
    np.equal(block, 32, out=mask)
    spaces = int(np.count_nonzero(mask))
    np.equal(block, 10, out=mask)
    ends = np.flatnonzero(mask)
    start = len(data) - block.size
    ends += start
    if nonblank + spaces + ends.size != block.size:
        tabs, crs = data.count(b"\t", start), data.count(b"\r", start)
        if nonblank + spaces + ends.size + tabs + crs != block.size or crs != data.count(b"\r\n", start):
            return None
    return nonblank, ends


def _lines_hold(dots: np.ndarray, ends: np.ndarray, frames: int, ncols: int) -> bool:
    """Whether ``frames`` lines hold ``ncols`` dots each and all other lines none (blank lines), the
    lines ending at the LFs ``ends``."""
    if ends.size in (frames - 1, frames):  # no blank lines: line r ends after its last dot, before the next
        last, first = dots[ncols - 1 :: ncols], dots[ncols::ncols]
        if (last[: ends.size] < ends).all() and (ends[: frames - 1] < first).all():
            return True  # else count per line (a blank line and no LF at the end)
    per_line = np.diff(np.searchsorted(dots, ends), prepend=0, append=dots.size)
    return int(np.count_nonzero(per_line == ncols)) == frames and int(np.count_nonzero(per_line)) == frames


def _words(data: bytes, dots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(hi, lo, free)``: the 8 bytes before every dot and the 8 from it on, as little-endian
    ``uint64`` ``(K,)`` (byte 0 = the first byte), bytes past the end of ``data`` read as blanks, and a
    free ``(K,)`` ``uint64`` array. ``dots`` (positions in ``data``, each >= 8) is overwritten.

    Each word is put together from the two aligned words it straddles: 3 gathers of aligned words
    and 8 shifts, ~2x faster in numpy than gathering 8-byte words at byte offsets."""
    whole = len(data) // 8
    aligned = np.frombuffer(data, _WORD, count=whole)
    # the values whose 16 bytes reach into the last, partial word: exactly, from the bytes (a few at most)
    tail = dots[int(np.searchsorted(dots, 8 * whole - 8)) :].tolist()
    first = dots
    first -= 8  # where each value's 16 bytes start
    index = first >> 3
    shift = first.view(np.uint64)
    shift &= _U(7)
    shift <<= _U(3)  # bits to shift right: 8 * (first % 8)
    w0 = aligned.take(index, mode="clip")
    index += 1
    w1 = aligned.take(index, mode="clip")
    index += 1
    w2 = aligned.take(index, mode="clip")
    rest = index.view(np.uint64)
    np.subtract(_U(64), shift, out=rest)  # (a shift by 64 gives 0 in numpy)
    w0 >>= shift
    w2 <<= rest
    np.left_shift(w1, rest, out=rest)
    w0 |= rest
    w1 >>= shift
    w1 |= w2
    for i, at in enumerate(tail, start=dots.size - len(tail)):
        w0[i] = int.from_bytes(data[at - 8 : at], "little")
        w1[i] = int.from_bytes(data[at : at + 8].ljust(8, b" "), "little")
    return w0, w1, w2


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


def _fractions(lo: np.ndarray, scratch: np.ndarray) -> int:
    """Turns the words ``lo`` ``(K,)`` from every dot on (``".ddddddX"``) into the integers of their
    decimals, in place, and returns their count D (the same for all, at most 6, each value followed
    by a blank); 0 (``lo`` then undefined) if the values differ in that or have no digit there.
    ``scratch``: a ``(K,)`` ``uint64`` array, overwritten."""
    first = int(lo[0])
    decimals = 0
    while decimals < 7 and 48 <= (first >> (8 * (decimals + 1))) & 0xFF <= 57:
        decimals += 1
    if not 1 <= decimals <= _MAX_DECIMALS:
        return 0
    # bytes 1..D must be digits (>= "0": + 0x50 sets the high bit), byte D + 1 a blank (< "-": + 0x53
    # leaves it clear); no carries, as every byte of the block is <= "9"
    add = _U(int.from_bytes(b"\x00" + b"\x50" * decimals + b"\x53", "little"))
    mask = _U(int.from_bytes(b"\x00" + b"\x80" * (decimals + 1), "little"))
    want = _U(int.from_bytes(b"\x00" + b"\x80" * decimals, "little"))
    np.add(lo, add, out=scratch)
    scratch &= mask
    scratch ^= want
    if scratch.any():
        return 0
    # the decimals to the top bytes, "0" below them: an 8-digit word of value ddd
    below = _U((1 << (8 * (8 - decimals))) - 1)
    lo <<= _U(8 * (7 - decimals))
    lo &= ~below
    lo |= _ZEROS & below
    _swar8(lo, scratch)
    return decimals


def _integer_parts(hi: np.ndarray, scratch: np.ndarray, free: np.ndarray) -> tuple[np.ndarray, int] | None:
    """Turns the words ``hi`` ``(K,)`` before every dot (``"  -12345"``) into the integers of their
    digits, in place, and returns the sign bits ``(K,)`` (bit 63 where a "-" precedes the digits; in
    ``scratch``) and the summed length of the values' integer parts with their signs; None if a value
    has no digit or more than 6 there. ``free``: a ``(K,)`` float64 array, overwritten."""
    np.add(hi, _P50, out=scratch)
    np.invert(scratch, out=scratch)
    scratch &= _HIGH  # the high bit of the bytes that are not digits
    # the highest such byte j (the byte before the digits) from the float exponent: bit 8 j + 7
    np.copyto(free, scratch, casting="unsafe")
    top = free.view(np.int64)
    top >>= 52
    top -= 1023
    if int(top.min()) < 15 or int(top.max()) > 55:  # 1 to 6 digits (none would read as -1023)
        return None
    shift = top.view(np.uint64)
    shift -= _U(7)  # 8 j
    digits = int(hi.size * 7 - int(shift.sum()) // 8)  # sum of 7 - j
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
    _swar8(hi, low)
    return sign, digits + negatives

"""Parsing a BVH MOTION block's numbers into an ``(F, C)`` float64 array, in one C-speed call.

numpy's C ``loadtxt`` reads whitespace-separated floats at about 190-200 MB/s of one core here. Two
faster-looking alternatives were measured and rejected (benchmarks/bvh_load.py notes): numpy's
``fromstring`` (about 125 MB/s) and a fixed-point path that deletes the dots of ``%f``-printed
values and parses integers (the integer parse is faster, but proving the layout cost more than
it saved: about 135 MB/s in all).
"""

from __future__ import annotations

import io
import warnings

import numpy as np

__all__ = ["parse_values"]


def parse_values(data: bytes, start: int, frames: int, ncols: int) -> np.ndarray | None:
    """``(frames, ncols)`` finite values of the motion block ``data[start:]`` (any float syntax), or
    None if it does not hold exactly that (the caller then diagnoses the first bad line)."""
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

"""Fixtures of the retargeting tests: one compiled OP3 problem per session, real clips by content."""

from __future__ import annotations

import pytest

from artimo.retarget.problem import Op3Problem


@pytest.fixture(scope="session")
def op3_problem() -> Op3Problem:
    """The compiled OP3 problem (C code cached under ~/.cache/artimo; a few seconds the first time)."""
    return Op3Problem(compile=True)


def first_clip(files, content: str):
    """The first real take of ``content`` (``walk``, ``run``, ``walk-turn-left``...)."""
    for f in files:
        if f.name.startswith(f"dataset-2_{content}_"):
            return f
    pytest.skip(f"no {content} take in the shared data")

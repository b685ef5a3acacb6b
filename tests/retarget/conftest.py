"""Fixtures of the retargeting tests: one compiled OP3 problem per session."""

from __future__ import annotations

import pytest

from artimo.retarget.problem import Op3Problem


@pytest.fixture(scope="session")
def op3_problem() -> Op3Problem:
    """The compiled OP3 problem (C code cached under ~/.cache/artimo; a few seconds the first time)."""
    return Op3Problem(compile=True)


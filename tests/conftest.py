"""Shared fixtures: where the real motion data is, and how its absence is handled.

Tests that need the shared Bandai-Namco data take the ``bandai_dir`` fixture, the shared CMU takes
``cmu_dir``. Without the data they
skip with a reason; with ``ARTIMO_REQUIRE_DATA=1`` (set by ``.ci/run``) that skip becomes a failure.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def _data_root() -> Path:
    env = os.environ.get("ARTIMO_DATA_DIR")
    if env:
        return Path(env)
    return REPO_ROOT.parent / "shared" / "data" / "bandai-namco-2"


def require_data_or_skip(path: Path, what: str) -> Path:
    """Return ``path`` if it exists; otherwise skip (or fail under ``ARTIMO_REQUIRE_DATA=1``)."""
    if path.exists():
        return path
    reason = f"{what} not found at {path} (set ARTIMO_DATA_DIR or place ../shared beside the repo)"
    if os.environ.get("ARTIMO_REQUIRE_DATA") == "1":
        pytest.fail(f"ARTIMO_REQUIRE_DATA=1 but {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="session")
def bandai_dir() -> Path:
    """The folder of the shared Bandai-Namco dataset 2 (``.../bandai-namco-2``)."""
    root = require_data_or_skip(_data_root(), "the shared Bandai-Namco motion data")
    return root


@pytest.fixture(scope="session")
def bandai_files(bandai_dir: Path) -> list[Path]:
    """All BVH takes of the shared data, sorted by name."""
    files = sorted((bandai_dir / "data").glob("*.bvh"))
    if not files:
        require_data_or_skip(bandai_dir / "data" / "*.bvh", "BVH takes")
    return files


@pytest.fixture(scope="session")
def cmu_dir() -> Path:
    """The folder of the shared CMU takes (``../shared/data/cmu``: one walk in file units and in metres)."""
    return require_data_or_skip(REPO_ROOT.parent / "shared" / "data" / "cmu" / "131_02.bvh",
                                "the shared CMU motion data").parent

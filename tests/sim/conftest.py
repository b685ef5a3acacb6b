"""Sim tests run in their own temporary folder: MuJoCo writes MUJOCO_LOG.TXT into the working
directory when a simulation blows up (the strict-mode falls do), and that must not land in the repo."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _in_tmp_dir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)

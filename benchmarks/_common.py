"""Shared by every benchmark: machine description and atomic JSON output to benchmarks/results/."""

from __future__ import annotations

import os
import platform
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from artimo.atomic import atomic_write_json

RESULTS = Path(__file__).resolve().parent / "results"


def machine_info(threads: int | None = None, packages: tuple[str, ...] = ("numpy",)) -> dict[str, Any]:
    """Describe the machine, the thread count used and the versions of ``packages``."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {"python": sys.version.split()[0]}
    for name in ("artimo", *packages):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "threads": threads,
        "platform": platform.platform(),
        "loadavg_1min_at_start": os.getloadavg()[0],
        "versions": versions,
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def write_result(name: str, result: dict[str, Any]) -> Path:
    """Write ``result`` to ``benchmarks/results/<name>.json`` atomically and return the path."""
    path = RESULTS / f"{name}.json"
    atomic_write_json(path, result)
    return path

"""One real Bandai walk: tracked with the assist it stays up with a few centimetres of error and
little penetration; PD alone (strict) falls and the fall is reported."""

from __future__ import annotations

import pytest

from artimo.motion import read_bvh
from artimo.sim.recording import RecordConfig, record_clip
from artimo.sim.tracking import TrackConfig


def _walk(bandai_files):
    path = next(p for p in bandai_files if p.name == "dataset-2_walk_normal_001.bvh")
    return read_bvh(path).slice(0, 121)  # 4 s


@pytest.mark.data
def test_real_walk_tracks_with_assist(bandai_files, tmp_path) -> None:
    m = record_clip(_walk(bandai_files), tmp_path / "walk", RecordConfig(video=False))
    assert not m["fall"]
    assert 10 < m["mpjpe_global_mm"] < 80
    assert m["skating_reference_mm"] > 0.5  # the mocap feet slide a little
    # measured 3.9 vs 1.8 mm/frame on these 4 s: the filtered feet do NOT skate less yet (see the report)
    assert m["skating_simulation_mm"] < 8.0
    assert m["penetration_mean_mm"] < 5
    assert m["assist_force_p95_bw"] <= 0.3 + 1e-9
    assert m["real_time_factor"] > 2


@pytest.mark.data
def test_real_walk_strict_mode_falls_and_reports_it(bandai_files, tmp_path) -> None:
    cfg = RecordConfig(video=False, track=TrackConfig(strict=True))
    m = record_clip(_walk(bandai_files), tmp_path / "strict", cfg)
    assert m["fall"] and m["strict"]
    assert 0 < m["fall_time_s"] < 4.0
    assert m["assist_force_mean_bw"] == 0.0
    assert (tmp_path / "strict" / "filtered.bvh").exists()  # the clip is kept

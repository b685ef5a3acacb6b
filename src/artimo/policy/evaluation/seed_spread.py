"""Between-seed spread of generated motion against the take-to-take spread of real takes (issue 22, item 2).

The measure of ``../shared/reference/notes-measures.md`` ("Diversity"): for S clips of the same style and
content, each is cut to a window that starts at its first left-foot contact after ``skip_s`` (aligned by
phase) and lasts ``window_s``; poses are facing-aligned, root-relative joint positions
(:func:`artimo.policy.evaluation.pose_mmd.pose_features`). Then

- ``pose_m``: at each frame of the window, the mean over clip pairs of the mean over joints of the
  distance between their joint positions (m), averaged over the frames;
- ``apd_m``: APD as in DLow (Yuan and Kitani 2020): the mean over clip pairs of the Euclidean distance
  between the whole flattened window sequences (m; it grows with the window length and the joint count,
  so it compares sets measured over the same window and skeleton only).

The same function measures S seeds of a generator under one command and the real takes of that style and
content, so the ratio ``generated / real`` is the issue's goal (at least 0.5).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence

import numpy as np

from artimo.errors import ConfigError
from artimo.policy.evaluation.gait_stats import GaitJoints
from artimo.policy.evaluation.motion_quality import QualityError
from artimo.policy.evaluation.pose_mmd import pose_features

__all__ = ["SpreadConfig", "aligned_windows", "clip_spread", "phase_start"]


@dataclasses.dataclass(frozen=True)
class SpreadConfig:
    """Settings of :func:`clip_spread`.

    Attributes:
        skip_s: seconds left out at the start of every clip before the phase is looked for (s).
        window_s: longest window measured (s); shorter if the shortest clip ends sooner.
        contact_height: a foot within this height of its lowest point (m) ...
        contact_speed: ... and slower than this horizontally (m/s) is in contact.
    """

    skip_s: float = 2.0
    window_s: float = 10.0
    contact_height: float = 0.03
    contact_speed: float = 0.5

    def __post_init__(self) -> None:
        if self.skip_s < 0 or self.window_s <= 0:
            raise ConfigError(f"SpreadConfig: skip_s >= 0 and window_s > 0 expected, got {self}")


def phase_start(positions: np.ndarray, joints: GaitJoints, fps: float, cfg: SpreadConfig) -> int:
    """The first frame at or after ``cfg.skip_s`` at which the left foot begins a contact (low and slow),
    or the skip frame itself if it never does."""
    p = np.asarray(positions, dtype=np.float64)
    foot = p[:, joints.left_foot]  # (F, 3)
    skip = round(cfg.skip_s * fps)
    v = np.zeros(len(foot))
    v[1:] = np.linalg.norm(np.diff(foot[:, [0, 2]], axis=0), axis=1) * fps
    v[0] = v[1] if len(v) > 1 else 0.0
    down = (foot[:, 1] - foot[:, 1].min() < cfg.contact_height) & (v < cfg.contact_speed)
    onsets = np.flatnonzero(down[1:] & ~down[:-1]) + 1
    later = onsets[onsets >= skip]
    return int(later[0]) if len(later) else skip


def aligned_windows(clips: Sequence[np.ndarray], joints: GaitJoints, fps: float, cfg: SpreadConfig) -> np.ndarray:
    """Every clip ``(F_i, J, 3)`` cut to a common phase-aligned window: ``(S, W, J - 1, 3)`` facing-aligned,
    root-relative positions (m), ``W`` the shorter of ``cfg.window_s`` and what the shortest clip has left.

    Raises:
        QualityError: fewer than two clips, or a window under 1 s.
    """
    if len(clips) < 2:
        raise QualityError(f"spread: at least 2 clips expected, got {len(clips)}")
    starts = [phase_start(c, joints, fps, cfg) for c in clips]
    w = min(round(cfg.window_s * fps), *(len(c) - s for c, s in zip(clips, starts, strict=True)))
    if w < fps:
        raise QualityError(f"spread: the common window is {w} frames, under 1 s at {fps:g} fps")
    feats = [pose_features(np.asarray(c)[s : s + w], joints) for c, s in zip(clips, starts, strict=True)]
    return np.stack([f.reshape(w, -1, 3) for f in feats])  # (S, W, J - 1, 3)


def clip_spread(clips: Sequence[np.ndarray], joints: GaitJoints, fps: float,
                cfg: SpreadConfig | None = None) -> dict[str, float]:
    """``pose_m``, ``apd_m`` (see the module doc), ``clips`` and the window ``window_s`` of ``clips``."""
    cfg = cfg or SpreadConfig()
    win = aligned_windows(clips, joints, fps, cfg)
    pose, apd = [], []
    for a, b in itertools.combinations(range(len(win)), 2):
        d = win[a] - win[b]  # (W, J - 1, 3)
        pose.append(np.linalg.norm(d, axis=-1).mean())
        apd.append(np.linalg.norm(d.ravel()))
    return {"pose_m": float(np.mean(pose)), "apd_m": float(np.mean(apd)), "clips": len(win),
            "window_s": win.shape[1] / fps}

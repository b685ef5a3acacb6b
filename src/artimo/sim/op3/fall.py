"""When the simulated OP3 has fallen, and the one-line account of every body's fall in a clip.

The criterion is the skeleton humanoid's (:func:`artimo.sim.recording.clip_metrics.fall_frame`) on the
OP3's own series: a fall at the first frame where the head is below ``head_ratio`` of the reference's
head height, or the base is farther than ``base_error`` from the reference's base; a simulation that
diverged counts as a fall where it diverged. :func:`op3_fall` gives the metrics (``fell``,
``fall_frame``, ``fall_time_s``, ``fall_cause``, the head ratio and base error at the fall) that go into
``metrics.json["op3"]`` and ``op3.npz``; :func:`fall_summary` turns a clip's metrics into the line
``artimo record`` prints ("humanoid: no fall; op3: fell at 0.83 s (...)").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from artimo.errors import SimulationError

__all__ = ["Op3FallConfig", "fall_summary", "fallen_bodies", "op3_fall"]


@dataclass(frozen=True)
class Op3FallConfig:
    """The OP3's fall criterion (saved with ``op3.npz``).

    Attributes:
        head_ratio: a fall when the head's height is below this fraction of the reference head's
            (the humanoid's ``MetricsConfig.fall_head_ratio``).
        base_error: m, or when the base's position is farther than this from the reference's (the
            humanoid's ``fall_error`` is on the mean joint error). Not scaled to the OP3's size: its root
            assist is soft on position, and on real walks that stay up the base wanders up to 0.35 m
            from the path (``docs/tuning.md#op3-fall``).
    """

    head_ratio: float = 0.5
    base_error: float = 0.5


def op3_fall(sim_head_z: np.ndarray, ref_head_z: np.ndarray, base_error: np.ndarray, fps: float,
             config: Op3FallConfig = Op3FallConfig(), diverged_frame: int | None = None) -> dict:
    """The fall metrics of a simulated OP3 clip.

    Args:
        sim_head_z, ref_head_z: (F,) m, head height, simulated and reference.
        base_error: (F,) m, distance of the simulated base from the reference's.
        fps: frames per second.
        config: the criterion.
        diverged_frame: the frame where the simulation blew up, if it did (a fall there).

    Returns:
        ``fell`` (bool), ``fall_frame`` (int or None), ``fall_time_s`` (s or None), ``fall_cause``
        (``"head"``, ``"base_error"``, ``"head, base_error"``, ``"diverged"`` or None),
        ``fall_head_ratio`` (the head's height over the reference's at the fall, or None) and
        ``fall_base_error_mm`` (at the fall, or None).

    Raises:
        SimulationError: series of different lengths or a non-positive ``fps``.
    """
    sim_head_z, ref_head_z, base_error = (np.asarray(a, dtype=np.float64) for a in (sim_head_z, ref_head_z, base_error))
    if not sim_head_z.shape == ref_head_z.shape == base_error.shape or sim_head_z.ndim != 1:
        raise SimulationError(f"OP3 fall: expected three (F,) series, got {sim_head_z.shape}, {ref_head_z.shape}, "
                              f"{base_error.shape}")
    if not fps > 0:
        raise SimulationError(f"OP3 fall: fps must be positive, got {fps}")
    low = sim_head_z < config.head_ratio * ref_head_z
    far = base_error > config.base_error
    bad = np.flatnonzero(low | far)
    frame = int(bad[0]) if bad.size else None
    cause = None if frame is None else ", ".join(c for c, hit in (("head", low[frame]), ("base_error", far[frame]))
                                                 if hit)
    if diverged_frame is not None and (frame is None or diverged_frame <= frame):
        frame, cause = int(diverged_frame), "diverged"
    out: dict = {"fell": frame is not None, "fall_frame": frame, "fall_time_s": None, "fall_cause": cause,
                 "fall_head_ratio": None, "fall_base_error_mm": None}
    if frame is not None:
        out["fall_time_s"] = float(frame / fps)
        if cause != "diverged":
            out["fall_head_ratio"] = float(sim_head_z[frame] / max(float(ref_head_z[frame]), 1e-9))
            out["fall_base_error_mm"] = float(1e3 * base_error[frame])
    return out


def _describe_op3(m: dict) -> str:
    if not m.get("fell"):
        return "no fall"
    if m.get("fall_cause") == "diverged":
        return f"fell at {m['fall_time_s']:.2f} s (the simulation diverged)"
    return (f"fell at {m['fall_time_s']:.2f} s (head at {100 * m['fall_head_ratio']:.0f}% of the reference's height, "
            f"base error {m['fall_base_error_mm']:.0f} mm)")


def _describe_humanoid(m: dict) -> str:
    if not m.get("fall"):
        return "no fall"
    diverged = m.get("diverged") and m.get("diverged_frame") == m.get("fall_frame")
    return f"fell at {m['fall_time_s']:.2f} s" + (" (the simulation diverged)" if diverged else "")


def fallen_bodies(metrics: dict) -> list[str]:
    """The bodies of a clip's metrics (``metrics.json``) that fell: ``"humanoid"``, ``"op3"``, in that order."""
    out = ["humanoid"] if metrics.get("fall") else []
    op3 = metrics.get("op3")
    if isinstance(op3, dict) and op3.get("fell"):
        out.append("op3")
    return out


def fall_summary(metrics: dict) -> str:
    """Every body's fall in a clip's metrics, e.g. ``"humanoid: no fall; op3: fell at 0.83 s (head at 31% of
    the reference's height, base error 212 mm)"``; the OP3 only when the clip has it and simulated it."""
    parts = [f"humanoid: {_describe_humanoid(metrics)}"]
    op3 = metrics.get("op3")
    if isinstance(op3, dict) and "fell" in op3:
        parts.append(f"op3: {_describe_op3(op3)}")
    return "; ".join(parts)

"""The kinematic quality of a controller rollout, as ``artimo generate`` reports it."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from artimo.motion.foot_skating import motion_foot_skating
from artimo.policy.evaluation.motion_quality import (
    bone_length_error,
    collapse,
    contacts_from_height,
    foot_skating,
    jitter,
)

if TYPE_CHECKING:
    from artimo.policy.runtime.pose import Rollout

__all__ = ["clip_metrics"]


def clip_metrics(rollout: Rollout) -> dict:
    """Kinematic quality of a rollout (``motion_quality``): skating, bone lengths, drift, collapse.

    ``skating_mm_per_frame`` is the clip's foot skating as ``artimo record`` and a user measure it on the
    written BVH file (:func:`artimo.motion.foot_skating.motion_foot_skating`: the height-weighted slide of
    the profile's contact joints, their mean; per joint in ``skating_joints_mm_per_frame``). Two diagnostics
    measure the slide while in contact: with the controller's own contact output (> 0.5,
    ``foot_skating_mm_per_frame``) and with contacts detected from height and speed
    (``foot_skating_height_contacts_mm_per_frame``).
    """
    ch = rollout.character
    js = ch.state_joints()
    pos = rollout.array("positions")  # (F, Js, 3)
    names = [ch.skeleton.names[j] for j in js]
    sensors = [names.index(s) for s in ch.profile.contact_joints]
    parents = tuple(-1 if ch.skeleton.parents[j] not in js else js.index(ch.skeleton.parents[j]) for j in js)
    root = rollout.array("root_position")
    step = np.linalg.norm(np.diff(root, axis=0), axis=1)
    fps = rollout.fps
    rep = collapse(pos, fps)
    skate = motion_foot_skating(rollout.motion(), ch.profile.contact_joints) if len(pos) >= 2 else {}
    out = {
        "frames": len(pos),
        "fps": fps,
        "duration_s": (len(pos) - 1) / fps,  # frames are instants: N frames last (N - 1) / fps
        "distance_m": float(step.sum()),
        "mean_speed_m_s": float(step.mean() * fps) if len(step) else 0.0,
        "skating_mm_per_frame": skate.get("overall", 0.0),
        "skating_joints_mm_per_frame": {j: v for j, v in skate.items() if j != "overall"},
        "foot_skating_mm_per_frame": foot_skating(pos, rollout.array("contacts") > 0.5, sensors),
        "foot_skating_height_contacts_mm_per_frame": foot_skating(
            pos, contacts_from_height(pos, sensors, fps), sensors
        ),
        "bone_length_error_mm": bone_length_error(pos, parents)["max_mm"],
        "collapse": rep.verdict,
        "frozen_fraction": rep.frozen_fraction,
        "extent_drift": rep.extent_drift,
        "height_drift_m": rep.height_drift,
    }
    if len(pos) >= 4:
        out.update({f"{k}": v for k, v in jitter(pos, fps).items()})
    return out

"""artimo.sim: MuJoCo models, PD tracking, recording of physically filtered clips.

The skeleton humanoid (:mod:`~artimo.sim.humanoid.model`), the reference mapping
(:mod:`~artimo.sim.humanoid.reference`), 480 Hz tracking with a balance controller and a bounded root assist
(:mod:`~artimo.sim.tracking.tracker`; the root through the floor, :mod:`~artimo.sim.tracking.contact_forces`;
the contact rows' velocity product, :mod:`~artimo.sim.tracking.contact_drift`; damping the contact solver sees,
:mod:`~artimo.sim.tracking.solver_damping`), clip metrics, offscreen video and the clip folder
(:mod:`~artimo.sim.recording.recorder`), and the measured settings of recorded clips and the live loop
(:mod:`~artimo.sim.tracking.presets`, :mod:`~artimo.sim.humanoid.presets`). The OP3-like servo humanoid
lives in :mod:`artimo.sim.op3.clip`.
Submodules import mujoco; nothing is imported here eagerly beyond them.
"""

from artimo._lazy import lazy_exports

_EXPORTS = {
    "GainConfig": "artimo.sim.humanoid.gains",
    "Humanoid": "artimo.sim.humanoid.model",
    "HumanoidConfig": "artimo.sim.humanoid.model",
    "build_humanoid": "artimo.sim.humanoid.model",
    "Reference": "artimo.sim.humanoid.reference",
    "ReferenceConfig": "artimo.sim.humanoid.reference",
    "build_reference": "artimo.sim.humanoid.reference",
    "motion_to_qpos": "artimo.sim.humanoid.reference",
    "qpos_to_local": "artimo.sim.humanoid.reference",
    "MetricsConfig": "artimo.sim.recording.clip_metrics",
    "clip_metrics": "artimo.sim.recording.clip_metrics",
    "fall_frame": "artimo.sim.recording.clip_metrics",
    "sole_corner_skating": "artimo.sim.recording.clip_metrics",
    "RecordConfig": "artimo.sim.recording.recorder",
    "motion_from_control_script": "artimo.sim.recording.generated",
    "record_clip": "artimo.sim.recording.recorder",
    "simulate_clip": "artimo.sim.recording.recorder",
    "write_clip": "artimo.sim.recording.recorder",
    "RenderConfig": "artimo.sim.recording.render",
    "write_video": "artimo.sim.recording.render",
    "ContactForceConfig": "artimo.sim.tracking.config",
    "ContactForces": "artimo.sim.tracking.contact_forces",
    "RootThroughFloor": "artimo.sim.tracking.contact_forces",
    "LIVE_TRACK": "artimo.sim.tracking.presets",
    "MOCAP_TRACK": "artimo.sim.tracking.presets",
    "RECORD_ASSIST": "artimo.sim.tracking.presets",
    "RECORD_TRACK": "artimo.sim.tracking.presets",
    "AssistConfig": "artimo.sim.tracking.config",
    "TrackConfig": "artimo.sim.tracking.config",
    "TrackResult": "artimo.sim.tracking.result",
    "track": "artimo.sim.tracking.tracker",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

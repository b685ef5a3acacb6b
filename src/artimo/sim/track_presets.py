"""The measured tracking settings: recorded clips (``RECORD_TRACK``, its assist ``RECORD_ASSIST``) and the
live loop (``LIVE_TRACK``), each with what it was measured against (benchmarks/record.py, play_loop.py)."""

from __future__ import annotations

import dataclasses

from artimo.sim.contact_forces import ContactForceConfig
from artimo.sim.tracking import AssistConfig, TrackConfig

__all__ = ["LIVE_TRACK", "RECORD_ASSIST", "RECORD_TRACK"]

#: The assist of recorded clips: with the root through the floor (RECORD_TRACK) only its caps are used (the
#: assist is the residual the floor cannot give): 0.15 body weights of force, 50 N m of torque. On the 80
#: shared mocap clips (benchmarks/record.py, MOCAP_HUMANOID, fitted soles) the force cap trades assist for
#: accuracy: 0.3 bw -> 0.127 bw mean, MPJPE 34 mm; 0.2 -> 0.106, 37 mm; 0.15 -> 0.093 bw (walks
#: 0.085-0.087, runs 0.111), 44 mm, no fall; 0.1 -> 0.074, 55 mm with 5 falls (none before the damping
#: cap and the heavier legs, which skated 1.18x at 0.15). On the 160 takes next to those (held out) 0.15
#: drops two runs. The main job (generated motion, GENERATED_RECORD) keeps up at 0.15 (0.089 bw, MPJPE
#: 46 mm) and fell at 0.12 (measured before the cap and the armature).
RECORD_ASSIST = AssistConfig(max_force=0.15)
#: The tracking of recorded clips (``artimo record``, benchmarks/record.py): the root through the floor
#: (``contact_forces``: corner forces inside 0.3 of the friction cone, solved every second update) with the
#: root gains kp 100 s^-2, kd 20 s^-1 (twice that vertically), kp_rot 500 s^-2, kd_rot 45 s^-1; 60 % of the
#: residual torque goes through the stance legs (up to 500 N m for 70 kg, 1.7 m), the rest to the assist's
#: 50 N m; the hinges aim 33 ms ahead (``target_lead``), on :data:`artimo.sim.recording.RECORD_HUMANOID`
#: with fitted soles (:data:`artimo.sim.recording.MOCAP_HUMANOID` for mocap clips). On the 80 shared clips
#: (the same-run comparisons are in RECORD_HUMANOID's note): no fall, MPJPE 43.8 mm (walks 41-45, runs 47),
#: mean assist 0.093 bw (walks 0.085-0.087, runs 0.111), skating 3.48 -> 2.29 mm/frame (the reference's,
#: measured on the fitted soles; mean of the clips' ratios 0.76x, median 0.62x, walks 0.67-0.77x, runs
#: 0.90x), penetration 2.3 mm. Before that stop, against the recording of commit 28632c7 (no lead, damping
#: 0.1 s, the builder's soles, pyramidal cones) under the same 0.15 bw cap: no fall instead of 3, MPJPE
#: 75 -> 42 mm, assist 0.114 -> 0.095 bw, skating 9.1 -> 3.5 mm/frame (1.18x). Measured before the lead:
#: all the residual torque through the legs 2.4x skating (0.7: 2.2x; 0.5 and 0.4: 2.0x with 2 falls);
#: friction margins 0.7/0.5/0.2/0.1 2.8x/2.5x/2.4x/2.5x; stiffer sole contacts
#: (``HumanoidConfig.sole_solref`` 0.008-0.014 s) 2.1-2.7x with 1-3 runs falling.
RECORD_TRACK = TrackConfig(assist=RECORD_ASSIST, balance_kp_rot=500.0, balance_kd_rot=45.0, balance_max_torque=500.0,
                           target_lead=0.033, contact_forces=True, contact=ContactForceConfig(decimation=2, friction_margin=0.3,
                                                                   torque_legs=0.6))
#: The live loop's tracking (``artimo play``): RECORD_TRACK's root through the floor, without the target lead
#: (a streamed reference has no future) and with the assist capped at 0.3 bw (a joystick asks for anything);
#: the reference root's acceleration is its last frame's. On the play benchmark's controls (stand, walk,
#: turn, run, stop) the previous streaming tracking (virtual-model support and balance, the assist's PD)
#: fell at the run-to-stop transition (7.4 s) with 0.236 bw of mean assist; this one stays up with 0.188 bw.
#: A harsher 36 s script (runs, stops, sideways runs) drops it once instead of 10 times; playing a real walk
#: and a real run under that script: 0.18-0.19 bw instead of 0.26-0.29, and the run no longer falls.
#: Standing, the floor carries the body (0.0001 bw instead of 0.30).
#: On the humanoid's damping cap and heavier legs (HumanoidConfig.damping_ratio_cap, leg_armature) against
#: the light legs before: the play benchmark's generator case 0.220 -> 0.207 bw, its playback case 0.169 ->
#: 0.182 bw, no fall either way; the 36 s script with the generator (``physics_quality`` in
#: play_loop.json): no fall instead of one, 0.250 -> 0.255
#: bw, skating of the simulated soles 13.0 -> 10.9 mm/frame.
LIVE_TRACK = dataclasses.replace(RECORD_TRACK, target_lead=0.0, assist=AssistConfig())

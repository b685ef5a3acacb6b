"""The tracker's settings: the tracking itself, its root assist and the contact-force distribution.

They live apart from the code that reads them (:mod:`artimo.sim.tracking.tracker`,
:mod:`artimo.sim.tracking.balance`, :mod:`artimo.sim.tracking.contact_forces`) so that those modules import
the settings, not each other.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["AssistConfig", "ContactForceConfig", "TrackConfig"]


@dataclass(frozen=True)
class ContactForceConfig:
    """Contact-force distribution.

    Attributes:
        corner_height: a sole corner may push on the floor while it is lower than this, m (on a
            sole box that touches the floor).
        edges: directions of the friction pyramid per corner.
        friction_margin: share of the friction coefficient used (below 1 keeps a margin to sliding).
        regularization: ``eps`` on ``|lambda|^2``, lambda in body weights (spreads the load over the corners).
        angular_weight: weight of the root's angular rows against the linear ones, 1/m.
        reference_acc: factor on the reference root acceleration (Gaussian-smoothed over
            ``reference_acc_sigma`` frames) in the desired one.
        reference_acc_sigma: frames.
        torque_legs: share of the residual root *torque* that the stance legs produce between the root
            and the soles (:func:`artimo.sim.tracking.balance.support_forces`' balance term, capped by the
            tracker's ``balance_max_torque``) instead of the assist (the rest, capped by the assist's
            torque cap). Measured on the 80 shared clips: 1 and 0.6 keep every clip up (0.6 skates less,
            :data:`artimo.sim.tracking.presets.RECORD_TRACK`); 0.5 and 0.4 drop 2; 0 (the assist's 50 N m only)
            dropped all six screening clips.
        decimation: control updates between two solves: the corner forces (and so the hinges'
            feed-forward) are held in between, the root's demand and the residual are recomputed
            every update (the solve is the costly part; holding the residual too destabilised it).
        no_lift_above: no upward residual while the root is above the reference (the assist does
            not hold up a body that bounced off the floor). Measured on the 80 clips: assist 0.176 bw
            instead of 0.185, one walk fell.
    """

    corner_height: float = 0.01
    edges: int = 4
    friction_margin: float = 0.7
    regularization: float = 1e-4
    angular_weight: float = 1.0
    reference_acc: float = 1.0
    reference_acc_sigma: float = 2.0
    torque_legs: float = 1.0
    decimation: int = 1
    no_lift_above: bool = False


@dataclass(frozen=True)
class AssistConfig:
    """The root assist (a PD wrench on the root pose error).

    Attributes:
        kp: position gain, s^-2 (times the body mass: force = m kp e; docs/references.md#root-assist). With the root
            through the floor only the caps are used (:data:`~artimo.sim.tracking.presets.RECORD_ASSIST`).
        kd: velocity gain, s^-1 (times the mass).
        kp_rot: orientation gain, s^-2 (times the body's inertia ``m (0.2 h/1.7)^2``).
        kd_rot: angular velocity gain, s^-1 (times the inertia).
        max_force: cap on the force, in body weights (m g).
        max_torque: cap on the torque, N m for a 70 kg, 1.7 m body (scaled by m h).
        vertical_only: if true, the force acts only along gravity (no horizontal help).
        deadband: body weights subtracted from the PD force's magnitude (0: none), so that the assist
            only acts on errors the balance controller does not absorb.
    """

    kp: float = 100.0
    kd: float = 20.0
    kp_rot: float = 100.0
    kd_rot: float = 20.0
    max_force: float = 0.3
    max_torque: float = 50.0
    vertical_only: bool = False
    deadband: float = 0.0


@dataclass(frozen=True)
class TrackConfig:
    """Tracking. ``strict`` disables the assist (PD alone).

    Attributes:
        control_decimation: physics steps per control update (1: control at the physics rate).
        assist: the root assist.
        strict: no assist at all.
        feedforward: add ``mj_inverse`` hinge torques of the reference.
        feedforward_scale: factor on the feed-forward torques.
        target_velocity: feed the reference joint velocities into the actuators' damping
            (kv (qdot_ref - qdot) instead of -kv qdot), through ``qfrc_applied``.
        target_velocity_limit: cap on that term, as a share of each actuator's force limit (mocap
            velocities are noisy).
        support: virtual-model support feed-forward: every hinge gets its generalized gravity and
            Coriolis force ``qfrc_bias`` minus ``J_c^T f_c`` for the soles in contact, ``f_c`` the
            body weight (less the vertical assist) shared by the soles touching the floor; so the swing
            leg, arms and trunk do not sag under gravity and the stance legs push the body up.
        support_scale: factor on that feed-forward.
        toe_scale: factor on the support and balance torques of the toe hinges.
        balance: a balance controller through the stance legs (virtual model control): a PD wrench
            on the root pose error (horizontal position, orientation) is applied *between* the root
            and the soles in contact, ``(J_root - J_sole)^T w``, so only leg joints produce it and the
            floor (friction, centre of pressure) supplies the external force; the assist is left
            with the residual.
        balance_kp, balance_kd: position gains, s^-2 and s^-1 (times the mass).
        balance_kp_rot, balance_kd_rot: orientation gains, s^-2 and s^-1 (times the body inertia).
        balance_max_torque: cap on the balance torque, N m for 70 kg, 1.7 m.
        balance_vertical: factor on the balance gains for the height (the stance legs push the body
            up or let it down).
        balance_feedforward: factor on ``m a_ref`` (the reference root acceleration, Gaussian-smoothed
            over ``balance_feedforward_sigma`` frames) added to the balance force: the push the stance
            feet must give for the reference's accelerations.
        ankle_world: the ankle strategy (:mod:`artimo.sim.tracking.ankle`): the ankles track the feet's world
            orientation of the reference, not their angle relative to the shin, so planted soles stay
            flat when the body leans differently from the reference.
        support_clip: the support carries the body weight less the assist's *upward* force only; a
            downward assist (the body rides above the reference) is not fought by pushing harder.
        flight_free_fall: with no sole on the floor (flight, a stumble), the support feed-forward
            keeps the hinges' accelerations at zero with the root moving freely instead of holding
            every limb up against gravity (:func:`artimo.sim.tracking.balance.support_forces`).
        ankle_max_correction: cap on the ankle targets' departure from the reference angles, rad.
        toe_world: the ankle strategy on the toes: the toe hinges track the toe segments' world orientation
            of the reference (flat on the floor while the ball is planted), not their angle to the foot.
        toe_max_correction: cap on the toe targets' departure from the reference angles, rad.
        toe_plant_height: with ``toe_world``, the toe segment is held flat while the reference's toe joint is
            within this height of its floor, m (:mod:`artimo.sim.tracking.toe_plant`); None: the reference's
            own toe orientation.
        toe_plant_fade: the flattening fades out over this height above ``toe_plant_height``, m.
        contact_forces: the root is driven through the floor (:mod:`artimo.sim.tracking.contact_forces`): the
            desired root acceleration (the reference's, smoothed, plus the ``balance_*`` gains' PD on
            the root error) becomes corner forces in friction cones on the soles in contact, the
            hinges get the matching feed-forward, and the assist is the residual the floor cannot
            supply (capped as ``assist``; its own PD gains are unused). Replaces ``support`` and
            ``balance``.
        contact: its settings.
        target_lead: the hinges' targets (angles and velocities) are the reference this many seconds
            ahead, s: a PD spring trails its target, and a recorded clip knows its future. How far
            depends on the gains (stiffer legs trail less); the measured values are in
            :data:`~artimo.sim.tracking.presets.RECORD_TRACK`'s note. The live loop cannot look ahead and
            keeps 0.
        contact_velocity_product: every physics step puts the velocity-product acceleration ``Jdot qdot``
            of the contact points into MuJoCo's contact rows (:mod:`artimo.sim.tracking.contact_drift`), so loaded
            soles stop creeping under a leg that swings over them. Not with the RK4 integrator.
        solver_damping: the hinges' damping goes where MuJoCo's contact solver sees it
            (:class:`artimo.sim.tracking.solver_damping.SolverDamping`): armature ``+ h D`` and an explicit force,
            instead of the implicit integration that the contact forces were not solved for.
    """

    control_decimation: int = 1
    assist: AssistConfig = field(default_factory=AssistConfig)
    strict: bool = False
    feedforward: bool = False
    feedforward_scale: float = 1.0
    target_velocity: bool = True
    target_velocity_limit: float = 0.5
    toe_scale: float = 1.0
    support: bool = True
    support_scale: float = 1.0
    balance: bool = True
    balance_kp: float = 100.0
    balance_kd: float = 20.0
    balance_kp_rot: float = 300.0
    balance_kd_rot: float = 35.0
    balance_max_torque: float = 300.0
    balance_vertical: float = 2.0
    balance_feedforward: float = 0.0
    balance_feedforward_sigma: float = 2.0
    ankle_world: bool = False
    support_clip: bool = False
    flight_free_fall: bool = False
    ankle_max_correction: float = 0.6
    toe_world: bool = False
    toe_max_correction: float = 0.6
    toe_plant_height: float | None = None
    toe_plant_fade: float = 0.02
    contact_forces: bool = False
    contact: ContactForceConfig = field(default_factory=ContactForceConfig)
    target_lead: float = 0.0
    contact_velocity_product: bool = False
    solver_damping: bool = False

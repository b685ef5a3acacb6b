"""How the skeleton humanoid is built: geometry, mass, joints, contacts and solver settings."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from artimo.errors import SimulationError
from artimo.sim.constants import REFERENCE_MASS
from artimo.sim.humanoid.gains import GainConfig

__all__ = ["HumanoidConfig"]


@dataclass(frozen=True)
class HumanoidConfig:
    """How the humanoid is built. Lengths in metres for a 1.7 m body (scaled by the skeleton).

    Attributes:
        total_mass: kg.
        timestep: physics step, s (1/480: 16 steps per 30 fps frame).
        integrator: MuJoCo integrator.
        radius_torso, radius_thigh, radius_shin, radius_arm, radius_forearm, radius_neck: capsule radii.
        radius_head, radius_hand: sphere radii at leaf joints.
        foot_width, foot_thickness, heel: sole box width, thickness, and length behind the ankle.
        toe_length: box length beyond the toe joint.
        toe_clearance: height of the toe joint above the sole.
        friction: sliding friction of feet and floor.
        armature: hinge armature, kg m^2 (scaled by the body).
        leg_armature: armature of the leg hinges (hip to toe), kg m^2 (scaled by the body); None: ``armature``.
            With the damping cap it keeps loaded soles from sliding (:func:`artimo.sim.humanoid.gains.actuator_damping`;
            measured in :data:`artimo.sim.humanoid.presets.RECORD_HUMANOID`'s note).
        damping_ratio_cap: no actuator damps more than this damping ratio: ``kv <= 2 zeta sqrt(kp I)``,
            ``I`` the hinge's diagonal of the joint-space mass matrix (armature included) at the rest
            pose. None: ``kv = kv_ratio kp`` everywhere.
        joint_damping: passive hinge damping, N m s/rad.
        gains: PD gains.
        iterations: solver iterations.
        impratio: frictional-to-normal constraint impedance ratio (higher: less creep of planted feet).
        elliptic_cone: elliptic friction cones instead of pyramids.
        noslip_iterations: MuJoCo's no-slip post-solver iterations (0: off).
        condim: contact dimensionality of the soles and the floor (3: sliding friction only; 4 adds
            torsional friction, which stops a foot standing on one corner from spinning about it;
            6 adds rolling friction).
        torsional_friction: torsional friction of soles and floor, m (used with condim >= 4).
        sole_solref: (time constant s, damping ratio) of the sole contacts (MuJoCo's default 0.02, 1).
        anthropometry: the table the bodies' masses and inertias come from when the builder has the
            skeleton's profile (:mod:`artimo.sim.humanoid.anthropometry`: de Leva 1996, men or women);
            None: from the collision geometry at uniform density, as without a profile.
        sole_friction_solref: (time constant s, damping ratio) of the sole contacts' friction alone, or
            None (``sole_solref``). MuJoCo's friction rows only damp the slip velocity, at a rate
            ``2 / (0.95 timeconst)``, so a shorter time constant grips harder without stiffening the
            normal contact (:func:`artimo.sim.humanoid.shapes.pair_soles_with_floor`). Used with elliptic cones
            only: MuJoCo's pyramids mix friction into the normal rows and ignore it.
    """

    total_mass: float = REFERENCE_MASS
    timestep: float = 1.0 / 480.0
    integrator: Literal["implicitfast", "Euler", "RK4", "implicit"] = "implicitfast"
    radius_torso: float = 0.09
    radius_thigh: float = 0.065
    radius_shin: float = 0.05
    radius_arm: float = 0.05
    radius_forearm: float = 0.04
    radius_neck: float = 0.05
    radius_head: float = 0.11
    radius_hand: float = 0.04
    foot_width: float = 0.09
    foot_thickness: float = 0.04
    heel: float = 0.06
    toe_length: float = 0.05
    toe_clearance: float = 0.025
    friction: float = 1.0
    armature: float = 0.02
    leg_armature: float | None = 0.06
    damping_ratio_cap: float | None = 1.0
    joint_damping: float = 1.0
    gains: GainConfig = field(default_factory=GainConfig)
    iterations: int = 20
    impratio: float = 10.0
    elliptic_cone: bool = False
    noslip_iterations: int = 0
    condim: int = 3
    torsional_friction: float = 0.005
    sole_solref: tuple[float, float] = (0.02, 1.0)
    sole_friction_solref: tuple[float, float] | None = None
    anthropometry: Literal["de_leva_male", "de_leva_female"] | None = "de_leva_male"

    def __post_init__(self) -> None:
        if not 0 < self.timestep <= 0.005:
            raise SimulationError(f"timestep must be in (0, 0.005] s for stable contacts, got {self.timestep}")
        if self.condim not in (1, 3, 4, 6):
            raise SimulationError(f"condim must be 1, 3, 4 or 6, got {self.condim}")
        if self.total_mass <= 0:
            raise SimulationError(f"total_mass must be positive, got {self.total_mass}")
        if self.sole_friction_solref is not None and not (
            len(self.sole_friction_solref) == 2 and self.sole_friction_solref[0] > 0 < self.sole_friction_solref[1]
        ):
            raise SimulationError("sole_friction_solref must be (time constant s > 0, damping ratio > 0) or None, "
                                  f"got {self.sole_friction_solref}")

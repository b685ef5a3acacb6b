"""artimo.motion: skeletons, BVH read/write, rotations, forward kinematics, profiles, mirroring.

Units: metres, seconds, radians (degrees only inside BVH files); Y up, right-handed; quaternions
``(w, x, y, z)``; arrays float64, frames first ``(F, J, ...)``.
"""

from artimo.errors import BVHError, ProfileError
from artimo.motion import rotations
from artimo.motion.bvh_read import BVHConfig, estimate_scale, parse_bvh, read_bvh
from artimo.motion.bvh_write import format_bvh, write_bvh
from artimo.motion.foot_skating import SkatingConfig, foot_skating_mm, motion_foot_skating, skating_weight
from artimo.motion.kinematics import end_site_positions, forward_kinematics, forward_kinematics_matrices
from artimo.motion.mirror import MIRROR_X, mirror_corrections, mirror_motion, mirror_positions, reference_pose
from artimo.motion.motion import Motion
from artimo.motion.profiles import (
    BANDAI,
    BUILTIN_PROFILES,
    CMU,
    CMU_MB,
    STYLE100,
    SkeletonProfile,
    detect_profile,
    get_profile,
)
from artimo.motion.rotations import (
    euler_to_matrix,
    matrix_from_quat,
    matrix_from_sixd,
    matrix_to_euler,
    quat_from_matrix,
    sixd_from_matrix,
)
from artimo.motion.skeleton import Skeleton

__all__ = [
    "BANDAI",
    "BUILTIN_PROFILES",
    "CMU",
    "CMU_MB",
    "MIRROR_X",
    "STYLE100",
    "BVHConfig",
    "BVHError",
    "Motion",
    "ProfileError",
    "Skeleton",
    "SkeletonProfile",
    "SkatingConfig",
    "detect_profile",
    "end_site_positions",
    "estimate_scale",
    "foot_skating_mm",
    "euler_to_matrix",
    "format_bvh",
    "forward_kinematics",
    "forward_kinematics_matrices",
    "get_profile",
    "matrix_from_quat",
    "matrix_from_sixd",
    "matrix_to_euler",
    "mirror_corrections",
    "mirror_motion",
    "mirror_positions",
    "motion_foot_skating",
    "parse_bvh",
    "quat_from_matrix",
    "read_bvh",
    "reference_pose",
    "rotations",
    "sixd_from_matrix",
    "skating_weight",
    "write_bvh",
]

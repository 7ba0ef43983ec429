"""Pure-numpy kinematics of the armstrike arm and the pinhole camera model.

Public API: the arm's DH config, :func:`forward` and :func:`inverse`, rigid
transforms, and the camera model (``CameraConfig``, ``PinholeCamera``,
``project``, ``unproject_to_plane``). Imports nothing but numpy.
"""

from kinematics.arm import FKResult, IKResult, forward, in_limits, inverse, tip_position
from kinematics.camera import (
    CameraConfig,
    PinholeCamera,
    clamp_window,
    extrinsics_from_view_matrix,
    intrinsics_from_projection_matrix,
    look_at_view_matrix,
    perspective_projection_matrix,
    project,
    projection_matrix_from_intrinsics,
    unproject_to_plane,
    window_intrinsics,
)
from kinematics.config import DEFAULT_ARM, ArmConfig, BatConfig
from kinematics.transforms import dh_transform, invert_transform, make_transform, transform_points

__all__ = [
    "DEFAULT_ARM",
    "ArmConfig",
    "BatConfig",
    "CameraConfig",
    "FKResult",
    "IKResult",
    "PinholeCamera",
    "clamp_window",
    "dh_transform",
    "extrinsics_from_view_matrix",
    "forward",
    "tip_position",
    "in_limits",
    "intrinsics_from_projection_matrix",
    "inverse",
    "invert_transform",
    "look_at_view_matrix",
    "make_transform",
    "perspective_projection_matrix",
    "project",
    "projection_matrix_from_intrinsics",
    "transform_points",
    "unproject_to_plane",
    "window_intrinsics",
]

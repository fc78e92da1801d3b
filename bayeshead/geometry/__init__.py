"""Rotation geometry: the package's one rotation convention, and quaternion tools."""
from bayeshead.geometry.rotations import (
    ANGLE_NAMES,
    EULER_SEQUENCE,
    euler_to_matrix,
    euler_to_quat,
    euler_to_rotation,
    matrix_to_euler,
    quat_to_euler,
    rotation_to_euler,
    sign_continuous,
    unwrap_degrees,
)

__all__ = [
    "ANGLE_NAMES",
    "EULER_SEQUENCE",
    "euler_to_matrix",
    "euler_to_quat",
    "euler_to_rotation",
    "matrix_to_euler",
    "quat_to_euler",
    "rotation_to_euler",
    "sign_continuous",
    "unwrap_degrees",
]

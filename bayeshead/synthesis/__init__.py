"""Synthesis: cluster means, colored noise, key-points and SQUAD to head-motion trajectories."""
from bayeshead.synthesis.quaternion import (
    IDENTITY,
    quat_angle,
    quat_conjugate,
    quat_exp,
    quat_inverse,
    quat_log,
    quat_multiply,
    quat_norm,
    quat_normalize,
    quat_power,
    slerp,
)
from bayeshead.synthesis.squad import DEFAULT_STEP, key_frames, smooth_euler, squad
from bayeshead.synthesis.trajectory import (
    Trajectory,
    apply_amplitude,
    colored_noise,
    synthesize_pose_trajectory,
    synthesize_trajectory,
)

__all__ = [
    "DEFAULT_STEP",
    "IDENTITY",
    "Trajectory",
    "apply_amplitude",
    "colored_noise",
    "key_frames",
    "quat_angle",
    "quat_conjugate",
    "quat_exp",
    "quat_inverse",
    "quat_log",
    "quat_multiply",
    "quat_norm",
    "quat_normalize",
    "quat_power",
    "slerp",
    "smooth_euler",
    "squad",
    "synthesize_pose_trajectory",
    "synthesize_trajectory",
]

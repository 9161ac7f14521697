"""Poses to controller states (docs/robot.md, "Pose sources"). Pure functions of plain floats, so the
rclpy callbacks stay thin and the geometry is tested without ROS.

The state is the unicycle's x = (x1, x2, x3) in goal coordinates (docs/math.md section 2): the axle
centre relative to the goal, rotated into the goal's heading, and the heading error wrapped to
(-pi, pi].
"""

from __future__ import annotations

import math

from controllers.field.recordings import yaw_from_quaternion as yaw_from_quaternion
from controllers.frames import goal_state as goal_state


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """(qx, qy, qz, qw) of a rotation by yaw about z."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def valid_pose(px: float, py: float, qx: float, qy: float, qz: float, qw: float) -> bool:
    """Finite position and a finite quaternion of non-negligible norm; anything else is rejected."""
    values = (px, py, qx, qy, qz, qw)
    if not all(math.isfinite(v) for v in values):
        return False
    return qx * qx + qy * qy + qz * qz + qw * qw > 1e-12

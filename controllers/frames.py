"""Poses to controller states (docs/robot.md, "Pose sources"): the unicycle's x = (x1, x2, x3) in
goal coordinates (docs/math.md section 2), the axle centre relative to the goal rotated into the
goal's heading and the heading error wrapped to (-pi, pi]. Plain floats: the robot node calls it
per pose, ``lyapopt compare`` per recorded pose."""

from __future__ import annotations

import math

import numpy as np

from .laws import wrap


def yaw_of_quaternion(qx, qy, qz, qw):
    """The rotation about z (rad, in (-pi, pi]) of unit quaternions (x, y, z, w), scalars or arrays
    alike: the Z angle of the ZYX (yaw, pitch, roll) convention, as
    ``scipy.spatial.transform.Rotation.as_euler("ZYX")[0]`` gives it (tests/test_deploy_law.py
    checks the two agree), in closed form for the node's per-pose call and the physics loop."""
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def goal_state(
    px: float, py: float, yaw: float, goal: tuple[float, float, float], marker_offset: float = 0.0
) -> tuple[float, float, float]:
    """x in goal coordinates from a pose (px, py, yaw) in the pose frame.

    The pose is of a point ``marker_offset`` metres ahead of the axle centre along the body axis
    (a motion-capture marker); the centre is px - d cos(yaw), py - d sin(yaw).
    """
    cx = px - marker_offset * math.cos(yaw)
    cy = py - marker_offset * math.sin(yaw)
    gx, gy, gyaw = goal
    c, s = math.cos(gyaw), math.sin(gyaw)
    dx, dy = cx - gx, cy - gy
    return c * dx + s * dy, -s * dx + c * dy, float(wrap(yaw - gyaw, np))

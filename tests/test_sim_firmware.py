"""The simulated robot's step (``lyapopt_tb3.robot_model.RobotModel``, what lyapopt-tb3-sim runs)
drives the firmware path of its profile (docs/robot.md, "The firmware path"): on ``burger`` (the
ROS 2 firmware) a command whose wheel goal the XL430 refuses does not move that wheel, on
``burger-ros1`` the same command is clamped. Each command is held for 0.6 s from rest at 50 Hz,
then zero for 0.4 s; the pose's change over the hold is what the robot did. The simulated robot
over ROS is tests/test_deploy_ros.py."""

from __future__ import annotations

import math

import numpy as np
from lyapopt_tb3.robot_model import RobotModel

from controllers.profiles import get_profile

COMMANDS = ((0.0, 2.84), (0.3, 0.0), (0.2, 0.2), (0.1, 1.0))
HOLD, REST = 0.6, 0.4  # s
RATE_HZ, COMMAND_HZ = 500.0, 50.0


def _run(robot: str) -> list[np.ndarray]:
    """The pose change (dx, dy, dyaw) of each command's hold on the simulated ``robot``: the
    command published every 20 ms as a teleop node would, the robot stepped at 500 Hz."""
    model = RobotModel(get_profile(robot), (0.0, 0.0, 0.0), RATE_HZ)
    every = round(RATE_HZ / COMMAND_HZ)

    def hold(u, seconds: float) -> None:
        for k in range(round(seconds * RATE_HZ)):
            if k % every == 0:
                model.command(u, model.sim_ns)
            model.tick(model.sim_ns)

    out = []
    for u in COMMANDS:
        before = model.x.copy()
        hold(u, HOLD)
        hold((0.0, 0.0), REST)
        out.append(model.x - before)
    return out


def test_the_simulated_ros2_burger_ignores_refused_goals_and_the_ros1_burger_clamps():
    spin, ahead, left_only, arc = _run("burger")
    assert np.allclose(spin, 0.0, atol=1e-9) and np.allclose(ahead, 0.0, atol=1e-9)
    assert left_only[2] < -0.3  # the right wheel refuses 272 units: the robot turns clockwise
    assert arc[2] > 0.3 and math.hypot(arc[0], arc[1]) > 0.03  # (0.1, 1.0) is inside the limits: its arc
    spin, ahead, left_only, arc = _run("burger-ros1")
    assert spin[2] > 1.0 and math.hypot(ahead[0], ahead[1]) > 0.08  # clamped to 265 units, not refused
    assert left_only[2] > 0.01  # (0.2, 0.2) clamped: the right wheel at its limit, still counter-clockwise

"""The simulated robot without ROS (docs/deploy.md, "The simulated robot"): ``RobotModel`` queues
each command with its arrival time and, every step of 1 / rate_hz simulated seconds, applies
``controllers.robot.drive`` to the command that arrived ``command_latency`` ago (driver truncation,
wheel clamp, quantum, dead zone, acceleration, scales; the wheel speeds carried from step to step)
and integrates the unicycle exactly under zero-order hold (``unicycle_step``, docs/math.md section
2); or, with the MuJoCo plant, the profile's firmware path and the physics
(``controllers.physics.Burger``, docs/physics-plant.md). ``lyapopt_tb3.sim`` publishes its state
over ROS; ``lyapopt_tb3.inprocess`` steps it beside the controller's loop.
"""

from __future__ import annotations

import collections

import numpy as np

PHYSICS_TIMESTEP = 5e-4  # s, of controllers.physics.Burger
PLANTS = ("kinematic", "mujoco")


class RobotModel:
    """The robot ``robot`` (a profile) from pose ``x0``, stepped at ``rate_hz`` on the ``plant``.
    ``command(u, now_ns)`` is a command's arrival; ``tick(now_ns)`` one step, with the commands
    that have arrived by ``now_ns`` less the latency. After it: the pose ``x``, the true motion
    ``u_applied`` over the step, and the simulated time ``sim_ns`` (steps x 1 / rate_hz)."""

    def __init__(self, robot, x0, rate_hz: float, plant: str = "kinematic") -> None:
        self.robot = robot
        self.x = np.asarray(x0, dtype=np.float64)
        self.h = 1.0 / rate_hz
        if plant == "mujoco":
            self._advance = make_physics_advance(robot, self.x, self.h)
        else:
            self._advance = make_advance(robot)
        self.wheels = np.zeros(4)  # speeds and goals (controllers.robot.rest_wheels)
        self.u_cmd = np.zeros(2)  # the command that has reached the robot
        self._queue: collections.deque = collections.deque()  # (arrival ns, command)
        self._latency_ns = round(robot.command_latency * 1e9)
        self.u_applied = (0.0, 0.0)
        self.sim_ns = 0
        self.steps = 0
        self.commands = 0

    def command(self, u, now_ns: int) -> None:
        self._queue.append((now_ns, np.array(u, dtype=float)))
        self.commands += 1

    def tick(self, now_ns: int) -> None:
        due = now_ns - self._latency_ns
        while self._queue and self._queue[0][0] <= due:
            self.u_cmd = self._queue.popleft()[1]
        out = np.asarray(self._advance(self.x, self.wheels, self.u_cmd, self.h, self.sim_ns * 1e-9))
        n = len(out) - 5
        self.x, self.wheels, self.u_applied = out[:3], out[3 : 3 + n], (float(out[-2]), float(out[-1]))
        self.steps += 1
        self.sim_ns = round(self.steps * self.h * 1e9)


def make_advance(robot):
    """(x, wheels, u, h, t) -> (x after h, wheel state, true (v, omega)), jitted: u clipped to the
    box, then ``drive`` over [t, t + h) with the motor loop's ticks at phase 0 of the simulated
    clock (the command here is the one that has reached the robot)."""
    import jax
    import jax.numpy as jnp

    from controllers.robot import drive, motor_tick, rest_wheels, unicycle_step

    @jax.jit
    def advance(x, wheels, u, h, t):
        u = _boxed(jnp, u, robot)
        v, wheels = drive(u, wheels, robot, h, motor_tick(t, h, 0.0, robot))
        return jnp.concatenate([unicycle_step(x, v, h), wheels, v])

    advance(jnp.zeros(3), rest_wheels(), jnp.zeros(2), 1e-3, 0.0).block_until_ready()
    return advance


def _boxed(xp, u, robot):
    """u clipped to the box (max_linear, max_angular)."""
    return xp.stack([xp.clip(u[0], -robot.max_linear, robot.max_linear), xp.clip(u[1], -robot.max_angular, robot.max_angular)])


def make_physics_advance(robot, x0, h: float):
    """The same step on the MuJoCo Burger (``controllers.physics.Burger`` behind ``robot``'s firmware
    path): (x, wheels, u) -> (x after h, the measured wheel speeds, the body's (v, omega) over h)."""
    from controllers.physics import Burger, steps_per_period

    steps_per_period(h, PHYSICS_TIMESTEP)  # h must be whole physics steps (InputError names it)
    burger = Burger(x0, firmware=robot, timestep=PHYSICS_TIMESTEP)  # its motor ticks at phase 0, as make_advance's

    last = [None]

    def advance(x, wheels, u, h, t):
        u = _boxed(np, np.asarray(u, float), robot)
        if last[0] is None or not np.array_equal(u, last[0]):  # the firmware path once per new command
            burger.command(u)
            last[0] = u
        motion = burger.advance(h)
        return np.concatenate([burger.pose, burger.wheel_speeds, motion])

    return advance

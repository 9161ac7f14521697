"""The MuJoCo Burger (docs/physics-plant.md): its MJCF model, the resting state a run starts from,
the physics step with the servos, and one Burger driven as the robot is (``Burger``, open loop:
``hold_command``, ``open_loop_poses``). The batch under the controller is
:mod:`controllers.physics.closed_loop`.

The model, every number with its source (docs/physics-plant.md):

* bodies, masses, inertias and geometry: ROBOTIS-GIT/turtlebot3 (commit da785b7, 2025-12-15),
  ``turtlebot3_description/urdf/turtlebot3_burger.urdf`` (the former
  ``turtlebot3_burger.urdf.xacro``, same values at commit 6594c09). base_link 0.82573504 kg,
  inertia (ixx, iyy, izz, ixy, ixz, iyz) = (2.2124416e-3, 2.1193702e-3, 2.0064271e-3,
  -1.2294101e-5, 3.4938785e-5, -5.0120904e-6) kg m^2 at base_link's origin, 0.010 m above the
  floor (base_joint); collision box 0.140 x 0.140 x 0.143 m at (-0.032, 0, 0.070). Wheels
  (wheel_left/right_joint at (0, +-0.080, 0.023), rpy (-1.57, 0, 0), axis z): 0.028498940 kg,
  (1.1175580e-5, 1.1192413e-5, 2.0712558e-5, -4.2369783e-11, -5.9381719e-9, -1.4400107e-11)
  kg m^2, cylinder radius 0.033 m, length 0.018 m. Caster (caster_back_joint at (-0.081, 0,
  -0.004)): 0.005 kg, 0.001 kg m^2 on each axis; box 0.030 x 0.009 x 0.020 m. LDS
  (scan_joint at (-0.032, 0, 0.172)): 0.114 kg, 0.001 kg m^2 on each axis, cylinder radius
  0.055 m, length 0.0315 m at (0.015, 0, -0.0065).
* the servo: the XL430-W250's velocity PI loop from its control table (P 100, I 1000, PWM Limit
  885) driving the DC motor of its specifications (1.5 N m and 61 rev/min at 12.0 V, 1.4 N m and
  57 rev/min at 11.1 V), in :mod:`controllers.servo` with its sources; in front of it the board's
  motor loop, which sends the latest command's goals at its ticks (``motor_period``, its phase),
  and the servo's refusal of a goal beyond ``servo_limit`` (``controllers.robot.servo_goals``).

The body frame of the base is the axle centre (base_link's x, y; the wheels' height); the pose the
controller receives is its (x, y) and the yaw of its quaternion, unwrapped from update to update.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from lyapopt import require_x64
from lyapopt.errors import InputError
from lyapopt.validate import number_in

from ..frames import yaw_of_quaternion
from ..laws import wrap
from ..profiles import BURGER, RobotProfile
from ..robot import wheel_commands
from ..servo import XL430_12V, Servo, Wheels

# --- the Burger (turtlebot3_burger.urdf, see the module docstring) --------------------------------
WHEEL_RADIUS = 0.033  # m, wheel collision cylinder radius
WHEEL_SEPARATION = 0.160  # m, 2 x 0.080 (wheel joints' y)
WHEEL_WIDTH = 0.018  # m, wheel collision cylinder length
AXLE_ABOVE_BASE_LINK = 0.023  # m, the wheel joints' z in base_link
BASE_MASS = 0.82573504  # kg
BASE_INERTIA = (2.2124416e-03, 2.1193702e-03, 2.0064271e-03, -1.2294101e-05, 3.4938785e-05, -5.0120904e-06)
WHEEL_MASS = 2.8498940e-02  # kg
WHEEL_INERTIA = (1.1175580e-05, 1.1192413e-05, 2.0712558e-05, -4.2369783e-11, -5.9381719e-09, -1.4400107e-11)
CASTER_MASS = 0.005  # kg (inertia 0.001 kg m^2 per axis, as the URDF has it)
LIDAR_MASS = 0.114  # kg (inertia 0.001 kg m^2 per axis)
TOTAL_MASS = BASE_MASS + 2 * WHEEL_MASS + CASTER_MASS + LIDAR_MASS  # 1.0017 kg

# --- the contact model (docs/physics-plant.md, "Contacts": assumptions, not from the URDF) ---------
TIRE_FRICTION = 1.0  # sliding friction of tyre on floor (MuJoCo's default; rubber on a hard floor)
CONTACT_SOLREF = "0.005 1"  # s, critically damped (stiffer contacts made the body chatter on its tyres)
CONTACT_SOLIMP = "0.9 0.95 0.001"  # MuJoCo's default impedance
NOSLIP_ITERATIONS = 3  # removes the soft friction cone's creep (docs/physics-plant.md)
MAX_TIMESTEP = 1e-3  # s: solref's 5 ms time constant wants at least two steps, the servo loop more
SETTLE_TIME = 0.5  # s the model rests on the floor before it is placed at a start


def wheel_load_inertia() -> float:
    """kg m^2: a wheel's axial inertia plus half the robot's mass at the wheel radius (straight
    motion), the inertia the servo drives."""
    return WHEEL_INERTIA[2] + 0.5 * TOTAL_MASS * WHEEL_RADIUS**2


def _fullinertia(i: tuple[float, ...]) -> str:
    return " ".join(f"{v:.10g}" for v in i)


def burger_mjcf(servo: Servo = XL430_12V, timestep: float = 5e-4) -> str:
    """The Burger in MJCF (module docstring; frames of the URDF, moved to the axle centre: base_link
    is 0.023 m below it). Each wheel's hinge carries the geared rotor (armature) and the motor's
    torque-speed slope (damping); a motor actuator applies stall torque x duty, which
    :class:`controllers.servo.Wheels` sets at every step (``ctrl`` = right, left)."""
    z = -AXLE_ABOVE_BASE_LINK  # base_link's origin in the base frame
    torque = servo.stall_torque
    wheel_geom = (
        f'<geom name="tire_{{side}}" type="ellipsoid" size="{WHEEL_RADIUS} {WHEEL_RADIUS} {WHEEL_WIDTH / 2}"'
        f' condim="3" friction="{TIRE_FRICTION} 0.005 0.0001"/>'
    )
    wheels = []
    for side, y in (("right", -WHEEL_SEPARATION / 2), ("left", WHEEL_SEPARATION / 2)):
        wheels.append(
            f"""
      <body name="wheel_{side}" pos="0 {y} 0" euler="-90 0 0">
        <joint name="wheel_{side}" type="hinge" axis="0 0 1" armature="{servo.armature:.10g}"
               damping="{servo.damping:.10g}"/>
        <inertial pos="0 0 0" mass="{WHEEL_MASS}" fullinertia="{_fullinertia(WHEEL_INERTIA)}"/>
        {wheel_geom.format(side=side)}
      </body>"""
        )
    actuators = "".join(
        f"""
    <motor name="m_{side}" joint="wheel_{side}" ctrllimited="true" ctrlrange="{-torque} {torque}"/>"""
        for side in ("right", "left")
    )
    return f"""<mujoco model="turtlebot3_burger">
  <compiler angle="degree" inertiafromgeom="false"/>
  <option timestep="{timestep:.10g}" integrator="implicitfast" gravity="0 0 -9.81"
          noslip_iterations="{NOSLIP_ITERATIONS}"/>
  <default>
    <geom solref="{CONTACT_SOLREF}" solimp="{CONTACT_SOLIMP}"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" friction="{TIRE_FRICTION} 0.005 0.0001"/>
    <body name="base" pos="0 0 {WHEEL_RADIUS}">
      <freejoint name="base"/>
      <inertial pos="0 0 {z}" mass="{BASE_MASS}" fullinertia="{_fullinertia(BASE_INERTIA)}"/>
      <geom name="base_box" type="box" pos="-0.032 0 {z + 0.070:.6g}" size="0.070 0.070 0.0715"/>
      {"".join(wheels)}
      <body name="caster_back" pos="-0.081 0 {z - 0.004:.6g}">
        <inertial pos="0 0 0" mass="{CASTER_MASS}" diaginertia="0.001 0.001 0.001"/>
        <geom name="caster" type="sphere" pos="0 0 -0.001" size="0.005" condim="1"/>
      </body>
      <body name="base_scan" pos="-0.032 0 {z + 0.172:.6g}">
        <inertial pos="0 0 0" mass="{LIDAR_MASS}" diaginertia="0.001 0.001 0.001"/>
        <geom name="lds" type="cylinder" pos="0.015 0 -0.0065" size="0.055 0.01575"/>
      </body>
    </body>
  </worldbody>
  <actuator>{actuators}
  </actuator>
</mujoco>
"""


def _mujoco():
    try:
        import mujoco
    except ImportError as exc:  # a required dependency (pyproject.toml); say how to get it
        raise ImportError("the physics plant needs the mujoco package: pip install mujoco") from exc
    return mujoco


@functools.lru_cache(maxsize=8)
def burger_model(servo: Servo = XL430_12V, timestep: float = 5e-4):
    """The compiled MjModel and its resting state (qpos, the servos' PI sums (2,)) after
    SETTLE_TIME on the floor at the origin, the servos holding goal 0."""
    mujoco = _mujoco()
    model = mujoco.MjModel.from_xml_string(burger_mjcf(servo, timestep))
    data = mujoco.MjData(model)
    wheels = Wheels(servo, BURGER, np.zeros(1), np.zeros(2))
    for _ in range(int(round(SETTLE_TIME / timestep))):
        _drive([data], wheels, model, timestep)
    return model, (data.qpos.copy(), wheels.integral[:, 0].copy())


def _drive(datas, wheels: Wheels, model, timestep: float) -> None:
    """One physics step of every run: the servos' PI torques from the wheels' speeds, then mj_step."""
    mujoco = _mujoco()
    torque = wheels.torque(np.array([d.qvel[6:8] for d in datas]).T, timestep)
    for i, d in enumerate(datas):
        d.ctrl[:] = torque[:, i]
        mujoco.mj_step(model, d)


def yaw_of(quaternion: np.ndarray) -> np.ndarray:
    """The heading (rad, in (-pi, pi]) of unit quaternions (w, x, y, z), shape (4,) or (4, B)."""
    w, x, y, z = quaternion
    return yaw_of_quaternion(x, y, z, w)


def _yaw_quaternion(angle: float) -> np.ndarray:
    return np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


def _quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def placed(model, rest: tuple[np.ndarray, np.ndarray], pose: np.ndarray):
    """An MjData at rest at ``pose`` (x, y, heading) in goal coordinates: the resting state's height,
    tilt and wheel angles, its heading replaced by the pose's (the servos' sums: ``rest[1]``)."""
    mujoco = _mujoco()
    qpos = rest[0]
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    level = _quaternion_product(_yaw_quaternion(-float(yaw_of(qpos[3:7]))), qpos[3:7])
    data.qpos[0:2] = pose[0:2]
    data.qpos[3:7] = _quaternion_product(_yaw_quaternion(float(pose[2])), level)
    mujoco.mj_forward(model, data)
    return data


def steps_per_period(period: float, timestep: float) -> int:
    """Physics steps per controller period; the timestep must divide the period."""
    number_in(timestep, "timestep", 1e-5, MAX_TIMESTEP, unit="s")
    n = round(period / timestep)
    if n < 1 or abs(n * timestep - period) > 1e-9 * period:
        raise InputError(
            f"timestep must divide the controller period ({period:g} s) into whole steps of at most "
            f"{MAX_TIMESTEP:g} s, got {timestep!r}"
        )
    return n


def _check_finite(datas, t: float) -> None:
    """FloatingPointError for a run whose state is not finite or that MuJoCo had to reset."""
    mujoco = _mujoco()
    for i, d in enumerate(datas):
        bad = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
        if bad or not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            raise FloatingPointError(
                f"MuJoCo plant: run {i} became non-finite (or unstable) by t = {t:.4f} s; "
                f"qpos = {np.array2string(d.qpos, precision=4)}"
            )


def _motion(before: np.ndarray, after: np.ndarray, h: float) -> np.ndarray:
    """The base's (v, omega) over a period from its poses at both ends (chord along the mean
    heading)."""
    d = after - before
    mid = before[2] + 0.5 * d[2]
    return np.stack([(d[0] * np.cos(mid) + d[1] * np.sin(mid)) / h, d[2] / h])


def _wheel_speeds(datas) -> np.ndarray:
    """Measured wheel speeds joint velocity x radius (right, left), (2, B), m/s."""
    return np.array([[d.qvel[6] * WHEEL_RADIUS, d.qvel[7] * WHEEL_RADIUS] for d in datas]).T


# --- open loop: a constant command (tests, docs/physics-plant.md) ---------------------------------


class Held(NamedTuple):
    """An open-loop run under a constant command: time (n,) s, the base pose (n, 3) and the
    wheels' measured speeds joint velocity x radius (n, 2) (right, left) m/s, sampled every step,
    the board's wheel goals of the command (2,) m/s, and the goals the servos held in each step
    (n, 2) m/s (the motor loop's, less those refused)."""

    t: np.ndarray
    pose: np.ndarray
    wheels: np.ndarray
    commanded: np.ndarray
    goals: np.ndarray


class Burger:
    """One MuJoCo Burger at rest at ``pose``, driven as the robot is (the simulated robot of
    ``lyapopt-tb3-sim plant:=mujoco``).

    ``command(u)`` is where a command (v, omega) reaches the robot: the board computes its wheel
    goals (``wheel_commands`` of ``firmware``) and holds them as the latest command's; it sends
    them to the servos at the next tick of its motor loop (every ``firmware.motor_period`` s of
    this robot's clock from 0, offset by ``phase``: ticks at j motor_period - phase; at every step
    without a motor loop), where a servo refuses a goal beyond ``servo_limit`` and keeps its
    previous one. ``step`` and ``advance`` run the physics and, at every step, the motor loop and
    the servos' PI loops (:mod:`controllers.servo`); ``pose`` is the axle centre's (x, y) and the
    yaw unwrapped step by step. ``phase`` defaults to the profile's ``motor_phase``, 0 where that
    is None (drawn per run in the simulator; the simulated robot's clock is its own)."""

    def __init__(
        self,
        pose=(0.0, 0.0, 0.0),
        firmware: RobotProfile = BURGER,
        servo: Servo = XL430_12V,
        timestep: float = 5e-4,
        phase: float | None = None,
    ) -> None:
        require_x64("controllers.physics.Burger")
        number_in(timestep, "timestep", 1e-5, MAX_TIMESTEP, unit="s")
        if phase is None:
            phase = 0.0 if firmware.motor_phase is None else firmware.motor_phase
        if firmware.motor_period > 0:
            number_in(phase, "phase", 0.0, firmware.motor_period, unit="s")
        self.firmware, self.servo, self.timestep = firmware, servo, timestep
        self.model, rest = burger_model(servo, timestep)
        self.data = placed(self.model, rest, np.asarray(pose, dtype=float))
        self.wheels = Wheels(servo, firmware, np.array([float(phase)]), rest[1])
        self.heading = float(pose[2])
        self.steps = 0

    @property
    def time(self) -> float:
        """s of this robot's clock: physics steps so far x timestep."""
        return self.steps * self.timestep

    def command(self, u) -> np.ndarray:
        """Receive a command (v, omega): the board's wheel goals (right, left), m/s, which its motor
        loop sends at its next tick (returned)."""
        wheels = np.asarray(wheel_commands(jnp.asarray(u, jnp.float64), self.firmware))
        self.wheels.receive(wheels)
        return wheels

    def step(self, count: int = 1) -> None:
        """``count`` physics steps, each with the motor loop and the servos (unchecked: ``check``
        after a run of them)."""
        for _ in range(count):
            self.wheels.send(self.time, self.timestep)
            _drive([self.data], self.wheels, self.model, self.timestep)
            self.steps += 1
            self.heading += wrap(yaw_of(self.data.qpos[3:7]) - self.heading, np)

    def check(self) -> None:
        """FloatingPointError if the state has left the finite (or MuJoCo had to reset it)."""
        _check_finite([self.data], self.time)

    def advance(self, seconds: float) -> np.ndarray:
        """Step through ``seconds`` (a whole number of steps, else InputError), checked; the
        body's (v, omega) over them."""
        before = self.pose
        self.step(steps_per_period(seconds, self.timestep))
        self.check()
        return _motion(before[:, None], self.pose[:, None], seconds)[:, 0]

    @property
    def pose(self) -> np.ndarray:
        return np.array([self.data.qpos[0], self.data.qpos[1], self.heading])

    @property
    def wheel_speeds(self) -> np.ndarray:
        """The measured wheel speeds (right, left), m/s."""
        return _wheel_speeds([self.data])[:, 0]

    @property
    def goals(self) -> np.ndarray:
        """The goals (right, left), m/s, the servos hold."""
        return self.wheels.goals[:, 0].copy()


def hold_command(
    u: tuple[float, float],
    duration: float,
    firmware: RobotProfile = BURGER,
    servo: Servo = XL430_12V,
    timestep: float = 5e-4,
    phase: float | None = None,
) -> Held:
    """The Burger at rest at the origin, then ``u`` = (v, omega) received at t = 0 and held for
    ``duration`` s: the board's wheel goals (``wheel_commands``) to the servos at the motor loop's
    ticks (``phase``: as :class:`Burger`; 0, the default, ticks at t = 0)."""
    number_in(duration, "duration", 0.0, 1e4, open_lo=True, unit="s")
    robot = Burger(firmware=firmware, servo=servo, timestep=timestep, phase=phase)
    commanded = robot.command(u)
    n = int(round(duration / timestep))
    pose, wheels, goals = np.empty((n, 3)), np.empty((n, 2)), np.empty((n, 2))
    for k in range(n):
        robot.step()
        pose[k], wheels[k], goals[k] = robot.pose, robot.wheel_speeds, robot.goals
    robot.check()
    return Held(timestep * np.arange(1, n + 1), pose, wheels, commanded, goals)


def open_loop_poses(
    t_cmd_ns: np.ndarray,
    u: np.ndarray,
    t_pose_ns: np.ndarray,
    firmware: RobotProfile = BURGER,
    servo: Servo = XL430_12V,
    timestep: float = 5e-4,
) -> np.ndarray:
    """A recording of the Burger driven open loop: each command u[i] (v, omega) received at
    t_cmd_ns[i], through the firmware's ``wheel_commands`` to the servos at the motor loop's ticks
    (:class:`Burger`, phase the profile's or 0), at rest at the origin before the first; its poses
    (px, py, yaw unwrapped) at t_pose_ns (N, 3), the times in ns from the same origin (0: the
    start of the physics). What ``controllers.field.identify`` fits a profile to."""
    require_x64("controllers.physics.open_loop_poses")
    t_cmd, t_pose = np.asarray(t_cmd_ns, np.int64), np.asarray(t_pose_ns, np.int64)
    if len(t_cmd) != len(u) or len(t_cmd) == 0 or np.any(np.diff(t_cmd) < 0) or np.any(np.diff(t_pose) < 0):
        raise InputError("open_loop_poses: t_cmd_ns must be sorted and as long as u (M, 2); t_pose_ns sorted")
    robot = Burger(firmware=firmware, servo=servo, timestep=timestep)
    u = np.asarray(u, float)
    out, k, j, t = np.empty((len(t_pose), 3)), -1, 0, 0.0
    while j < len(t_pose):
        while k + 1 < len(t_cmd) and t_cmd[k + 1] * 1e-9 <= t + 1e-12:
            k += 1
            robot.command(u[k])
        while j < len(t_pose) and t_pose[j] * 1e-9 <= t + 1e-12:
            out[j] = robot.pose
            j += 1
        robot.step()
        t += timestep
    robot.check()
    return out


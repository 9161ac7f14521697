"""Robot profiles: everything between the command the controller publishes and the motion of the
wheels, as one frozen, validated, JSON-serialisable object (docs/robot-profile.md).

``burger`` is the TurtleBot3 Burger as ROS 2 drives it (docs/robot.md, "The firmware path"): the
driver truncates the command to 0.01 steps, the ROS 2 OpenCR firmware constrains it to its model's
0.2108 m/s and 2.635 rad/s, its 50 Hz motor loop sends the latest command every 20 ms as wheel goals
constrained to 337 units and cast to whole units (0.00079 m/s), and each XL430 refuses a goal beyond
its Velocity Limit of 265 units (0.2097 m/s), keeping its previous one; each wheel follows its goal
at 1 m/s^2 (``burger-instant``: at once). ``burger-ros1`` is the ROS 1 firmware's: float commands,
the same body constraint, each wheel clamped to 265 units, a 33 ms motor loop. ``ideal`` is the box |u_1| <= 0.22,
|u_2| <= 2.84 with no imperfection, for reproducing the published experiment. The model that
applies a profile is :mod:`controllers.robot`; this module only describes and validates.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from typing import Any

from lyapopt.errors import InputError
from lyapopt.flowtime import Limits
from lyapopt.jsonsafe import read_json, write_json
from lyapopt.validate import number_in
from lyapopt.vfile import ROBOT_SCHEMA

SCHEMA = ROBOT_SCHEMA

# TurtleBot3 Burger (docs/robot.md): velocity limits of its own tools, wheel separation, firmware
BURGER_MAX_LINEAR = 0.22  # m/s
BURGER_MAX_ANGULAR = 2.84  # rad/s
BURGER_SEPARATION = 0.160  # m
VELOCITY_CONSTANT = 1263.632956882  # goal-velocity units per m/s of wheel speed (XL430, 0.033 m wheel)
SERVO_LIMIT_UNITS = 265  # the XL430-W250's Velocity Limit register (44), default
WHEEL_LIMIT_UNITS = SERVO_LIMIT_UNITS  # the ROS 1 firmware's clamp (BURGER_DXL_LIMIT_MAX_VELOCITY)
GOAL_LIMIT_UNITS = 337  # the ROS 2 firmware's goal constraint (LIMIT_X_MAX_VELOCITY, the XM430's)
BURGER_WHEEL_LIMIT = WHEEL_LIMIT_UNITS / VELOCITY_CONSTANT  # 0.2097 m/s per wheel
BURGER_SERVO_LIMIT = SERVO_LIMIT_UNITS / VELOCITY_CONSTANT  # 0.2097 m/s per wheel
BURGER_GOAL_LIMIT = GOAL_LIMIT_UNITS / VELOCITY_CONSTANT  # 0.2667 m/s per wheel
BURGER_WHEEL_QUANTUM = 1.0 / VELOCITY_CONSTANT  # 0.00079 m/s, one goal-velocity unit
DRIVER_TRUNCATION = 0.01  # int32(v * 100): steps of 0.01 m/s and 0.01 rad/s
# the ROS 2 firmware's model limits (turtlebot3.cpp): wheel radius 0.033 m, model_motor_rpm 61
BURGER_FIRMWARE_LINEAR = 0.033 * 2.0 * math.pi * 61 / 60  # 0.2108 m/s
BURGER_FIRMWARE_ANGULAR = BURGER_FIRMWARE_LINEAR / 0.080  # 2.635 rad/s
ROS2_MOTOR_PERIOD = 0.020  # s, INTERVAL_MS_TO_CONTROL_MOTOR
ROS1_MOTOR_PERIOD = 0.033  # s, the ROS 1 core's motor loop: 1000 / 30 ms in integer arithmetic
# per wheel, the TurtleBot3 Gazebo classic model's max_wheel_acceleration: the dynamics on which the
# published observations hold (docs/robot-profile.md, "Wheel dynamics")
BURGER_WHEEL_ACCELERATION = 1.0  # m/s^2


@dataclass(frozen=True)
class PoseModel:
    """How the controller sees the pose: at ``rate_hz`` (None: a fresh pose at every controller
    update), ``latency`` s old, with Gaussian noise of standard deviation ``noise`` (m, on x and y)
    and ``heading_noise`` (rad)."""

    rate_hz: float | None = None
    latency: float = 0.0
    noise: float = 0.0
    heading_noise: float = 0.0


@dataclass(frozen=True)
class RobotProfile:
    """The robot between the published command and the wheels (docs/robot-profile.md).

    Order of the model (:func:`controllers.robot.published` and :func:`controllers.robot.drive`):
    the controller clips to the box (max_linear, max_angular) and then each wheel to the tighter of
    ``wheel_limit`` and ``servo_limit`` so that the robot applies all it publishes; after
    ``command_latency`` the driver truncates it toward zero to steps of ``truncate``; the board
    constrains v and omega to ``body_max_linear`` and ``body_max_angular``; every ``motor_period``
    (0: at every update) it takes the latest command, computes the wheel speeds v -/+ omega d / 2,
    clamps each to ``wheel_limit``, cuts it to whole ``wheel_quantum`` units and sends it as the
    wheel's goal; a servo refuses a goal beyond ``servo_limit`` and keeps its previous one;
    a wheel commanded below ``dead_zone`` does not turn; the wheels follow their goals through
    the dynamics (:func:`controllers.robot.follow`): each wheel's speed lags its target with the
    time constant ``wheel_time_constant``, and that change is capped: the body's v rises by at
    most ``linear_acceleration`` and falls by at most ``linear_deceleration`` per second and omega
    changes by at most ``angular_acceleration`` (the Gazebo DiffDrive's speed limiter), each wheel
    by at most ``wheel_acceleration``; the robot moves at ``linear_scale`` and
    ``angular_scale`` times the speeds the wheels imply.
    """

    name: str = "burger"
    separation: float = BURGER_SEPARATION  # m
    max_linear: float = BURGER_MAX_LINEAR  # m/s
    max_angular: float = BURGER_MAX_ANGULAR  # rad/s
    truncate: float = DRIVER_TRUNCATION  # step, m/s and rad/s; 0 = none
    body_max_linear: float | None = BURGER_FIRMWARE_LINEAR  # m/s, the board's constraint of v; None = none
    body_max_angular: float | None = BURGER_FIRMWARE_ANGULAR  # rad/s, of omega; None = none
    motor_period: float = ROS2_MOTOR_PERIOD  # s, the board's motor loop (sample and hold); 0 = every update
    # s, the motor loop's ticks' offset from the controller's clock; None = unknown, drawn per run
    motor_phase: float | None = 0.0
    wheel_limit: float | None = BURGER_GOAL_LIMIT  # m/s per wheel, the board's clamp; None = none
    wheel_quantum: float = BURGER_WHEEL_QUANTUM  # m/s; 0 = none
    servo_limit: float | None = BURGER_SERVO_LIMIT  # m/s per wheel, beyond it a goal is refused; None = none
    wheel_acceleration: float | None = BURGER_WHEEL_ACCELERATION  # m/s^2 per wheel; None = unlimited
    linear_acceleration: float | None = None  # m/s^2, the largest rise of v; None = unlimited
    linear_deceleration: float | None = None  # m/s^2, the largest fall of v; None = unlimited
    angular_acceleration: float | None = None  # rad/s^2, the largest change of omega; None = unlimited
    wheel_time_constant: float = 0.0  # s, first-order lag of each wheel's speed; 0 = none
    dead_zone: float = 0.0  # m/s per wheel
    command_latency: float = 0.0  # s
    linear_scale: float = 1.0  # true / commanded
    angular_scale: float = 1.0
    pose: PoseModel = field(default_factory=PoseModel)

    def __post_init__(self) -> None:
        validate(self)

    def replace(self, **changes: Any) -> RobotProfile:
        """A copy with fields changed; ``pose_rate_hz``, ``pose_latency``, ``pose_noise`` and
        ``pose_heading_noise`` change the pose model's fields."""
        pose = {k[5:]: changes.pop(k) for k in list(changes) if k.startswith("pose_")}
        if pose:
            changes["pose"] = dataclasses.replace(changes.get("pose", self.pose), **pose)
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        return {"schema": SCHEMA, **dataclasses.asdict(self)}

    @property
    def wheel_speed_limit(self) -> float | None:
        """The largest wheel speed the robot applies: the tighter of the board's clamp and the
        servo's limit (None: neither). The controller saturates to it."""
        limits = [lim for lim in (self.wheel_limit, self.servo_limit) if lim is not None]
        return min(limits) if limits else None

    @property
    def ideal(self) -> bool:
        """True when the robot is exactly the box with no imperfection."""
        return dataclasses.replace(self, name=IDEAL.name) == IDEAL


# (field, lower bound, upper bound, unit, lower bound open); None fields are checked when set
_RANGES: tuple[tuple[str, float, float, str, bool], ...] = (
    ("separation", 0.0, 10.0, "m", True),
    ("max_linear", 0.0, 10.0, "m/s", True),
    ("max_angular", 0.0, 100.0, "rad/s", True),
    ("truncate", 0.0, 1.0, "step (0 = none)", False),
    ("body_max_linear", 0.0, 10.0, "m/s (null = none)", True),
    ("body_max_angular", 0.0, 100.0, "rad/s (null = none)", True),
    ("motor_period", 0.0, 1.0, "s (0 = every update)", False),
    ("motor_phase", 0.0, 1.0, "s (null = drawn per run)", False),
    ("wheel_limit", 0.0, 10.0, "m/s (null = none)", True),
    ("wheel_quantum", 0.0, 0.1, "m/s (0 = none)", False),
    ("servo_limit", 0.0, 10.0, "m/s (null = none)", True),
    ("wheel_acceleration", 0.0, 1e4, "m/s^2 (null = unlimited)", True),
    ("linear_acceleration", 0.0, 1e4, "m/s^2 (null = unlimited)", True),
    ("linear_deceleration", 0.0, 1e4, "m/s^2 (null = unlimited)", True),
    ("angular_acceleration", 0.0, 1e5, "rad/s^2 (null = unlimited)", True),
    ("wheel_time_constant", 0.0, 10.0, "s (0 = none)", False),
    ("dead_zone", 0.0, 1.0, "m/s", False),
    ("command_latency", 0.0, 1.0, "s", False),
    ("linear_scale", 0.0, 10.0, "", True),
    ("angular_scale", 0.0, 10.0, "", True),
)
def field_range(name: str) -> tuple[float, float]:
    """The (lower, upper) bound of a profile field (``_RANGES``): the one range of max_linear and
    max_angular, which the node's parameters of the same name take too."""
    for key, lo, hi, _, _ in _RANGES:
        if key == name:
            return lo, hi
    raise KeyError(name)


_POSE_RANGES: tuple[tuple[str, float, float, str, bool], ...] = (
    ("rate_hz", 0.0, 1e5, "Hz (null = every controller update)", True),
    ("latency", 0.0, 1.0, "s", False),
    ("noise", 0.0, 1.0, "m", False),
    ("heading_noise", 0.0, math.pi, "rad", False),
)
_OPTIONAL = (
    "wheel_limit", "servo_limit", "motor_phase", "body_max_linear", "body_max_angular", "wheel_acceleration", "linear_acceleration", "linear_deceleration", "angular_acceleration", "rate_hz"
)  # fmt: skip
# fields added after the schema was first written: a file without them has none of their effect
ADDED_FIELDS = {"linear_acceleration": None, "linear_deceleration": None, "angular_acceleration": None,
                "wheel_time_constant": 0.0, "body_max_linear": None, "body_max_angular": None,
                "motor_period": 0.0, "motor_phase": 0.0, "servo_limit": None}  # fmt: skip


def _check_range(where: str, value: Any, lo: float, hi: float, unit: str, open_lo: bool) -> None:
    number_in(value, f"robot profile: field '{where}'", lo, hi, open_lo=open_lo, unit=unit)


def validate(profile: RobotProfile) -> None:
    """Every field in its range; errors name the field, the allowed range and the value."""
    if not isinstance(profile.name, str) or not profile.name:
        raise InputError(f"robot profile: field 'name' must be a non-empty string, got {profile.name!r}")
    for name, lo, hi, unit, open_lo in _RANGES:
        value = getattr(profile, name)
        if value is None and name in _OPTIONAL:
            continue
        _check_range(name, value, lo, hi, unit, open_lo)
    if not isinstance(profile.pose, PoseModel):
        raise InputError(f"robot profile: field 'pose' must be a pose model, got {profile.pose!r}")
    for name, lo, hi, unit, open_lo in _POSE_RANGES:
        value = getattr(profile.pose, name)
        if value is None and name in _OPTIONAL:
            continue
        _check_range(f"pose.{name}", value, lo, hi, unit, open_lo)
    if profile.motor_phase is not None and profile.motor_phase > profile.motor_period:
        raise InputError(
            f"robot profile: field 'motor_phase' ({profile.motor_phase:g} s) must be in [0, motor_period = "
            f"{profile.motor_period:g} s] or null (drawn per run)"
        )
    for name in ("wheel_limit", "servo_limit"):
        limit = getattr(profile, name)
        if limit is not None and profile.wheel_quantum > limit:
            raise InputError(
                f"robot profile: field 'wheel_quantum' ({profile.wheel_quantum:g} m/s) must not exceed "
                f"'{name}' ({limit:g} m/s)"
            )


def from_json(doc: Any, where: str = "robot profile") -> RobotProfile:
    """A profile from its JSON object; every missing, unknown or bad key is named."""
    if not isinstance(doc, dict):
        raise InputError(f"{where}: expected a JSON object, got {type(doc).__name__}")
    if doc.get("schema") != SCHEMA:
        raise InputError(f"{where}: field 'schema' must be {SCHEMA!r}, got {doc.get('schema')!r}")
    names = [f.name for f in dataclasses.fields(RobotProfile)]
    unknown = sorted(set(doc) - set(names) - {"schema", "stderr"})
    if unknown:
        raise InputError(f"{where}: unknown keys {unknown}; allowed: schema, stderr, {', '.join(names)}")
    check_stderr(doc.get("stderr", {}), names, where)
    doc = {k: v for k, v in {**ADDED_FIELDS, **doc}.items() if k != "stderr"}
    missing = [n for n in names if n not in doc]
    if missing:
        raise InputError(f"{where}: missing keys {missing}")
    pose = doc["pose"]
    pose_names = [f.name for f in dataclasses.fields(PoseModel)]
    if not isinstance(pose, dict):
        raise InputError(f"{where}: field 'pose' must be an object with keys {', '.join(pose_names)}")
    bad = sorted(set(pose) ^ set(pose_names))
    if bad:
        raise InputError(f"{where}: field 'pose' must have exactly the keys {', '.join(pose_names)}; wrong: {bad}")
    values = {n: doc[n] for n in names if n != "pose"}
    try:
        return RobotProfile(**values, pose=PoseModel(**pose))
    except InputError as exc:
        raise InputError(str(exc).replace("robot profile", where, 1)) from None


# the fields of the wheel dynamics (controllers.robot.follow) at their values for wheels that reach
# every command at once
INSTANT_WHEELS: dict[str, float | None] = {
    "wheel_acceleration": None,
    "linear_acceleration": None,
    "linear_deceleration": None,
    "angular_acceleration": None,
    "wheel_time_constant": 0.0,
}


# the fields of the ROS 2 firmware's path at their values for a profile without it
NO_FIRMWARE: dict[str, float | None] = {
    "body_max_linear": None, "body_max_angular": None, "motor_period": 0.0, "servo_limit": None,
}  # fmt: skip

IDEAL = RobotProfile(
    name="ideal", truncate=0.0, wheel_limit=None, wheel_quantum=0.0, wheel_acceleration=None, **NO_FIRMWARE
)
# the Burger as ROS 2 drives it (the ROS 2 OpenCR firmware) with wheels that follow at 1 m/s^2 each
BURGER = RobotProfile()
# the same with wheels that reach every goal within a controller period
BURGER_INSTANT = BURGER.replace(name="burger-instant", wheel_acceleration=None)
# the ROS 1 firmware's path: float commands over rosserial (no truncation), the same body
# constraint, each wheel clamped to 265 units (so no goal is refused), a 33 ms motor loop
BURGER_ROS1 = BURGER.replace(
    name="burger-ros1", truncate=0.0, motor_period=ROS1_MOTOR_PERIOD, wheel_limit=BURGER_WHEEL_LIMIT, servo_limit=None,
)  # fmt: skip
# the profile named burger before the ROS 2 firmware was modelled (the 0.01 truncation of the ROS 2
# driver before the ROS 1 firmware's clamp, no motor loop): a robot no one runs, kept for the
# records and tests made on it; V files record their profile in full and need no name
BURGER_CLAMP = BURGER.replace(name="burger-clamp", wheel_limit=BURGER_WHEEL_LIMIT, **NO_FIRMWARE)
# the TurtleBot3 Burger of the current Gazebo (gz-sim) model, turtlebot3_gazebo/models/
# turtlebot3_burger/model.sdf: the Twist drives the DiffDrive directly (no driver, no firmware),
# whose speed limiter lets v rise by at most 1 m/s^2 (max_linear_acceleration 1.0) and fall at
# once; odometry at 30 Hz (odom_publisher_frequency)
GAZEBO = IDEAL.replace(name="gazebo", linear_acceleration=1.0, pose_rate_hz=30.0)
PROFILES: dict[str, RobotProfile] = {
    "burger": BURGER, "burger-instant": BURGER_INSTANT, "burger-ros1": BURGER_ROS1, "ideal": IDEAL, "gazebo": GAZEBO,
    "burger-clamp": BURGER_CLAMP,
}  # fmt: skip


def check_stderr(stderr: Any, names: list[str], where: str) -> dict[str, float]:
    """The optional ``stderr`` object of a profile file (docs/robot-profile.md): each key a
    numeric field of the profile, each value its stated standard error, a finite number >= 0."""
    if not isinstance(stderr, dict):
        raise InputError(f"{where}: field 'stderr' must be an object of field: standard error, got {type(stderr).__name__}")
    for key, value in stderr.items():
        if key not in names or key in ("name", "pose"):
            raise InputError(f"{where}: field 'stderr.{key}' names no numeric field of the profile")
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0
        if not ok:
            raise InputError(f"{where}: field 'stderr.{key}' must be a finite number >= 0, got {value!r}")
    return {k: float(v) for k, v in stderr.items()}


def load(path: str) -> RobotProfile:
    """A profile file (JSON, schema lyapopt.robot/1)."""
    return from_json(read_json(path, f"robot profile {path!r}"), f"robot profile {path!r}")


def stated_errors(spec: str | None) -> dict[str, float]:
    """The stated standard errors of a profile file's fields (its ``stderr`` object, written by
    ``lyapopt identify``); {} for a shipped profile or a file without one."""
    if not spec or spec in PROFILES:
        return {}
    doc = read_json(spec, f"robot profile {spec!r}")
    names = [f.name for f in dataclasses.fields(RobotProfile)]
    return check_stderr(doc.get("stderr", {}) if isinstance(doc, dict) else {}, names, f"robot profile {spec!r}")


def save(profile: RobotProfile, path: str, stderr: dict[str, float] | None = None) -> None:
    """Write ``profile`` (and the stated errors of its fitted fields, where given) atomically."""
    doc = profile.to_json()
    if stderr:
        doc["stderr"] = {k: float(v) for k, v in stderr.items()}
    write_json(path, doc)


def get_profile(spec: str) -> RobotProfile:
    """A shipped profile by name (PROFILES) or a profile file."""
    if spec in PROFILES:
        return PROFILES[spec]
    if os.path.exists(spec) or spec.endswith(".json"):
        return load(spec)
    raise InputError(f"--robot: unknown profile {spec!r}; use one of {', '.join(PROFILES)} or a profile JSON file")


def profile_limits(profile: RobotProfile) -> Limits:
    """A profile's limits as the flow time (lyapopt.flowtime) takes them: box, wheel speed limit, separation."""
    return Limits(profile.max_linear, profile.max_angular, profile.wheel_speed_limit, profile.separation)


# the fields a command-line override may set: flag -> (field for RobotProfile.replace, unit, optional)
OVERRIDES: dict[str, tuple[str, str, bool]] = {
    "max-linear": ("max_linear", "m/s, the box the controller saturates u_1 to", False),
    "max-angular": ("max_angular", "rad/s, the box the controller saturates u_2 to", False),
    "truncate": ("truncate", "driver truncation step toward zero (0 = none)", False),
    "body-max-linear": ("body_max_linear", "m/s, the firmware's constraint of v (none = none)", True),
    "body-max-angular": ("body_max_angular", "rad/s, the firmware's constraint of omega (none = none)", True),
    "motor-period": ("motor_period", "s, the firmware's motor loop (0 = every update)", False),
    "motor-phase": ("motor_phase", "s, the motor loop's offset from the controller's clock (none = drawn per run)", True),
    "wheel-limit": ("wheel_limit", "m/s per wheel, the firmware clamp (none = no clamp)", True),
    "wheel-quantum": ("wheel_quantum", "m/s, the firmware's wheel-speed unit (0 = none)", False),
    "servo-limit": ("servo_limit", "m/s per wheel, a goal beyond it is refused (none = none)", True),
    "wheel-acceleration": ("wheel_acceleration", "m/s^2 per wheel (none = unlimited)", True),
    "linear-acceleration": ("linear_acceleration", "m/s^2, the largest rise of v (none = unlimited)", True),
    "linear-deceleration": ("linear_deceleration", "m/s^2, the largest fall of v (none = unlimited)", True),
    "angular-acceleration": ("angular_acceleration", "rad/s^2, the largest change of omega (none = unlimited)", True),
    "wheel-time-constant": ("wheel_time_constant", "s, first-order lag of each wheel's speed (0 = none)", False),
    "dead-zone": ("dead_zone", "m/s, wheel speeds below this do not turn the wheel", False),
    "command-latency": ("command_latency", "s, delay before a command reaches the wheels", False),
    "linear-scale": ("linear_scale", "true / commanded linear speed", False),
    "angular-scale": ("angular_scale", "true / commanded angular speed", False),
    "pose-rate-hz": ("pose_rate_hz", "Hz, pose updates (none = every controller update)", True),
    "pose-latency": ("pose_latency", "s, age of the pose the controller sees", False),
    "pose-noise": ("pose_noise", "m, standard deviation of the pose noise on x, y", False),
    "heading-noise": ("pose_heading_noise", "rad, standard deviation of the heading noise", False),
}


def with_overrides(profile: RobotProfile, values: dict[str, float | None]) -> RobotProfile:
    """``profile`` with the fields of ``values`` (keys of OVERRIDES' fields) changed; the name
    records what changed (``burger+command_latency``)."""
    if not values:
        return profile
    changed = "+".join(k.replace("pose_heading_noise", "heading_noise") for k in values)
    return profile.replace(name=f"{profile.name}+{changed}", **values)

"""``lyapopt-tb3-sim``: a simulated TurtleBot3 Burger for tests and dry runs.

Subscribes to cmd_vel (Twist or TwistStamped, reliable depth 10 as the robot) and drives a robot
profile (docs/robot-profile.md): each command is clipped to the box (max_linear, max_angular) and
queued with its arrival time; every integration step applies ``controllers.robot.drive`` to the
command that arrived ``command_latency`` ago (driver truncation, wheel clamp, quantum, dead zone,
acceleration, scales; the wheel speeds carried from step to step) and integrates the unicycle
exactly under zero-order hold (``unicycle_step``, docs/math.md section 2) in steps of 1 / rate_hz
simulated seconds. The default robot is ``burger``, the TurtleBot3 Burger as ROS 2 drives it
(its firmware path and wheels); ``robot:=box`` is the box with the driver's 0.01 truncation and
nothing else, another profile's name or file that robot; the five override parameters change one
field each.
With ``plant:=mujoco`` the robot is the MuJoCo Burger instead (``controllers.physics.Burger``,
docs/physics-plant.md): the command that has arrived goes through the profile's firmware path
(``wheel_commands``) to the XL430 servo models, and the physics moves the body; the profile's
wheel dynamics and scales are the physics' own then.
After each step it publishes /odom (nav_msgs/Odometry), a PoseStamped and, with ``clock_factor`` > 0, /clock:
simulated time then runs at clock_factor times real time and nodes with use_sim_time follow it.
The transform odom -> base_footprint goes to /tf only where tf2_msgs is installed (with a ROS
installation): it has no wheel, so the pip install has no TF; RViz shows /odom or /pose with the
fixed frame odom all the same (docs/deploy.md, "The simulated robot").
"""

from __future__ import annotations

import math
import sys
import time

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMsg

from lyapopt.validate import number_in

from . import _ros
from .convert import quaternion_from_yaw
from .params import Param, ParameterError, default_stamped
from .robot_model import PHYSICS_TIMESTEP, PLANTS, RobotModel

NAME = "lyapopt-tb3-sim"

PARAMETERS: tuple[Param, ...] = (
    Param(
        "x0", "double_array", [-0.5, -0.5, 0.0], "start pose [x (m), y (m), yaw (rad)]", "3 finite numbers"
    ),
    Param(
        "rate_hz",
        "double",
        1000.0,
        "integration and publishing rate, steps per simulated second (one step per timer tick: "
        "rate_hz x clock_factor ticks per wall second must be within reach, about 1000 here)",
        "[1, 100000]",
    ),
    Param(
        "clock_factor",
        "double",
        0.0,
        "0: real time, no /clock; > 0: publish /clock, simulated time at this multiple of real time",
        "[0, 1000]",
    ),
    Param(
        "stamped",
        "bool",
        None,
        "expect TwistStamped (Jazzy and later) or Twist (Humble); default from ROS_DISTRO",
        "true or false",
    ),
    Param("cmd_topic", "string", "/cmd_vel", "velocity command topic", "a topic name"),
    Param("odom_topic", "string", "/odom", "nav_msgs/Odometry topic (reliable, depth 10)", "a topic name"),
    Param(
        "pose_topic",
        "string",
        "/pose",
        "geometry_msgs/PoseStamped topic (best effort, as motion capture)",
        "a topic name",
    ),
    Param("max_linear", "double", 0.22, "wheel-speed limit on u_1, m/s", "(0, 10]"),
    Param("max_angular", "double", 2.84, "limit on u_2, rad/s", "(0, 50]"),
    Param(
        "truncate",
        "bool",
        True,
        "truncate commands to 0.01 steps as the TurtleBot3 driver does",
        "true or false",
    ),
    Param(
        "robot",
        "string",
        "burger",
        "robot profile: burger (the TurtleBot3 Burger as ROS 2 drives it), another profile's name or a "
        "profile JSON file; box (or empty): the box (max_linear, max_angular) with the driver's "
        "truncation (truncate) and nothing else",
        "burger, box, '', a profile name or a file",
    ),
    Param("command_latency", "double", -1.0, "s before a command reaches the wheels (-1: the profile's)", "-1 or [0, 1]"),
    Param("wheel_limit", "double", -1.0, "m/s per wheel, the firmware clamp (-1: the profile's; 0: none)", "-1, 0 or (0, 10]"),
    Param(
        "wheel_acceleration",
        "double",
        -1.0,
        "m/s^2 per wheel (-1: the profile's; 0: unlimited)",
        "-1, 0 or (0, 10000]",
    ),
    Param("linear_scale", "double", -1.0, "true / commanded linear speed (-1: the profile's)", "-1 or (0, 10]"),
    Param("angular_scale", "double", -1.0, "true / commanded angular speed (-1: the profile's)", "-1 or (0, 10]"),
    Param(
        "plant",
        "string",
        "kinematic",
        "kinematic: the robot profile's model (controllers.robot.drive); mujoco: the MuJoCo Burger behind "
        "the profile's firmware path (1 / rate_hz a whole number of 0.5 ms physics steps)",
        "kinematic or mujoco",
    ),
    Param("frame_id", "string", "odom", "frame of the published poses", "a frame name"),
    Param("child_frame_id", "string", "base_footprint", "frame of the robot in Odometry", "a frame name"),
)


def _check(values: dict) -> dict:
    """Validate the simulator's parameters; ParameterError names the first bad one."""
    x0 = values["x0"]
    if not (len(x0) == 3 and all(math.isfinite(v) for v in x0)):
        raise ParameterError(f"parameter 'x0' must be 3 finite numbers [x, y, yaw], got {x0!r}")
    for name, lo, hi, open_lo in (
        ("rate_hz", 1.0, 1e5, False),
        ("clock_factor", 0.0, 1000.0, False),
        ("max_linear", 0.0, 10.0, True),
        ("max_angular", 0.0, 50.0, True),
    ):
        number_in(values[name], f"parameter '{name}'", lo, hi, open_lo=open_lo, error=ParameterError)
    for name in OVERRIDE_FIELDS:
        v = values[name]
        if not math.isfinite(v) or (v < 0 and v != -1.0):
            raise ParameterError(f"parameter '{name}' must be -1 (the profile's) or a value in its range, got {v!r}")
    if values["plant"] not in PLANTS:
        raise ParameterError(f"parameter 'plant' must be one of {', '.join(PLANTS)}, got {values['plant']!r}")
    if values["plant"] == "mujoco":
        for name in PHYSICS_OWN:
            if values[name] != -1.0:
                raise ParameterError(f"parameter '{name}' does not apply to plant mujoco (the physics sets it); leave it -1")
        steps = 1.0 / (values["rate_hz"] * PHYSICS_TIMESTEP)
        if abs(steps - round(steps)) > 1e-9 * steps:
            raise ParameterError(
                f"parameter 'rate_hz' must make 1 / rate_hz a whole number of {PHYSICS_TIMESTEP * 1e3:g} ms physics "
                f"steps with plant mujoco (e.g. 1000, 500, 400, 200), got {values['rate_hz']!r}"
            )
    values["profile"] = sim_profile(values)
    if values["stamped"] is None:
        import os

        values["stamped"] = default_stamped(os.environ.get("ROS_DISTRO"))
    return values


OVERRIDE_FIELDS = ("command_latency", "wheel_limit", "wheel_acceleration", "linear_scale", "angular_scale")
PHYSICS_OWN = ("wheel_acceleration", "linear_scale", "angular_scale")  # what the MuJoCo plant decides itself


def sim_profile(values: dict):
    """The simulated robot's profile from the parameters; ParameterError names a bad one."""
    from controllers.profiles import IDEAL, get_profile
    from lyapopt.errors import InputError

    try:
        if values["robot"] not in ("", "box"):
            robot = get_profile(values["robot"])
            if not values["truncate"]:
                robot = robot.replace(truncate=0.0)
        else:
            robot = IDEAL.replace(name="box", truncate=0.01 if values["truncate"] else 0.0)
        robot = robot.replace(max_linear=values["max_linear"], max_angular=values["max_angular"])
        changes = {}
        for name in OVERRIDE_FIELDS:
            v = values[name]
            if v == -1.0:
                continue
            changes[name] = None if (v == 0 and name in ("wheel_limit", "wheel_acceleration")) else v
    except InputError as exc:
        raise ParameterError(f"parameter 'robot': {exc}") from None
    for name, value in changes.items():  # each override on its own, so that the error names it
        try:
            robot.replace(**{name: value})
        except InputError as exc:
            raise ParameterError(f"parameter '{name}': {exc}") from None
    return robot.replace(name=robot.name + "+" + "+".join(changes), **changes) if changes else robot


class SimRobot(Node):
    def __init__(self, context) -> None:
        _ros.make_node(self, "lyapopt_tb3_sim", context)
        p = _check(_ros.declare(self, PARAMETERS))
        self.p = p
        self.model = RobotModel(p["profile"], p["x0"], p["rate_hz"], p["plant"])
        self.robot, self.h = self.model.robot, self.model.h
        kind = TwistStamped if p["stamped"] else Twist
        self.create_subscription(
            kind, p["cmd_topic"], self._on_cmd, _ros.RELIABLE
        )
        self._odom_pub = self.create_publisher(
            Odometry, p["odom_topic"], _ros.RELIABLE
        )
        self._pose_pub = self.create_publisher(PoseStamped, p["pose_topic"], qos_profile_sensor_data)
        self._clock_pub = None
        if p["clock_factor"] > 0:
            self._clock_pub = self.create_publisher(
                ClockMsg, "/clock", _ros.RELIABLE
            )
        self._odom, self._pose, self._clock_msg = Odometry(), PoseStamped(), ClockMsg()  # not _clock: rclpy's Node keeps its clock there
        self._tf_pub, self._tf = _tf_publisher(self, p["frame_id"], p["child_frame_id"])
        self._odom.header.frame_id = self._pose.header.frame_id = p["frame_id"]
        self._odom.child_frame_id = p["child_frame_id"]
        wall = self.h / p["clock_factor"] if p["clock_factor"] > 0 else self.h
        self._wall0 = time.monotonic()
        self.create_timer(wall, self._on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._publish_state(self._now_ns())
        self.get_logger().info(
            f"robot {self.robot.name} ({p['plant']}) at {list(p['x0'])}, {kind.__name__} on {p['cmd_topic']}, poses on {p['odom_topic']} and "
            f"{p['pose_topic']}, {p['rate_hz']:g} steps/s"
            + (f", /clock at {p['clock_factor']:g} x real time" if self._clock_pub else ", real time")
            + (f"; TF {p['frame_id']} -> {p['child_frame_id']}" if self._tf_pub else "; no /tf (no tf2_msgs)")
        )

    def _on_cmd(self, msg) -> None:
        self.model.command(_ros.twist_of(msg), self._now_ns())

    def _now_ns(self) -> int:
        return self.model.sim_ns if self._clock_pub else self.get_clock().now().nanoseconds

    def _on_tick(self) -> None:
        self.model.tick(self._now_ns())
        if self._clock_pub:
            self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(self.model.sim_ns, 1_000_000_000)
            self._clock_pub.publish(self._clock_msg)
        self._publish_state(self._now_ns())

    def _publish_state(self, stamp_ns: int) -> None:
        x, y, yaw = (float(v) for v in self.model.x)
        qx, qy, qz, qw = quaternion_from_yaw(yaw)
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        for msg, pose in ((self._odom, self._odom.pose.pose), (self._pose, self._pose.pose)):
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
            pose.position.x, pose.position.y = x, y
            pose.orientation.z, pose.orientation.w = qz, qw
        self._odom.twist.twist.linear.x, self._odom.twist.twist.angular.z = self.model.u_applied
        self._odom_pub.publish(self._odom)
        self._pose_pub.publish(self._pose)
        if self._tf_pub is not None:
            t = self._tf.transforms[0]
            t.header.stamp.sec, t.header.stamp.nanosec = sec, nanosec
            t.transform.translation.x, t.transform.translation.y = x, y
            t.transform.rotation.z, t.transform.rotation.w = qz, qw
            self._tf_pub.publish(self._tf)

    def report(self) -> str:
        """One line: simulated and wall time, commands, final pose; says so when the steps could
        not keep up with clock_factor (one step per timer tick: lower rate_hz)."""
        sim = self.model.steps * self.h
        wall = time.monotonic() - self._wall0
        factor = sim / max(wall, 1e-9)
        wanted = self.p["clock_factor"] or 1.0
        slow = f" (asked {wanted:g} x: lower rate_hz)" if factor < 0.9 * wanted else ""
        return (
            f"simulated {sim:.3f} s in {wall:.3f} s of wall time ({factor:.2f} x real time{slow}), "
            f"{self.model.commands} commands, final pose {[round(float(v), 5) for v in self.model.x]}"
        )


def _tf_publisher(node: Node, frame: str, child: str):
    """(a /tf publisher, its TFMessage with one transform frame -> child), or (None, None) where
    tf2_msgs is not installed: the Jazzy wheels have none (docs/deploy.md, "The simulated robot")."""
    try:
        from geometry_msgs.msg import TransformStamped
        from tf2_msgs.msg import TFMessage
    except ImportError:
        return None, None
    transform = TransformStamped()
    transform.header.frame_id, transform.child_frame_id = frame, child
    return node.create_publisher(TFMessage, "/tf", 100), TFMessage(transforms=[transform])


def run(args: list[str]) -> int:
    """The simulated robot's life: 0 after SIGINT or SIGTERM, 1 after an exception, 2 for a bad
    parameter; it logs its report at the end."""
    return _ros.run_node(
        NAME,
        PARAMETERS,
        args,
        SimRobot,
        lambda node, ended: node.get_logger().info(node.report()),
        doing="the simulation",
    )


def main(argv: list[str] | None = None) -> int:
    import lyapopt
    from lyapopt._config import use_compile_cache

    lyapopt.configure()
    use_compile_cache()  # the update compiles once per machine, not at every start
    return _ros.console_main(NAME, PARAMETERS, run, argv)


if __name__ == "__main__":
    sys.exit(main())

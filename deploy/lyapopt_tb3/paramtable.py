"""The controller node's parameter declarations: one ``Param`` (name, type, default, description,
allowed values) per ROS parameter, in the order the node declares them and docs/deploy.md's table
lists them (``python -m lyapopt_tb3.paramdoc``). Pure Python; their validation into a ``Config`` is
``params.resolve``, which re-exports ``Param`` and ``PARAMETERS``.

A default of None means "declared without a value": the V file's ``controller`` section, or else
the preset (docs/math.md section 5), supplies it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from controllers.profiles import field_range
from lyapopt.stoprule import StopRule


@dataclass(frozen=True)
class Param:
    """One ROS parameter: ``kind`` is string, double, bool or double_array."""

    name: str
    kind: str
    default: Any
    description: str
    allowed: str = ""


PARAMETERS: tuple[Param, ...] = (
    Param(
        "spec",
        "string",
        "",
        "V file (lyapopt optimize-V / score --export-best / tune) or peer file (tune --law); its controller section, "
        "else the preset, gives the defaults",
        "a readable V file or peer file, or empty",
    ),
    Param(
        "preset",
        "string",
        "",
        "published parameter set used when spec is empty (docs/math.md section 5; empty: P1); a spec "
        "without a controller section (gains) runs with its gains only when it is named, else it is refused",
        "empty, P1, P2, P3 or P4",
    ),
    Param(
        "mode",
        "string",
        None,
        "sampling: a(x) held over each period 2 pi/omega; continuous: a(x) at every update",
        "sampling or continuous",
    ),
    Param("gamma", "double", None, "gain gamma of a(x) = -gamma F^-1 grad V", "> 0"),
    Param("k1", "double", None, "oscillation gain on u_1", "> 0, k1 * k2 = 4"),
    Param("k2", "double", None, "oscillation gain on u_2", "> 0, k1 * k2 = 4"),
    Param("omega", "double", None, "oscillation frequency, rad/s", "> 0"),
    Param("tol_position", "double", None, "goal tolerance on hypot(x1, x2), m", "(0, 1]"),
    Param("tol_heading", "double", None, "goal tolerance on |x3|, rad", "(0, pi]"),
    Param(
        "goal",
        "double_array",
        [0.0, 0.0, 0.0],
        "goal pose [x (m), y (m), yaw (rad)] in the pose frame, driven to at start (drive_at_start)",
        "3 finite numbers",
    ),
    Param(
        "drive_at_start",
        "bool",
        True,
        "drive to goal as soon as poses arrive; false: stay idle until a goal arrives on goal_topic",
        "true or false (false needs a goal_topic)",
    ),
    Param(
        "goal_topic",
        "string",
        "/goal_pose",
        "geometry_msgs/PoseStamped goals at run time (RViz's 2D Goal Pose), in the frame of the poses: "
        "each new goal ends the run before it and starts one to it; empty: none, only goal",
        "a topic name, or empty",
    ),
    Param(
        "state_topic",
        "string",
        "~/state",
        "std_msgs/String with the node's state, published on change (reliable, transient local): "
        "idle, driving, reached or stale",
        "a topic name",
    ),
    Param(
        "pose_source",
        "string",
        "odom",
        "odom: nav_msgs/Odometry; pose: geometry_msgs/PoseStamped (motion capture)",
        "odom or pose",
    ),
    Param(
        "pose_topic",
        "string",
        "",
        "pose topic; empty: /odom for odom, /pose for pose",
        "a topic name, or empty",
    ),
    Param("cmd_topic", "string", "/cmd_vel", "velocity command topic", "a topic name"),
    Param(
        "stamped",
        "bool",
        None,
        "publish TwistStamped (Jazzy and later) instead of Twist (Humble); default from ROS_DISTRO",
        "true or false",
    ),
    Param(
        "rate_hz",
        "double",
        None,
        "control timer rate, Hz (default 1 / the V file's period, else 500)",
        "[1, 10000]",
    ),
    Param(
        "update_on_pose",
        "bool",
        None,
        "also update at once when a pose arrives (lowest latency); default true, false with the pose "
        "estimator (estimator_gain > 0), which predicts over the timer's period",
        "true or false",
    ),
    Param(
        "robot",
        "string",
        "",
        "robot profile whose saturation the published command gets (box, then each wheel clipped as the "
        "firmware does): burger, burger-instant, gazebo, ideal or a profile JSON file; empty: the V file's profile, else burger",
        "a shipped profile (burger, burger-instant, gazebo, ideal), a readable profile file, or empty",
    ),
    Param(
        "saturation",
        "string",
        None,
        "clip: publish the command clipped to the box and the wheels; time_scale (continuous mode): "
        "slow the law's own time by the factor its command exceeds them (default: the V file's, else clip)",
        "clip or time_scale",
    ),
    Param(
        "heading_margin",
        "double",
        None,
        "rad: the law's heading runs on through +-pi and turns back by a whole turn beyond pi + this "
        "(docs/math.md section 2); negative: never (the heading unwound since the start); default: "
        "the V file's, else never",
        "a finite number (< 0: never)",
    ),
    Param(
        "softening",
        "double",
        None,
        "delta of the oscillation amplitude sqrt(omega) (sqrt(|a_12| + delta) - sqrt(delta)) (docs/math.md "
        "section 2); 0: the published sqrt(omega |a_12|); default: the V file's, else 0",
        "a finite number >= 0",
    ),
    Param(
        "estimator_gain",
        "double",
        None,
        "the pose estimate the law sees (docs/math.md section 2, continuous mode): dead-reckoned from "
        "the published commands, carried across the robot profile's command and pose latencies, and moved by this "
        "share of the difference at each fresh pose (1: trust every pose); 0: none, the law sees the "
        "pose received; default: the V file's, else 0",
        "[0, 1]",
    ),
    Param(
        "stop",
        "string",
        "file",
        "the stop rule (docs/math.md section 2, \"Stopping\"), as lyapopt simulate --stop: file, the V file's "
        "(or the preset's) where it records one, else lyapopt's default; default, lyapopt's (brake within the "
        "tolerance, allowing for latency and wheels); published, the paper's (u = 0 as soon as the pose is within "
        "the tolerance); the stop_ parameters given override it",
        "file, default or published",
    ),
    Param(
        "stop_deceleration",
        "double",
        None,
        "m/s^2 per wheel, the slowest wheels the stop rule is safe for (docs/math.md section 2, "
        "\"Stopping\"): the approach speed limit, the believed wheel speeds and the braking ramp; 0: stop at "
        "once when the pose is within the tolerance (the published rule; the other stop_ parameters are then "
        f"unused); default: the V file's, else {StopRule().deceleration:g}",
        "[0, 1000]",
    ),
    Param(
        "stop_margin",
        "double",
        None,
        "m, the position tolerance is shrunk by this for the predicted resting pose; default: the V file's, "
        f"else {StopRule().margin:g}",
        "[0, tol_position)",
    ),
    Param(
        "stop_heading_margin",
        "double",
        None,
        "rad, the heading tolerance is shrunk by this for the predicted resting pose; default: the V "
        f"file's, else {StopRule().heading_margin:g}",
        "[0, tol_heading)",
    ),
    Param(
        "stop_latency",
        "double",
        None,
        "s, a command latency the stop rule allows for beyond the robot profile's; default: the V file's, "
        f"else {StopRule().latency:g}",
        "[0, 1]",
    ),
    Param(
        "stop_floor",
        "double",
        None,
        "m/s, the approach speed limit at the goal (above the driver's 0.01 m/s step); default: the V "
        f"file's, else {StopRule().floor:g}",
        "[0, 1]",
    ),
    Param(
        "stop_settle",
        "double",
        None,
        "s, the look again at rest: this long after the braking ramp ends, the mean of the fresh poses "
        "of the next stop_settle s decides: outside the tolerance the law drives again, inside it the "
        f"robot stays stopped for good; 0: stopped for good at once; default: the V file's, else {StopRule().settle:g}",
        "[0, 5]",
    ),
    Param(
        "max_linear",
        "double",
        None,
        "saturation of u_1, m/s (default: the robot profile's, Burger 0.22)",
        "(0, {:g}]".format(field_range("max_linear")[1]),
    ),
    Param(
        "max_angular",
        "double",
        None,
        "saturation of u_2, rad/s (default: the robot profile's, Burger 2.84)",
        "(0, {:g}]".format(field_range("max_angular")[1]),
    ),
    Param("pose_timeout", "double", 0.2, "a pose older than this stops the robot, s", "(0, 10]"),
    Param(
        "marker_offset",
        "double",
        0.0,
        "distance of the pose (marker) ahead of the wheel axle centre, m",
        "[-1, 1]",
    ),
    Param(
        "log_dir",
        "string",
        "lyapopt_trials",
        "folder for the trial CSV and JSON summary",
        "a writable folder",
    ),
    Param(
        "executor",
        "string",
        "events",
        "rclpy executor: single (SingleThreadedExecutor, pose arrival times from rmw) or events "
        "(experimental EventsExecutor: less dispatch overhead, arrival times from the callback)",
        "single or events",
    ),
)

"""The controller node's loop, or the identification drive's, driving the simulated robot in one
process on a simulated clock, without ROS (docs/deploy.md, "In one process"): ``loop.ControlLoop``
(what ``lyapopt-tb3`` runs) or ``drive_loop.DriveLoop`` (what ``lyapopt-tb3-excite`` runs) against
``robot_model.RobotModel`` (what ``lyapopt-tb3-sim`` runs), in the order their messages take over
ROS when every message arrives at once: the robot steps and publishes its pose (the node's
odometry) at each multiple of 1 / rate_hz; the node's timer fires at each multiple of 1 / its
rate_hz, after a pose of the same time; a command reaches the robot at once, stamped with the
robot's clock as the simulated robot stamps it. The node writes its trial log as on the robot, and
the messages are kept for a rosbag2 recording (``write_bag``).

What this leaves out, by construction: the scheduling of real processes (updates late by a few
ms, a command a step late); the ROS tests run the two nodes over ROS for that.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from .convert import quaternion_from_yaw
from .drive_loop import DriveConfig, DriveLoop
from .loop import ControlLoop
from .params import Config
from .robot_model import RobotModel


class Run:
    """The node's loop (``loop``: the controller's ``ControlLoop`` for a ``params.Config``, the
    identification drive's ``DriveLoop`` for a ``drive_loop.DriveConfig``) and the robot model
    (``robot``) in one process on one simulated clock (``now_ns``), and what they leave: the
    odometry the robot published (``odom``: ns, x, y, yaw, v, omega), the commands the node
    published (``cmd``: ns, u1, u2), the node's log lines (``lines``: level, text) and states. ``advance(seconds, until)`` runs them on; between calls a caller
    gives goals (``loop.on_goal``) as a person at RViz would."""

    def __init__(self, config: Config | DriveConfig, robot, x0, *, rate_hz: float = 200.0, plant: str = "kinematic",
                 node_start: float = 0.0, frame: str = "odom") -> None:
        self.odom: list[tuple[int, float, float, float, float, float]] = []
        self.cmd: list[tuple[int, float, float]] = []
        self.lines: list[tuple[str, str]] = []
        self.states: list[str] = []
        self.frame = frame
        self.now_ns = 0
        self.robot = RobotModel(robot, x0, rate_hz, plant)
        if isinstance(config, DriveConfig):
            self.loop = DriveLoop(config, publish=self._publish, logger=_Lines(self.lines), wall_s=lambda: self.now_ns * 1e-9)
        else:
            self.loop = ControlLoop(config, publish=self._publish, logger=_Lines(self.lines),
                                    on_state=self.states.append, wall_ns=lambda: self.now_ns)  # fmt: skip
        self._period_ns = round(1e9 / config.rate_hz)
        self._next_update = round(node_start * 1e9) + self._period_ns

    def _publish(self, u1: float, u2: float, now_ns: int) -> None:
        self.cmd.append((now_ns, float(u1), float(u2)))
        self.robot.command((u1, u2), self.robot.sim_ns)

    def _updates(self, t_ns: int, inclusive: bool) -> None:
        while self._next_update < t_ns or (inclusive and self._next_update == t_ns):
            self.now_ns = self._next_update
            self.loop.step("timer", self._next_update)
            self._next_update += self._period_ns

    def advance(self, seconds: float, until: Callable[[Run], bool] | None = None, poses: bool = True) -> bool:
        """Run ``seconds`` of simulated time on, or until ``until(self)`` holds after a robot step
        (then True); with ``poses`` false the robot's poses do not reach the node (a lost motion
        capture)."""
        end_ns = self.robot.sim_ns + round(seconds * 1e9)
        while self.robot.sim_ns < end_ns:
            self.robot.tick(self.robot.sim_ns)
            now = self.robot.sim_ns
            self._updates(now, inclusive=False)
            x, y, yaw = (float(v) for v in self.robot.x)
            self.odom.append((now, x, y, yaw, *self.robot.u_applied))
            self.now_ns = now
            if poses:
                qx, qy, qz, qw = quaternion_from_yaw(yaw)
                self.loop.on_pose(x, y, qx, qy, qz, qw, self.frame, now, now)
            self._updates(now, inclusive=True)
            if until is not None and until(self):
                return True
        return False

    def finish(self, ended: str = "the run's time is up") -> Run:
        """End as the node ends: zero published, the run's trial log closed with ``ended``."""
        self.loop.publish(0.0, 0.0, self.robot.sim_ns)
        self.loop.finish(ended)
        return self

    def text(self) -> str:
        """The log lines, one per line, as the node's console shows them (without stamps)."""
        return "\n".join(f"[{level.upper()}] {text}" for level, text in self.lines)


class _Lines:
    """The loop's logger: keeps each line with its level."""

    def __init__(self, lines: list) -> None:
        self._lines = lines

    def info(self, message: str) -> None:
        self._lines.append(("info", message))

    def warning(self, message: str) -> None:
        self._lines.append(("warning", message))

    def error(self, message: str) -> None:
        self._lines.append(("error", message))


def drive(config: Config, robot, x0, seconds: float, **options) -> Run:
    """Run the node's loop under ``config`` (``params.resolve``) on the robot profile ``robot``
    from pose ``x0`` for ``seconds`` simulated seconds and end it as the node ends. ``options``
    of ``Run``: the robot stepped at ``rate_hz`` on ``plant``; the node's timer fires at
    ``node_start`` + k / its rate_hz (k >= 1: the phase of its updates against the robot's motor
    loop); the poses reach it as odometry in ``frame``."""
    run = Run(config, robot, x0, **options)
    run.advance(seconds)
    return run.finish()


def write_bag(run: Run, folder: str | Path, *, odom_topic: str = "/odom", cmd_topic: str = "/cmd_vel",
              stamped: bool = True, frame: str = "odom", child_frame: str = "base_footprint",
              since_ns: int = 0) -> Path:
    """The run's odometry and commands (``run.odom``, ``run.cmd``: a ``Run``'s, or lists of the same
    rows) as a rosbag2 (MCAP) in ``folder``, each message recorded at
    its stamp, as a recorder beside the two nodes would write them (``since_ns``: a recorder that
    subscribed to the odometry then); the path of its .mcap file. ``rosbags`` writes it (pure
    Python)."""
    import numpy as np
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    T = store.types
    V3, Twist = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Twist"]

    def header(ns: int, frame_id: str):
        sec, nanosec = divmod(ns, 1_000_000_000)
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id)

    def twist(v: float, omega: float):
        return Twist(linear=V3(x=v, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=omega))

    odom_type = "nav_msgs/msg/Odometry"
    cmd_type = "geometry_msgs/msg/TwistStamped" if stamped else "geometry_msgs/msg/Twist"
    zeros = np.zeros(36)
    folder = Path(folder)
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        odom_conn = writer.add_connection(odom_topic, odom_type, typestore=store)
        cmd_conn = writer.add_connection(cmd_topic, cmd_type, typestore=store)
        for ns, x, y, yaw, v, omega in run.odom:
            if ns < since_ns:
                continue
            qx, qy, qz, qw = quaternion_from_yaw(yaw)
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
            )
            msg = T[odom_type](
                header=header(ns, frame),
                child_frame_id=child_frame,
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=zeros),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist(v, omega), covariance=zeros),
            )
            writer.write(odom_conn, ns, store.serialize_cdr(msg, odom_type))
        for ns, u1, u2 in run.cmd:
            msg = T[cmd_type](header=header(ns, ""), twist=twist(u1, u2)) if stamped else twist(u1, u2)
            writer.write(cmd_conn, ns, store.serialize_cdr(msg, cmd_type))
    (path,) = folder.glob("*.mcap")
    return path

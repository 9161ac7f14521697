"""``lyapopt-tb3``: the controller node. The loop (``loop.ControlLoop``: poses to goal-frame states,
goals, the shared control law ``law.make_update`` of docs/math.md section 2, the safety holds and
the trial log) in an rclpy node: poses from ``pose_topic``, goals from ``goal_topic`` (RViz's "2D
Goal Pose" publishes on /goal_pose), velocity commands on ``cmd_topic``, the node's state
(``STATES``) on ``state_topic``, transient local.

What the node adds to the loop (docs/robot.md: the TurtleBot3 has no cmd_vel timeout, so the
controller must stop it): zero while the poses' topic or (under ``use_sim_time``) /clock has more
than one publisher (counted once a wall second; one line when it begins and when it ends), on
SIGINT and SIGTERM, and on any exception in the loop. Time is the node's clock only, so
``use_sim_time`` works. A V file without gains is refused unless the preset is named.
"""

from __future__ import annotations

import sys
import time

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import InvalidTopicNameException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from std_msgs.msg import String

from . import _ros
from .loop import STATES as STATES
from .loop import ControlLoop
from .params import PARAMETERS, Config, ParameterError, resolve

NAME = "lyapopt-tb3"
PUBLISHER_CHECK_S = 1.0  # wall seconds between counts of the publishers of the poses and of /clock
# the state to late subscribers too (the last one, once)
STATE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def law_text(ctrl, gains) -> str:
    """The law and its gains for the node's first log line."""
    if ctrl.law.oscillates:
        return f"{ctrl.mode.value}, gamma={gains.gamma:g} k1={gains.k1:g} k2={gains.k2:g} omega={gains.omega:g}"
    return f"the {ctrl.law.name} law, " + " ".join(f"{k}={float(v):g}" for k, v in gains._asdict().items())


def stop_text(rule) -> str:
    """The stop rule in a few words, for the start-up line (docs/math.md section 2, "Stopping")."""
    if rule.immediate:
        return "stop rule immediate (the published one)"
    return f"stop rule braking at {rule.deceleration:g} m/s^2"


class ControllerNode(Node):
    def __init__(self, context) -> None:
        _ros.make_node(self, "lyapopt_tb3", context)
        self.config: Config = resolve(_ros.declare(self, PARAMETERS))  # a V file without gains needs a preset named
        c = self.config
        ctrl, gains = c.law.controller, c.law.params.gains
        self._cmd = _ros.VelocityMessage(c.stamped)
        self.publisher = _topic("cmd_topic", self.create_publisher, self._cmd.type, c.cmd_topic, _ros.CMD_QOS)
        self._state_pub = _topic("state_topic", self.create_publisher, String, c.state_topic, STATE_QOS)
        self.loop = ControlLoop(
            c, publish=self.publish, logger=self.get_logger(), on_state=lambda name: self._state_pub.publish(String(data=name))
        )
        kind = Odometry if c.pose_source == "odom" else PoseStamped
        # the EventsExecutor (Jazzy) cannot pass message info: then the arrival time is the callback's
        callback = self._on_pose if c.executor == "single" else (lambda msg: self._on_pose(msg, {}))
        _topic("pose_topic", self.create_subscription, kind, c.pose_topic, callback, qos_profile_sensor_data)
        if c.goal_topic:
            _topic("goal_topic", self.create_subscription, PoseStamped, c.goal_topic, self._on_goal, _ros.RELIABLE)
        self.create_timer(1.0 / c.rate_hz, self._on_timer)
        # the publishers are counted on the wall clock: a second /clock may stop the simulated one
        self._watched = (self.resolve_topic_name(c.pose_topic),) + (("/clock",) if self._sim_time() else ())
        self._crowded: set[str] = set()  # the watched topics with several publishers
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(PUBLISHER_CHECK_S, self._check_publishers, clock=steady)
        goals = f"goals on {self.resolve_topic_name(c.goal_topic)}" if c.goal_topic else "no goal topic"
        first = f"goal {list(c.goal)}" if c.drive_at_start else "waiting for a goal"
        self.get_logger().info(
            f"{c.source}: {law_text(ctrl, gains)}, limits {ctrl.profile.name} robot, box {ctrl.profile.max_linear:g} m/s "
            f"{ctrl.profile.max_angular:g} rad/s, {c.rate_hz:g} Hz; {stop_text(ctrl.stop)}; pose from {c.pose_topic} ({c.pose_source}); "
            f"{self._cmd.type.__name__} on {c.cmd_topic}; {first}, {goals}, state on "
            f"{self.resolve_topic_name(c.state_topic)}; logs in {c.log_dir}"
        )

    # --- messages -------------------------------------------------------------------------
    def _on_pose(self, msg, info) -> None:
        pose = msg.pose.pose if self.config.pose_source == "odom" else msg.pose
        p, q = pose.position, pose.orientation
        now = self.get_clock().now().nanoseconds
        rx = info.get("received_timestamp") or time.time_ns()
        self.loop.on_pose(p.x, p.y, q.x, q.y, q.z, q.w, msg.header.frame_id, now, rx)

    def _on_goal(self, msg: PoseStamped) -> None:
        p, q = msg.pose.position, msg.pose.orientation
        self.loop.on_goal(p.x, p.y, q.x, q.y, q.z, q.w, msg.header.frame_id)

    def _on_timer(self) -> None:
        self.loop.step("timer", self.get_clock().now().nanoseconds)

    def _sim_time(self) -> bool:
        return bool(self.get_parameter("use_sim_time").value)

    def _check_publishers(self) -> None:
        """Once a second (wall clock): a watched topic (the poses, /clock under use_sim_time) with more
        than one publisher is a conflict, two robots' poses or two clocks interleaved. The node says so
        in one line when it begins and when it ends, and the loop holds zero meanwhile
        (docs/deploy.md, "Safety")."""
        crowded = {}
        for topic in self._watched:
            found = self.get_publishers_info_by_topic(topic)
            if len(found) > 1:
                names = ", ".join(sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in found))
                crowded[topic] = f"{len(found)} publishers of {topic} ({names})"
        if set(crowded) - self._crowded:  # a topic newly crowded: one line, all of them
            self.get_logger().warning(
                f"{'; '.join(crowded.values())}: stopping the robot (zero) until one publisher is left"
            )
        elif self._crowded and not crowded:
            self.get_logger().info(f"one publisher of {' and '.join(self._watched)} again: resuming")
        self._crowded, self.loop.conflict = set(crowded), "; ".join(crowded.values())

    def publish(self, u1: float, u2: float, now_ns: int | None = None) -> None:
        now_ns = self.get_clock().now().nanoseconds if now_ns is None else now_ns
        self.publisher.publish(self._cmd.fill(u1, u2, now_ns))

    # --- the end ----------------------------------------------------------------------------
    def stop(self, ended: str) -> None:
        """Publish zero, wait (briefly) until the robot has it, then write the logs."""
        self.publish(0.0, 0.0)
        self.publisher.wait_for_all_acked(Duration(seconds=0.5))
        self.loop.finish(ended)


def _topic(param: str, create, kind, topic: str, *args):
    """``create(kind, topic, ...)``; a topic name that ROS refuses is a ParameterError naming it."""
    try:
        return create(kind, topic, *args)
    except InvalidTopicNameException as exc:
        reason = str(exc).splitlines()[0].removeprefix("Invalid topic name: ").rstrip(":")
        raise ParameterError(f"parameter '{param}' must be a valid topic name, got {topic!r}: {reason}") from None


def run(args: list[str]) -> int:
    """The node's life: 0 after SIGINT or SIGTERM, 1 after an exception, 2 for a bad parameter."""
    return _ros.run_node(
        NAME,
        PARAMETERS,
        args,
        ControllerNode,
        lambda node, ended: node.stop(ended),
        doing="the control loop",
        executor=lambda node: node.config.executor,
    )


def main(argv: list[str] | None = None) -> int:
    import lyapopt
    from lyapopt._config import use_compile_cache

    lyapopt.configure()
    use_compile_cache()  # the update compiles once per machine, not at every start
    return _ros.console_main(NAME, PARAMETERS, run, argv)


if __name__ == "__main__":
    sys.exit(main())

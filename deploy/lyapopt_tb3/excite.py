"""``lyapopt-tb3-excite``: the identification drive on the robot (docs/identify.md, "The
identification drive"): the loop ``drive_loop.DriveLoop`` (the command sequence of
``controllers.field.excitation``, its safety stops and the trial CSV that ``lyapopt identify``
reads) in an rclpy node: poses from ``pose_topic``, commands on ``cmd_topic``. Zero also on SIGINT
or SIGTERM and on any exception in the loop. Exit status 0 when the drive ran to its end (or was
interrupted), 1 when it stopped for safety or by an error, 2 for a bad parameter.
"""

from __future__ import annotations

import sys

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from . import _ros
from .drive_loop import NAME as NAME
from .drive_loop import PARAMETERS as PARAMETERS
from .drive_loop import DriveLoop, resolve


class ExciteNode(Node):
    def __init__(self, context) -> None:
        super().__init__("lyapopt_tb3_excite", context=context)
        config = resolve(_ros.declare(self, PARAMETERS))
        self.p, self.plan = p, plan = config.values, config.plan
        self._cmd = _ros.VelocityMessage(p["stamped"])
        self.publisher = self.create_publisher(self._cmd.type, p["cmd_topic"], _ros.CMD_QOS)
        self.loop = DriveLoop(config, publish=self.publish, logger=self.get_logger())
        kind = Odometry if p["pose_source"] == "odom" else PoseStamped
        self.create_subscription(kind, p["pose_topic"], self._on_pose, qos_profile_sensor_data)
        self.create_timer(1.0 / p["rate_hz"], self._on_timer)
        self.get_logger().info(
            f"identification drive: {len(plan.segments)} segments, {plan.duration:.1f} s open loop, "
            f"radius {p['radius']:g} m (segments reach {max(plan.excursion) + plan.tolerance:.3f} m at most), "
            f"box {p['max_linear']:g} m/s {p['max_angular']:g} rad/s; pose from {p['pose_topic']} ({p['pose_source']}); "
            f"{self._cmd.type.__name__} on {p['cmd_topic']} at {p['rate_hz']:g} Hz; logs in {p['log_dir']}"
        )

    def _on_pose(self, msg) -> None:
        pose = msg.pose.pose if self.p["pose_source"] == "odom" else msg.pose
        q, pos = pose.orientation, pose.position
        self.loop.on_pose(pos.x, pos.y, q.x, q.y, q.z, q.w, msg.header.frame_id, self.get_clock().now().nanoseconds)

    def _on_timer(self) -> None:
        self.loop.step("timer", self.get_clock().now().nanoseconds)

    def publish(self, u1: float, u2: float, now_ns: int | None = None) -> None:
        now_ns = self.get_clock().now().nanoseconds if now_ns is None else now_ns
        self.publisher.publish(self._cmd.fill(u1, u2, now_ns))

    def stop(self, ended: str) -> None:
        """At exit: zero, wait (briefly) until the robot has it, then close and summarise."""
        now = self.get_clock().now().nanoseconds
        if not self.loop.finished:
            self.loop.end(ended, now)
        self.publish(0.0, 0.0)
        self.publisher.wait_for_all_acked(Duration(seconds=0.5))
        self.loop.finish(ended, now)


def _outcome(node: ExciteNode) -> int:
    """1 where the drive ended on a safety stop (a stale pose, the radius left), after saying so."""
    if node.loop.safety:
        print(f"{NAME}: stopped: {node.loop.finished}", file=sys.stderr)
        return 1
    return 0


def run(args: list[str]) -> int:
    """The drive's life: 0 when done or after SIGINT or SIGTERM, 1 after a safety stop or an
    exception, 2 for a bad parameter."""
    return _ros.run_node(
        NAME,
        PARAMETERS,
        args,
        ExciteNode,
        lambda node, ended: node.stop(ended),
        doing="the drive",
        until=lambda node: bool(node.loop.finished),
        outcome=_outcome,
    )


def main(argv: list[str] | None = None) -> int:
    import lyapopt
    from lyapopt._config import use_compile_cache

    lyapopt.configure()
    use_compile_cache()  # the update compiles once per machine, not at every start
    return _ros.console_main(NAME, PARAMETERS, run, argv)


if __name__ == "__main__":
    sys.exit(main())

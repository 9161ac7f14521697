"""``lyapopt-tb3``: the controller node. Converts pose messages to goal-frame states, calls the
shared control law (``law.make_update``, docs/math.md section 2) and publishes saturated velocity
commands; logs every update (``trial``).

Safety (docs/robot.md: the TurtleBot3 has no cmd_vel timeout, so the controller must stop it):
zero while no pose has arrived, when the last valid pose is older than ``pose_timeout`` (resumes
when poses return), once the goal tolerance is reached (for good), on SIGINT and SIGTERM, and on
any exception in the loop. Poses with NaN or inf are rejected. Time is the node's clock only, so
``use_sim_time`` works.
"""

from __future__ import annotations

import math
import os
import sys
import time
import traceback

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from controllers import trial
from lyapopt.jsonsafe import json_safe

from . import _ros
from .convert import goal_state, valid_pose, yaw_from_quaternion
from .params import PARAMETERS, Config, ParameterError, resolve

NAME = "lyapopt-tb3"


class ControllerNode(Node):
    def __init__(self, context) -> None:
        _ros.make_node(self, "lyapopt_tb3", context)
        self.config: Config = resolve(_ros.declare(self, PARAMETERS))
        c = self.config
        ctrl, gains = c.law.controller, c.law.params.gains
        _check_log_dir(c.log_dir)
        from .law import LawState, make_update, resumed

        self._update = make_update(c.law)
        self._resumed = lambda state, x: resumed(c.law, state, x, self._update)
        self._state = LawState()
        self._cmd = _ros.VelocityMessage(c.stamped)
        self.publisher = self.create_publisher(self._cmd.type, c.cmd_topic, _ros.CMD_QOS)
        kind = Odometry if c.pose_source == "odom" else PoseStamped
        # the EventsExecutor (Jazzy) cannot pass message info: then the arrival time is the callback's
        callback = self._on_pose if c.executor == "single" else (lambda msg: self._on_pose(msg, {}))
        self.create_subscription(kind, c.pose_topic, callback, qos_profile_sensor_data)
        self.create_timer(1.0 / c.rate_hz, self._on_timer)
        self._timeout_ns = int(c.pose_timeout * 1e9)
        self.pose: tuple[float, float, float] | None = None
        self._pose_ns = 0  # node clock at the pose's arrival
        self._poses, self._poses_used = 0, 0  # poses received, and received by the last update
        self._pose_rx_ns = 0  # wall clock (rmw) at the pose's arrival, for latency only
        self._t0_ns: int | None = None
        self._last_ns = -1
        self._stale = False
        self._acc = trial.Accumulator()
        self._log: trial.TrialLog | None = None
        self._summary_path = ""
        self._start: dict | None = None
        self.counts = {"timer": 0, "pose": 0, "stale": 0, "stale_events": 0, "rejected_poses": 0}
        self.get_logger().info(
            f"{c.source}: {ctrl.mode.value}, gamma={gains.gamma:g} k1={gains.k1:g} "
            f"k2={gains.k2:g} omega={gains.omega:g}, limits {ctrl.profile.name} robot, box {ctrl.profile.max_linear:g} m/s "
            f"{ctrl.profile.max_angular:g} rad/s, {c.rate_hz:g} Hz; pose from {c.pose_topic} ({c.pose_source}); "
            f"{self._cmd.type.__name__} on {c.cmd_topic}; logs in {c.log_dir}"
        )

    # --- messages -------------------------------------------------------------------------
    def _on_pose(self, msg, info) -> None:
        pose = msg.pose.pose if self.config.pose_source == "odom" else msg.pose
        p, q = pose.position, pose.orientation
        if not valid_pose(p.x, p.y, q.x, q.y, q.z, q.w):
            self.counts["rejected_poses"] += 1
            if self.counts["rejected_poses"] in (1, 10, 100, 1000):
                self.get_logger().warning(
                    f"rejected a pose with NaN, inf or a zero quaternion ({self.counts['rejected_poses']} so far)"
                )
            return
        yaw = yaw_from_quaternion(q.x, q.y, q.z, q.w)
        self.pose = goal_state(p.x, p.y, yaw, self.config.goal, self.config.marker_offset)
        self._pose_ns = self.get_clock().now().nanoseconds
        self._poses += 1
        self._pose_rx_ns = info.get("received_timestamp") or time.time_ns()
        if self.config.update_on_pose:
            self.step("pose")

    def _on_timer(self) -> None:
        self.step("timer")

    def publish(self, u1: float, u2: float, now_ns: int | None = None) -> None:
        now_ns = self.get_clock().now().nanoseconds if now_ns is None else now_ns
        self.publisher.publish(self._cmd.fill(u1, u2, now_ns))

    # --- the loop -------------------------------------------------------------------------
    def step(self, source: str) -> None:
        """One update: zero unless a fresh pose is there, else the control law."""
        try:
            self._step(source)
        except BaseException:
            self.publish(0.0, 0.0)
            raise

    def _step(self, source: str) -> None:
        now = self.get_clock().now().nanoseconds
        if self.pose is None or now < self._last_ns:
            self.publish(0.0, 0.0, now)
            return
        if now == self._last_ns and self.config.law.controller.estimator_gain is not None:
            return  # no time has passed (simulated time): the estimator moves one period per update
        self._last_ns = now
        stale = now - self._pose_ns > self._timeout_ns
        if self._t0_ns is None:
            if stale:
                self.publish(0.0, 0.0, now)
                return
            self._begin(now)
        t = (now - self._t0_ns) * 1e-9
        if stale:
            self._on_stale(now, t, source)
            return
        if self._stale:
            self._stale = False
            self._state = self._resumed(self._state, self.pose)
            self.get_logger().info(f"poses are back at t = {t:.3f} s: resuming")
        was_done = self._state.done
        fresh, self._poses_used = self._poses != self._poses_used, self._poses
        self._state, up = self._update(self._state, self.pose, t, fresh)
        self.publish(up.u[0], up.u[1], now)
        age_ms = (time.time_ns() - self._pose_rx_ns) * 1e-6
        status = "reached" if self._state.done else "run"
        self.counts[source] += 1
        self._log.row(t, now * 1e-9, source, status, self.pose, up.a, up.u_raw, up.u, up.V, age_ms)
        law = self.config.law.controller
        inside = trial.within(self.pose, law.tol_position, law.tol_heading)
        self._acc = trial.accumulate(self._acc, t, up.u_raw, up.u, status, up.u_applied, inside)
        if up.reached and not was_done:
            x = up.x_law  # what the rule saw
            rest = (
                "holding zero"
                if law.stop.immediate
                else "its predicted resting pose is inside the tolerance less the stop margins: braking to rest"
            )
            self.get_logger().info(
                f"stopping at t = {t:.3f} s (|x1,x2| = {math.hypot(x[0], x[1]):.4f} m, "
                f"|x3| = {abs(math.remainder(x[2], 2 * math.pi)):.4f} rad as the law sees it now); {rest}"
            )
            self.write_summary("reached")

    def _begin(self, now: int) -> None:
        self._t0_ns = now
        csv_path, self._summary_path = trial.new_paths(self.config.log_dir)
        self._log = trial.TrialLog(csv_path, self.config.to_json())
        self._start = {"stamp": now * 1e-9, "x": list(self.pose)}
        self.get_logger().info(
            f"trial started at x = {[round(v, 4) for v in self.pose]}; logging to {csv_path}"
        )

    def _on_stale(self, now: int, t: float, source: str) -> None:
        self.publish(0.0, 0.0, now)
        if not self._stale:
            self._stale = True
            self.counts["stale_events"] += 1
            age = (now - self._pose_ns) * 1e-9
            self.get_logger().warning(
                f"no valid pose for {age:.3f} s (pose_timeout {self.config.pose_timeout:g} s) at t = {t:.3f} s: "
                f"stopping until poses return"
            )
        self.counts["stale"] += 1
        zero = (0.0, 0.0)
        self._log.row(
            t, now * 1e-9, source, "stale", self.pose, self._state.a, zero, zero, math.nan, math.nan
        )
        self._acc = trial.accumulate(self._acc, t, zero, zero, "stale")

    # --- the end ----------------------------------------------------------------------------
    def write_summary(self, ended: str) -> str | None:
        """The JSON summary beside the CSV (rewritten at the goal and at the end)."""
        if self._log is None:
            return None
        t_end = (self._last_ns - self._t0_ns) * 1e-9
        metrics = trial.summarize(self._acc, t_end, self.pose)
        doc = {
            "schema": trial.SCHEMA,
            "csv": os.path.basename(self._log.path),
            "ended": ended,
            "start": self._start,
            "duration": t_end,
            "updates": dict(self.counts),
            "metrics": json_safe(metrics),
            "config": self.config.to_json(),
        }
        trial.write_summary(self._summary_path, doc)
        return self._summary_path

    def stop(self, ended: str) -> None:
        """Publish zero, wait (briefly) until the robot has it, then write the logs."""
        self.publish(0.0, 0.0)
        self.publisher.wait_for_all_acked(Duration(seconds=0.5))
        if self._log is None:
            self.get_logger().info(f"stopped ({ended}) before a trial started")
            return
        try:
            self._log.close()
        except OSError as exc:  # a full disk must not stop the shutdown: the summary may still fit
            self.get_logger().error(f"could not finish {self._log.path}: {exc}")
        try:
            path = self.write_summary(ended)
            self.get_logger().info(f"stopped ({ended}); wrote {path}")
        except OSError as exc:
            self.get_logger().error(f"could not write the trial summary: {exc}")


def _check_log_dir(path: str) -> None:
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"parameter 'log_dir': cannot create {path!r}: {exc.strerror}") from None
    if not os.access(path, os.W_OK):
        raise ParameterError(f"parameter 'log_dir': {path!r} is not writable")


def run(args: list[str]) -> int:
    """The node's life: 0 after SIGINT or SIGTERM, 1 after an exception, 2 for a bad parameter."""
    import rclpy

    try:
        context, stop = _ros.init(args, PARAMETERS)
    except ParameterError as exc:
        print(f"{NAME}: error: {exc}", file=sys.stderr)
        return 2
    node, code, ended = None, 0, "SIGINT"
    try:
        node = ControllerNode(context)
        _ros.spin(node, stop, node.config.executor)
        ended = stop.name() if stop else "context shut down"
    except ParameterError as exc:
        print(f"{NAME}: error: {exc}", file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        pass  # only before our handlers are installed
    except Exception as exc:
        ended, code = f"error: {type(exc).__name__}: {exc}", 1
        print(f"{NAME}: error in the control loop, stopping the robot: {exc}", file=sys.stderr)
        traceback.print_exc()
    finally:
        if node is not None:
            try:
                node.stop(ended)
            finally:
                node.destroy_node()
        rclpy.try_shutdown(context=context)
    return code


def main(argv: list[str] | None = None) -> int:
    import lyapopt

    lyapopt.configure()
    return _ros.console_main(NAME, PARAMETERS, run, argv)


if __name__ == "__main__":
    sys.exit(main())

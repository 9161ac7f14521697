"""``lyapopt-tb3``: the controller node. Converts pose messages to goal-frame states, calls the
shared control law (``law.make_update``, docs/math.md section 2) and publishes saturated velocity
commands; logs every update (``trial``).

Goals: ``goal`` at start (unless ``drive_at_start`` is false), then each PoseStamped on
``goal_topic`` (RViz's "2D Goal Pose" publishes on /goal_pose) in the frame of the poses; a goal in
another frame, or before any pose, is refused in one log line. Each goal is a run: its own trial
CSV and JSON summary; a new goal ends the run before it (``preempted`` if that had not reached its
goal). The node's state (``STATES``) goes to ``state_topic`` on change, transient local.

Safety (docs/robot.md: the TurtleBot3 has no cmd_vel timeout, so the controller must stop it):
zero while no pose has arrived or there is no goal, when the last valid pose is older than
``pose_timeout`` (resumes when poses return), once the goal tolerance is reached (until the next
goal), while the poses' topic or (under ``use_sim_time``) /clock has more than one publisher
(counted once a wall second; one line when it begins and when it ends), on SIGINT and SIGTERM, and
on any exception in the loop. Poses with NaN or inf are rejected. Time is the node's clock only,
so ``use_sim_time`` works. A V file without gains is refused unless the preset is named.
"""

from __future__ import annotations

import dataclasses
import math
import os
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

from controllers.field import trial
from lyapopt.jsonsafe import json_safe

from . import _ros
from .convert import goal_state, valid_pose, yaw_from_quaternion
from .params import PARAMETERS, Config, ParameterError, check_log_dir, resolve

NAME = "lyapopt-tb3"
# idle: no goal, or no pose yet; driving: a run towards its goal; reached: the goal reached, zero
# held (after the stop rule's braking) until the next goal; stale: the pose is older than pose_timeout;
# conflict: more than one publisher of the poses or of /clock, zero until one is left
STATES = ("idle", "driving", "reached", "stale", "conflict")
PUBLISHER_CHECK_S = 1.0  # wall seconds between counts of the publishers of the poses and of /clock
# the state to late subscribers too (the last one, once)
STATE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _law_text(ctrl, gains) -> str:
    """The law and its gains for the node's first log line."""
    if ctrl.law.oscillates:
        return f"{ctrl.mode.value}, gamma={gains.gamma:g} k1={gains.k1:g} k2={gains.k2:g} omega={gains.omega:g}"
    return f"the {ctrl.law.name} law, " + " ".join(f"{k}={float(v):g}" for k, v in gains._asdict().items())


class ControllerNode(Node):
    def __init__(self, context) -> None:
        _ros.make_node(self, "lyapopt_tb3", context)
        self.config: Config = resolve(_ros.declare(self, PARAMETERS))  # a V file without gains needs a preset named
        c = self.config
        ctrl, gains = c.law.controller, c.law.params.gains
        check_log_dir(c.log_dir)
        from .law import LawState, make_update, resumed

        self._update = make_update(c.law)
        self._resumed = lambda state, x: resumed(c.law, state, x, self._update)
        self._initial = LawState()
        self._state = self._initial
        self._cmd = _ros.VelocityMessage(c.stamped)
        self.publisher = _topic("cmd_topic", self.create_publisher, self._cmd.type, c.cmd_topic, _ros.CMD_QOS)
        self._state_pub = _topic("state_topic", self.create_publisher, String, c.state_topic, STATE_QOS)
        self.state_name = ""
        self._set_state("idle")
        kind = Odometry if c.pose_source == "odom" else PoseStamped
        # the EventsExecutor (Jazzy) cannot pass message info: then the arrival time is the callback's
        callback = self._on_pose if c.executor == "single" else (lambda msg: self._on_pose(msg, {}))
        _topic("pose_topic", self.create_subscription, kind, c.pose_topic, callback, qos_profile_sensor_data)
        if c.goal_topic:
            _topic("goal_topic", self.create_subscription, PoseStamped, c.goal_topic, self._on_goal, _ros.RELIABLE)
        self.create_timer(1.0 / c.rate_hz, self._on_timer)
        # the publishers are counted on the wall clock: a second /clock may stop the simulated one
        self._watched = (self.resolve_topic_name(c.pose_topic),) + (("/clock",) if self._sim_time() else ())
        self.conflict = ""  # one line naming each watched topic with several publishers; empty: none
        self._crowded: set[str] = set()  # those topics
        self._blocked = False  # the law was held at zero for a conflict: resumed at the next update
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(PUBLISHER_CHECK_S, self._check_publishers, clock=steady)
        self._timeout_ns = int(c.pose_timeout * 1e9)
        self.goal: tuple[float, float, float] | None = c.goal if c.drive_at_start else None
        self.runs = 0  # runs begun (one per goal driven to)
        self.refused_goals = 0
        self._raw: tuple[float, float, float] | None = None  # the last valid pose (x, y, yaw), its frame
        self._frame = ""
        self.pose: tuple[float, float, float] | None = None  # it in goal coordinates (None: no goal)
        self._pose_ns = 0  # node clock at the pose's arrival
        self._poses, self._poses_used = 0, 0  # poses received, and received by the last update
        self._pose_rx_ns = 0  # wall clock (rmw) at the pose's arrival, for latency only
        self._t0_ns: int | None = None
        self._last_ns = -1
        self._stale = False
        self._at_rest = False  # the braking ramp has reached zero since the stop
        self._acc = trial.Accumulator()
        self._log: trial.TrialLog | None = None
        self._summary_path = ""
        self._start: dict | None = None
        self.counts = _counts()
        goals = f"goals on {self.resolve_topic_name(c.goal_topic)}" if c.goal_topic else "no goal topic"
        first = f"goal {list(c.goal)}" if c.drive_at_start else "waiting for a goal"
        self.get_logger().info(
            f"{c.source}: {_law_text(ctrl, gains)}, limits {ctrl.profile.name} robot, box {ctrl.profile.max_linear:g} m/s "
            f"{ctrl.profile.max_angular:g} rad/s, {c.rate_hz:g} Hz; {_stop_text(ctrl.stop)}; pose from {c.pose_topic} ({c.pose_source}); "
            f"{self._cmd.type.__name__} on {c.cmd_topic}; {first}, {goals}, state on "
            f"{self.resolve_topic_name(c.state_topic)}; logs in {c.log_dir}"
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
        now = self.get_clock().now().nanoseconds
        if now == 0:  # use_sim_time before the first /clock: the pose's age could not be known
            return
        self._raw = (p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w))
        self._frame = msg.header.frame_id
        if self.goal is not None:
            self.pose = goal_state(*self._raw, self.goal, self.config.marker_offset)
        self._pose_ns = now
        self._poses += 1
        self._pose_rx_ns = info.get("received_timestamp") or time.time_ns()
        if self.config.update_on_pose:
            self.step("pose")

    def _on_goal(self, msg: PoseStamped) -> None:
        """A goal at run time: refused (one log line) unless finite and in the poses' frame."""
        p, q, frame = msg.pose.position, msg.pose.orientation, msg.header.frame_id
        where = f"the goal ({p.x:.4g}, {p.y:.4g}) in frame {frame!r}"
        if not valid_pose(p.x, p.y, q.x, q.y, q.z, q.w):
            return self._refuse(f"{where}: NaN, inf or a zero quaternion")
        if self._raw is None:
            return self._refuse(f"{where}: no pose has arrived yet, so the frame of the poses is not known")
        if frame != self._frame:
            return self._refuse(f"{where}: the poses are in frame {self._frame!r}; a goal must be in their frame")
        self.new_goal((p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w)))

    def _refuse(self, why: str) -> None:
        self.refused_goals += 1
        self.get_logger().warning(f"refused {why}")

    def new_goal(self, goal: tuple[float, float, float]) -> None:
        """Drive to ``goal`` (x, y, yaw in the pose frame): the run before it ends (``preempted``
        if it had not reached its goal, else ``next goal``), a new one begins at the next update
        with a fresh pose, from the law's initial state, as a start-up run does."""
        ended = None
        if self._log is not None:
            ended = "next goal" if self._state.done else "preempted"
            self._end_run(ended)
        self.goal = tuple(float(v) for v in goal)
        self._state, self._t0_ns, self._stale, self._at_rest = self._initial, None, False, False
        self._acc, self._log, self._start = trial.Accumulator(), None, None
        self.counts = _counts()
        self.pose = None if self._raw is None else goal_state(*self._raw, self.goal, self.config.marker_offset)
        before = f"; run {self.runs} {ended}" if ended else ""
        self.get_logger().info(f"new goal {[round(v, 4) for v in self.goal]}{before}")

    def _set_state(self, name: str) -> None:
        """Publish the node's state when it changes."""
        if name != self.state_name:
            self.state_name = name
            self._state_pub.publish(String(data=name))

    def _on_timer(self) -> None:
        self.step("timer")

    def _sim_time(self) -> bool:
        return bool(self.get_parameter("use_sim_time").value)

    def _check_publishers(self) -> None:
        """Once a second (wall clock): a watched topic (the poses, /clock under use_sim_time) with more
        than one publisher is a conflict, two robots' poses or two clocks interleaved. The node says so
        in one line when it begins and when it ends, and holds zero meanwhile (docs/deploy.md,
        "Safety")."""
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
        self._crowded, self.conflict = set(crowded), "; ".join(crowded.values())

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
        if self.conflict:
            self._on_conflict(now, source)
            return
        if self.pose is None or now < self._last_ns:  # no pose or no goal yet, or the clock went back
            self.publish(0.0, 0.0, now)
            if self.pose is None:
                stale = self._raw is not None and now - self._pose_ns > self._timeout_ns
                self._set_state("stale" if stale else "idle")
            return
        if now == self._last_ns and self.config.law.controller.estimator_gain is not None:
            return  # no time has passed (simulated time): the estimator moves one period per update
        self._last_ns = now
        stale = now - self._pose_ns > self._timeout_ns
        if self._t0_ns is None:
            if stale:
                self.publish(0.0, 0.0, now)
                self._set_state("stale")
                return
            self._begin(now)
        t = (now - self._t0_ns) * 1e-9
        if stale:
            self._on_stale(now, t, source)
            self._set_state("stale")
            return
        if self._stale:
            self._stale = False
            self._state = self._resumed(self._state, self.pose)
            self.get_logger().info(f"poses are back at t = {t:.3f} s: resuming")
        if self._blocked:
            self._blocked = False
            self._state = self._resumed(self._state, self.pose)
        was_done, was_final = self._state.done, self._state.final
        fresh, self._poses_used = self._poses != self._poses_used, self._poses
        self._state, up = self._update(self._state, self.pose, t, fresh)
        self.publish(up.u[0], up.u[1], now)
        age_ms = (time.time_ns() - self._pose_rx_ns) * 1e-6
        status = "reached" if self._state.done else "run"
        self.counts[source] += 1
        self._log.row(t, now * 1e-9, source, status, self.pose, up.a, up.u_raw, up.u, up.V, age_ms)
        self._set_state("reached" if self._state.done else "driving")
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
        self._after_stop(t, was_done, was_final, up.u, law)

    def _after_stop(self, t: float, was_done: bool, was_final: bool, u, law) -> None:
        """The log lines after a stop: the braking ramp's end; with the stop rule's settle time,
        the look again at rest, which ends stopped for good or drives again (docs/math.md section
        2, "Stopping"). "at rest at t = " is written once the robot is at rest for good."""
        look = law.stop.settle > 0
        if was_done and not self._state.done:
            self._at_rest = False
            x = self.pose
            self.get_logger().info(
                f"driving again at t = {t:.3f} s: at rest outside the tolerance (|x1,x2| = "
                f"{math.hypot(x[0], x[1]):.4f} m, |x3| = {abs(math.remainder(x[2], 2 * math.pi)):.4f} rad now)"
            )
            return
        if self._state.done and not self._at_rest and u[0] == 0.0 and u[1] == 0.0:
            self._at_rest = True
            if not look:
                self.get_logger().info(f"at rest at t = {t:.3f} s: the braking ramp has ended, holding zero")
                return
            self.get_logger().info(f"braking ended at t = {t:.3f} s: looking again at rest over {2 * law.stop.settle:g} s")
        if look and self._state.final and not was_final:
            self.get_logger().info(f"at rest at t = {t:.3f} s: the mean pose at rest is inside the tolerance, holding zero")

    def _begin(self, now: int) -> None:
        self._t0_ns = now
        self.runs += 1
        csv_path, self._summary_path = trial.new_paths(self.config.log_dir)
        self._run_config = dataclasses.replace(self.config, goal=self.goal).to_json()
        self._log = trial.TrialLog(csv_path, self._run_config)
        self._start = {"stamp": now * 1e-9, "x": list(self.pose), "pose": list(self._raw), "frame": self._frame}
        self.get_logger().info(
            f"trial started (run {self.runs}, goal {[round(v, 4) for v in self.goal]}) at "
            f"x = {[round(v, 4) for v in self.pose]}; logging to {csv_path}"
        )

    def _on_conflict(self, now: int, source: str) -> None:
        """Zero while a watched topic has several publishers; a run in progress logs the updates as
        stale (held at zero) and resumes from the pose as after stale poses."""
        self.publish(0.0, 0.0, now)
        self._set_state("conflict")
        if self._log is None or self._t0_ns is None or now < self._t0_ns:
            return
        self._blocked = True
        self.counts["conflict"] += 1
        t, zero = (now - self._t0_ns) * 1e-9, (0.0, 0.0)
        nan = math.nan
        self._log.row(t, now * 1e-9, source, "stale", self.pose, self._state.a, zero, zero, nan, nan)
        self._acc = trial.accumulate(self._acc, t, zero, zero, "stale")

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
            "run": self.runs,
            "goal": list(self.goal),
            "reached": bool(self._state.done),
            "start": self._start,
            "duration": t_end,
            "updates": dict(self.counts),
            "metrics": json_safe(metrics),
            "config": self._run_config,
        }
        trial.write_summary(self._summary_path, doc)
        return self._summary_path

    def stop(self, ended: str) -> None:
        """Publish zero, wait (briefly) until the robot has it, then write the logs."""
        self.publish(0.0, 0.0)
        self.publisher.wait_for_all_acked(Duration(seconds=0.5))
        if self._log is None:
            runs = f"after {self.runs} runs, none in progress" if self.runs else "before a trial started"
            self.get_logger().info(f"stopped ({ended}) {runs}")
            return
        path = self._end_run(ended)
        if path:
            self.get_logger().info(f"stopped ({ended}); wrote {path}")

    def _end_run(self, ended: str) -> str | None:
        """Close the run's CSV and write its summary; the path, None where it could not be written."""
        try:
            self._log.close()
        except OSError as exc:  # a full disk must not stop the shutdown: the summary may still fit
            self.get_logger().error(f"could not finish {self._log.path}: {exc}")
        try:
            return self.write_summary(ended)
        except OSError as exc:
            self.get_logger().error(f"could not write the trial summary: {exc}")
            return None


def _stop_text(rule) -> str:
    """The stop rule in a few words, for the start-up line (docs/math.md section 2, "Stopping")."""
    if rule.immediate:
        return "stop rule immediate (the published one)"
    return f"stop rule braking at {rule.deceleration:g} m/s^2"


def _counts() -> dict[str, int]:
    """Updates of a run by kind, and the poses rejected since the run before it."""
    return {"timer": 0, "pose": 0, "stale": 0, "stale_events": 0, "rejected_poses": 0, "conflict": 0}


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

"""``lyapopt-tb3-excite``: the identification drive on the robot (docs/identify.md, "The
identification drive"). Publishes the command sequence of ``controllers.field.excitation`` (in-place
turns and straight runs below and beyond the wheel limit, reversals, steps, small commands,
with a closed-loop return to the centre between segments) and logs a trial CSV that
``lyapopt identify`` reads: a row per published command (source timer) and per pose received
(source pose, stamped at its arrival on the node's clock), the pose relative to the centre.

The centre is the first pose received. Safety, as the controller node: zero while no pose has
arrived; and zero, then the end of the drive, when the last pose is older than
``pose_timeout``, when the robot is farther than ``radius`` from the centre, on SIGINT or
SIGTERM and on any exception in the loop. Exit status 0 when the drive ran to its end (or was
interrupted), 1 when it stopped for safety or by an error, 2 for a bad parameter.
"""

from __future__ import annotations

import math
import os
import sys
import time

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from controllers.field import excitation, trial
from controllers.profiles import BURGER_MAX_ANGULAR, BURGER_MAX_LINEAR, BURGER_SEPARATION
from lyapopt.errors import InputError
from lyapopt.validate import number_in

from . import _ros
from .convert import goal_state, valid_pose, yaw_from_quaternion
from .params import PARAMETERS as NODE_PARAMETERS
from .params import Param, ParameterError, check_log_dir, default_stamped

NAME = "lyapopt-tb3-excite"
_NAN3 = (math.nan, math.nan, math.nan)
_NODE = {p.name: p for p in NODE_PARAMETERS}  # lyapopt-tb3's parameters, for those the drive shares

PARAMETERS: tuple[Param, ...] = (
    Param(
        "radius",
        "double",
        0.5,
        "m: the drive keeps within this distance of where it starts (each segment by construction, "
        "docs/identify.md); a robot found beyond it gets zero and the drive ends",
        "(0, 100]",
    ),
    Param(
        "duration",
        "double",
        40.0,
        "s of open-loop segments, whole cycles of the sequence stretched or shrunk to fill it (the "
        "returns to the centre between segments add a few seconds)",
        f"[{excitation.MIN_TIME_SCALE * excitation.nominal_duration():.1f}, 3600]",
    ),
    Param(
        "tolerance",
        "double",
        0.05,
        "m: each segment starts within this distance of the centre (the robot returns closed loop first)",
        "(0, radius)",
    ),
    Param("max_linear", "double", BURGER_MAX_LINEAR, "the largest |u_1| of the drive, m/s (the robot's box)", "(0, 10]"),
    Param("max_angular", "double", BURGER_MAX_ANGULAR, "the largest |u_2| of the drive, rad/s (the robot's box)", "(0, 50]"),
    Param("rate_hz", "double", 50.0, "command rate, Hz", "[1, 1000]"),
    Param(
        "pose_source",
        "string",
        "odom",
        "odom: nav_msgs/Odometry; pose: geometry_msgs/PoseStamped (motion capture)",
        "odom or pose",
    ),
    *(_NODE[name] for name in ("pose_topic", "cmd_topic", "stamped")),  # as lyapopt-tb3 declares them
    Param("pose_timeout", "double", 0.2, "a pose older than this stops the robot and ends the drive, s", "(0, 10]"),
    Param("log_dir", "string", "lyapopt_excite", "folder for the drive's trial CSV and JSON summary (not the controller's lyapopt_trials)", "a writable folder"),
)


def resolve(values: dict) -> tuple[dict, excitation.Plan]:
    """The parameters validated, and the drive's plan; ParameterError names the first bad one."""
    v = dict(values)
    for name, lo, hi in (
        ("radius", 0.0, 100.0),
        ("max_linear", 0.0, 10.0),
        ("max_angular", 0.0, 50.0),
        ("pose_timeout", 0.0, 10.0),
    ):
        v[name] = number_in(v[name], f"parameter '{name}'", lo, hi, open_lo=True, error=ParameterError)
    v["rate_hz"] = number_in(v["rate_hz"], "parameter 'rate_hz'", 1.0, 1000.0, unit="Hz", error=ParameterError)
    if v["pose_source"] not in ("odom", "pose"):
        raise ParameterError(f"parameter 'pose_source' must be odom or pose, got {v['pose_source']!r}")
    if not v["pose_topic"]:
        v["pose_topic"] = "/odom" if v["pose_source"] == "odom" else "/pose"
    if not v["cmd_topic"]:
        raise ParameterError("parameter 'cmd_topic' must be a topic name, got ''")
    if v["stamped"] is None:
        v["stamped"] = default_stamped(os.environ.get("ROS_DISTRO"))
    try:
        plan = excitation.plan(
            v["radius"], v["duration"], v["max_linear"], v["max_angular"], v["tolerance"], BURGER_SEPARATION
        )
    except InputError as exc:  # "<name> must be ...": the parameter of that name
        name, rest = str(exc).split(" ", 1)
        raise ParameterError(f"parameter '{name}' {rest}") from None
    return v, plan


class ExciteNode(Node):
    def __init__(self, context) -> None:
        super().__init__("lyapopt_tb3_excite", context=context)
        self.p, self.plan = resolve(_ros.declare(self, PARAMETERS))
        p = self.p
        check_log_dir(p["log_dir"])
        self._cmd = _ros.VelocityMessage(p["stamped"])
        self.publisher = self.create_publisher(self._cmd.type, p["cmd_topic"], _ros.CMD_QOS)
        kind = Odometry if p["pose_source"] == "odom" else PoseStamped
        self.create_subscription(kind, p["pose_topic"], self._on_pose, qos_profile_sensor_data)
        self.create_timer(1.0 / p["rate_hz"], self._on_timer)
        self._timeout_ns = int(p["pose_timeout"] * 1e9)
        self.pose: tuple[float, float, float] | None = None  # world frame
        self._pose_ns = 0
        self._pose_rx = 0.0  # wall clock of the arrival, for pose_age_ms
        self.centre: tuple[float, float, float] | None = None
        self._t0_ns = 0
        self._state = excitation.DriveState()
        self._u = (0.0, 0.0)
        self._log: trial.TrialLog | None = None
        self._csv = self._summary = ""
        self.finished = ""  # why the drive ended; empty while it runs
        self.safety = False
        self.max_distance = 0.0
        self.phases: list[dict] = []
        self.counts = {"timer": 0, "pose": 0, "rejected_poses": 0}
        self.get_logger().info(
            f"identification drive: {len(self.plan.segments)} segments, {self.plan.duration:.1f} s open loop, "
            f"radius {p['radius']:g} m (segments reach {max(self.plan.excursion) + self.plan.tolerance:.3f} m at most), "
            f"box {p['max_linear']:g} m/s {p['max_angular']:g} rad/s; pose from {p['pose_topic']} ({p['pose_source']}); "
            f"{self._cmd.type.__name__} on {p['cmd_topic']} at {p['rate_hz']:g} Hz; logs in {p['log_dir']}"
        )

    # --- messages -------------------------------------------------------------------------
    def _on_pose(self, msg) -> None:
        pose = msg.pose.pose if self.p["pose_source"] == "odom" else msg.pose
        q, pos = pose.orientation, pose.position
        if not valid_pose(pos.x, pos.y, q.x, q.y, q.z, q.w):
            self.counts["rejected_poses"] += 1
            return
        self.pose = (pos.x, pos.y, yaw_from_quaternion(q.x, q.y, q.z, q.w))
        self._pose_ns = self.get_clock().now().nanoseconds
        self._pose_rx = time.monotonic()
        if self._log is not None and not self.finished:
            self.counts["pose"] += 1
            self._row("pose", self._pose_ns, "run")

    def _on_timer(self) -> None:
        try:
            self._step()
        except BaseException:
            self.publish(0.0, 0.0)
            raise

    def publish(self, u1: float, u2: float, now_ns: int | None = None) -> None:
        now_ns = self.get_clock().now().nanoseconds if now_ns is None else now_ns
        self.publisher.publish(self._cmd.fill(u1, u2, now_ns))

    # --- the drive ------------------------------------------------------------------------
    def _relative(self) -> tuple[float, float, float]:
        return goal_state(*self.pose, self.centre)

    def _row(self, source: str, now_ns: int, status: str) -> None:
        x = self._relative()
        self.max_distance = max(self.max_distance, math.hypot(x[0], x[1]))
        age = (time.monotonic() - self._pose_rx) * 1e3
        self._log.row((now_ns - self._t0_ns) * 1e-9, now_ns * 1e-9, source, status, x, _NAN3, self._u, self._u, math.nan, age)

    def _step(self) -> None:
        if self.finished:
            self.publish(0.0, 0.0)
            return
        now = self.get_clock().now().nanoseconds
        if self.pose is None:
            self.publish(0.0, 0.0, now)
            return
        if self.centre is None:
            self._begin(now)
        t = (now - self._t0_ns) * 1e-9
        age = (now - self._pose_ns) * 1e-9
        if now - self._pose_ns > self._timeout_ns:
            self.end(f"the pose is {age:.3f} s old (pose_timeout {self.p['pose_timeout']:g} s) at t = {t:.3f} s", safety=True)
            return
        x = self._relative()
        dist = math.hypot(x[0], x[1])
        if dist > self.p["radius"]:
            self.end(f"the robot is {dist:.3f} m from the centre (radius {self.p['radius']:g} m) at t = {t:.3f} s", safety=True)
            return
        before = self._state
        self._state, u = excitation.command(self.plan, self._state, t, x)
        if (self._state.segment, self._state.phase) != (before.segment, before.phase) or not self.phases:
            seg = self._state.segment
            name = self.plan.segments[seg].name if seg < len(self.plan.segments) else ""
            self.phases.append({"t": t, "segment": seg, "name": name, "phase": self._state.phase})
        if self._state.phase == "done":
            ok = self._state.ended == "done"
            self.end("the drive is done" if ok else self._state.ended, safety=not ok)
            return
        self._u = (float(u[0]), float(u[1]))
        self.publish(*self._u, now)
        self.counts["timer"] += 1
        self._row("timer", now, "run")

    def _begin(self, now: int) -> None:
        self.centre = self.pose
        self._t0_ns = now
        self._csv, self._summary = trial.new_paths(self.p["log_dir"])
        self._log = trial.TrialLog(self._csv, self.config_json())
        self.get_logger().info(f"drive started at {[round(v, 4) for v in self.centre]}; logging to {self._csv}")

    def config_json(self) -> dict:
        return {
            "kind": "excitation",
            "node": NAME,
            **{k: v for k, v in self.p.items()},
            "centre": list(self.centre) if self.centre else None,
            "segments": [s.name for s in self.plan.segments],
        }

    def end(self, why: str, safety: bool = False) -> None:
        """Zero, a last row, the logs; the drive is over."""
        now = self.get_clock().now().nanoseconds
        self._u = (0.0, 0.0)
        self.publish(0.0, 0.0, now)
        if self._log is not None and not self.finished:
            self._row("timer", now, "stale" if safety else "reached")
        self.finished, self.safety = why, safety
        (self.get_logger().warning if safety else self.get_logger().info)(f"stopping: {why}")

    def stop(self, ended: str) -> None:
        """At exit: zero, wait (briefly) until the robot has it, then close and summarise."""
        if not self.finished:
            self.end(ended)
        self.publish(0.0, 0.0)
        self.publisher.wait_for_all_acked(Duration(seconds=0.5))
        if self._log is None:
            self.get_logger().info(f"stopped ({self.finished}) before a pose arrived")
            return
        try:
            self._log.close()
        except OSError as exc:
            self.get_logger().error(f"could not finish {self._csv}: {exc}")
        doc = {
            "schema": trial.SCHEMA,
            "kind": "excitation",
            "csv": os.path.basename(self._csv),
            "ended": self.finished,
            "safety_stop": self.safety,
            "start": {"stamp": self._t0_ns * 1e-9, "x": list(self.centre)},
            "duration": (self.get_clock().now().nanoseconds - self._t0_ns) * 1e-9,
            "max_distance_m": self.max_distance,
            "updates": dict(self.counts),
            "phases": self.phases,
            "plan": self.plan.to_json(),
            "config": self.config_json(),
        }
        try:
            trial.write_summary(self._summary, doc)
            self.get_logger().info(f"wrote {self._csv} and {self._summary}")
        except OSError as exc:
            self.get_logger().error(f"could not write the summary: {exc}")


def _outcome(node: ExciteNode) -> int:
    """1 where the drive ended on a safety stop (a stale pose, the radius left), after saying so."""
    if node.safety:
        print(f"{NAME}: stopped: {node.finished}", file=sys.stderr)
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
        until=lambda node: bool(node.finished),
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

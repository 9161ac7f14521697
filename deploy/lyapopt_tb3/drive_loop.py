"""The identification drive's loop without ROS (docs/identify.md, "The identification drive"):
the command sequence of ``controllers.field.excitation`` from the poses, the safety stops, and the
trial CSV that ``lyapopt identify`` reads: a row per published command (source timer) and per pose
received (source pose, stamped at its arrival on the node's clock), the pose relative to the
centre. ``lyapopt_tb3.excite`` wraps it in an rclpy node; ``lyapopt_tb3.inprocess`` steps it
against the robot model. Every call takes the node clock's time.

The centre is the first pose received. Safety: zero while no pose has arrived; and zero, then the
end of the drive, when the last pose is older than ``pose_timeout``, when the robot is farther
than ``radius`` from the centre, and on any exception in ``step``.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass

from controllers.field import excitation, trial
from controllers.profiles import BURGER_MAX_ANGULAR, BURGER_MAX_LINEAR, BURGER_SEPARATION
from lyapopt.errors import InputError
from lyapopt.validate import number_in

from .convert import goal_state, valid_pose, yaw_from_quaternion
from .loop import Logger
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
    *(_NODE[name] for name in ("pose_source", "pose_topic", "cmd_topic", "stamped")),  # as lyapopt-tb3 declares them
    Param("pose_timeout", "double", 0.2, "a pose older than this stops the robot and ends the drive, s", "(0, 10]"),
    Param("log_dir", "string", "lyapopt_excite", "folder for the drive's trial CSV and JSON summary (not the controller's lyapopt_trials)", "a writable folder"),
)


@dataclass(frozen=True)
class DriveConfig:
    """The drive's parameters (validated, by name) and its plan."""

    values: dict
    plan: excitation.Plan

    @property
    def rate_hz(self) -> float:
        return self.values["rate_hz"]


def resolve(values: dict) -> DriveConfig:
    """The parameters validated (the declared defaults for those not given), and the drive's plan;
    ParameterError names the first bad one."""
    v = {p.name: p.default for p in PARAMETERS} | dict(values)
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
    return DriveConfig(v, plan)



class DriveLoop:
    """The drive's state and its trial log. ``publish(u1, u2, now_ns)`` sends a command,
    ``logger`` takes the log lines, ``wall_s()`` is the clock the pose's age in the log is
    measured on."""

    def __init__(
        self,
        config: DriveConfig,
        *,
        publish: Callable[[float, float, int], None],
        logger: Logger,
        wall_s: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config, self.p, self.plan = config, config.values, config.plan
        check_log_dir(self.p["log_dir"])
        self._publish, self.logger, self._wall_s = publish, logger, wall_s
        self._timeout_ns = int(self.p["pose_timeout"] * 1e9)
        self.pose: tuple[float, float, float] | None = None  # world frame
        self._pose_ns = 0
        self._pose_rx = 0.0  # wall clock of the arrival, for pose_age_ms
        self.centre: tuple[float, float, float] | None = None
        self._t0_ns = 0
        self._last_ns = 0
        self._state = excitation.DriveState()
        self._u = (0.0, 0.0)
        self._log: trial.TrialLog | None = None
        self._csv = self._summary = ""
        self.finished = ""  # why the drive ended; empty while it runs
        self.safety = False
        self.max_distance = 0.0
        self.phases: list[dict] = []
        self.counts = {"timer": 0, "pose": 0, "rejected_poses": 0}

    def publish(self, u1: float, u2: float, now_ns: int) -> None:
        self._last_ns = max(self._last_ns, now_ns)
        self._publish(u1, u2, now_ns)

    # --- inputs ---------------------------------------------------------------------------
    def on_pose(self, px, py, qx, qy, qz, qw, frame: str, now_ns: int, rx_ns: int | None = None) -> None:
        """A pose (position, orientation quaternion) that arrived at ``now_ns`` on the node clock;
        the frame is the poses' own (the drive is relative to its first pose)."""
        if not valid_pose(px, py, qx, qy, qz, qw):
            self.counts["rejected_poses"] += 1
            return
        self.pose = (px, py, yaw_from_quaternion(qx, qy, qz, qw))
        self._pose_ns = now_ns
        self._pose_rx = self._wall_s()
        if self._log is not None and not self.finished:
            self.counts["pose"] += 1
            self._row("pose", self._pose_ns, "run")

    # --- the drive ------------------------------------------------------------------------
    def _relative(self) -> tuple[float, float, float]:
        return goal_state(*self.pose, self.centre)

    def _row(self, source: str, now_ns: int, status: str) -> None:
        x = self._relative()
        self.max_distance = max(self.max_distance, math.hypot(x[0], x[1]))
        age = (self._wall_s() - self._pose_rx) * 1e3
        self._log.row((now_ns - self._t0_ns) * 1e-9, now_ns * 1e-9, source, status, x, _NAN3, self._u, self._u, math.nan, age)

    def step(self, source: str, now: int) -> None:
        """One timer tick at ``now``: the drive's command, or zero; zero before any exception goes on."""
        try:
            self._step(now)
        except BaseException:
            self.publish(0.0, 0.0, now)
            raise

    def _step(self, now: int) -> None:
        if self.finished or self.pose is None:
            self.publish(0.0, 0.0, now)
            return
        if self.centre is None:
            self._begin(now)
        t = (now - self._t0_ns) * 1e-9
        age = (now - self._pose_ns) * 1e-9
        if now - self._pose_ns > self._timeout_ns:
            self.end(f"the pose is {age:.3f} s old (pose_timeout {self.p['pose_timeout']:g} s) at t = {t:.3f} s", now, safety=True)
            return
        x = self._relative()
        dist = math.hypot(x[0], x[1])
        if dist > self.p["radius"]:
            self.end(f"the robot is {dist:.3f} m from the centre (radius {self.p['radius']:g} m) at t = {t:.3f} s", now, safety=True)
            return
        before = self._state
        self._state, u = excitation.command(self.plan, self._state, t, x)
        if (self._state.segment, self._state.phase) != (before.segment, before.phase) or not self.phases:
            seg = self._state.segment
            name = self.plan.segments[seg].name if seg < len(self.plan.segments) else ""
            self.phases.append({"t": t, "segment": seg, "name": name, "phase": self._state.phase})
        if self._state.phase == "done":
            ok = self._state.ended == "done"
            self.end("the drive is done" if ok else self._state.ended, now, safety=not ok)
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
        self.logger.info(f"drive started at {[round(v, 4) for v in self.centre]}; logging to {self._csv}")

    def config_json(self) -> dict:
        return {
            "kind": "excitation",
            "node": NAME,
            **{k: v for k, v in self.p.items()},
            "centre": list(self.centre) if self.centre else None,
            "segments": [s.name for s in self.plan.segments],
        }

    def end(self, why: str, now: int, safety: bool = False) -> None:
        """Zero, a last row, the logs; the drive is over."""
        self._u = (0.0, 0.0)
        self.publish(0.0, 0.0, now)
        if self._log is not None and not self.finished:
            self._row("timer", now, "stale" if safety else "reached")
        self.finished, self.safety = why, safety
        (self.logger.warning if safety else self.logger.info)(f"stopping: {why}")

    def finish(self, ended: str, now: int | None = None) -> None:
        """At exit (zero published by the caller): close the log and write the summary; ``now``
        (default: the latest update's time) ends the drive if it still runs."""
        now = self._last_ns if now is None else now
        if not self.finished:
            self.end(ended, now)
        if self._log is None:
            self.logger.info(f"stopped ({self.finished}) before a pose arrived")
            return
        try:
            self._log.close()
        except OSError as exc:
            self.logger.error(f"could not finish {self._csv}: {exc}")
        doc = {
            "schema": trial.SCHEMA,
            "kind": "excitation",
            "csv": os.path.basename(self._csv),
            "ended": self.finished,
            "safety_stop": self.safety,
            "start": {"stamp": self._t0_ns * 1e-9, "x": list(self.centre)},
            "duration": (now - self._t0_ns) * 1e-9,
            "max_distance_m": self.max_distance,
            "updates": dict(self.counts),
            "phases": self.phases,
            "plan": self.plan.to_json(),
            "config": self.config_json(),
        }
        try:
            trial.write_summary(self._summary, doc)
            self.logger.info(f"wrote {self._csv} and {self._summary}")
        except OSError as exc:
            self.logger.error(f"could not write the summary: {exc}")

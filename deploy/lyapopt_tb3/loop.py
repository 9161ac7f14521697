"""The controller node's loop without ROS (docs/deploy.md, "The node's loop"): poses to goal-frame
states, goals, the control law (``law.make_update``, docs/math.md section 2), the safety holds and
the trial log. ``lyapopt_tb3.node`` wraps it in an rclpy node; ``lyapopt_tb3.inprocess`` steps it
against the robot model on a simulated clock. Every call takes the node clock's time (``now_ns``):
the clock is the caller's, so the state machine runs under a test's clock as under ROS's.

Goals: ``config.goal`` at start (unless ``drive_at_start`` is false), then each goal given to ``on_goal``;
a goal in another frame than the poses, or before any pose, is refused in one log line.
Each goal is a run: its own trial CSV and JSON summary; a new goal ends the run before it
(``preempted`` if that had not reached its goal). The state (``STATES``) goes to ``on_state`` on
change.

Safety (docs/robot.md: the TurtleBot3 has no cmd_vel timeout, so the controller must stop it):
zero while no pose has arrived or there is no goal, when the last valid pose is older than
``pose_timeout`` (resumes when poses return), once the goal tolerance is reached (until the next
goal), while ``conflict`` is set (the node sets it while the poses or /clock have several
publishers), and on any exception in ``step``. Poses with NaN or inf are rejected.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from typing import Protocol

from controllers.field import trial
from lyapopt.jsonsafe import json_safe

from .convert import goal_state, valid_pose, yaw_from_quaternion
from .params import Config, check_log_dir

# idle: no goal, or no pose yet; driving: a run towards its goal; reached: the goal reached, zero
# held (after the stop rule's braking) until the next goal; stale: the pose is older than pose_timeout;
# conflict: more than one publisher of the poses or of /clock, zero until one is left
STATES = ("idle", "driving", "reached", "stale", "conflict")


class Logger(Protocol):
    """What the loop logs through: rclpy's node logger has these three."""

    def info(self, message: str) -> object: ...
    def warning(self, message: str) -> object: ...
    def error(self, message: str) -> object: ...


def _counts() -> dict[str, int]:
    """Updates of a run by kind, and the poses rejected since the run before it."""
    return {"timer": 0, "pose": 0, "stale": 0, "stale_events": 0, "rejected_poses": 0, "conflict": 0}


class ControlLoop:
    """The node's state machine and its trial logs. ``publish(u1, u2, now_ns)`` sends a command,
    ``on_state(name)`` the node's state when it changes, ``logger`` takes the log lines, and
    ``wall_ns()`` is the clock the pose's age in the trial log is measured on (the arrival times
    given to ``on_pose`` are on it)."""

    def __init__(
        self,
        config: Config,
        *,
        publish: Callable[[float, float, int], None],
        logger: Logger,
        on_state: Callable[[str], None] = lambda name: None,
        wall_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        from .law import LawState, make_update, resumed

        self.config = c = config
        check_log_dir(c.log_dir)
        self._publish, self.logger, self._on_state, self._wall_ns = publish, logger, on_state, wall_ns
        self._update = make_update(c.law)
        self._resumed = lambda state, x: resumed(c.law, state, x, self._update)
        self._initial = LawState()
        self._state = self._initial
        self.state_name = ""
        self._set_state("idle")
        self.conflict = ""  # why the law is held at zero (several publishers); empty: none
        self._blocked = False  # the law was held at zero for a conflict: resumed at the next update
        self._timeout_ns = int(c.pose_timeout * 1e9)
        self.goal: tuple[float, float, float] | None = c.goal if c.drive_at_start else None
        self.runs = 0  # runs begun (one per goal driven to)
        self.refused_goals = 0
        self._raw: tuple[float, float, float] | None = None  # the last valid pose (x, y, yaw), its frame
        self._frame = ""
        self.pose: tuple[float, float, float] | None = None  # it in goal coordinates (None: no goal)
        self._pose_ns = 0  # node clock at the pose's arrival
        self._poses, self._poses_used = 0, 0  # poses received, and received by the last update
        self._pose_rx_ns = 0  # wall clock at the pose's arrival, for latency only
        self._t0_ns: int | None = None
        self._last_ns = -1
        self._stale = False
        self._at_rest = False  # the braking ramp has reached zero since the stop
        self._acc = trial.Accumulator()
        self._log: trial.TrialLog | None = None
        self._summary_path = ""
        self._start: dict | None = None
        self._run_config: dict = {}
        self.counts = _counts()

    @property
    def reached(self) -> bool:
        """The run in progress has stopped at its goal."""
        return bool(self._state.done)

    @property
    def stopped_for_good(self) -> bool:
        """The run in progress has stopped and its stop rule will not drive again."""
        return bool(self._state.done and self._state.final)

    # --- inputs ---------------------------------------------------------------------------
    def on_pose(self, px, py, qx, qy, qz, qw, frame: str, now_ns: int, rx_ns: int | None = None) -> None:
        """A pose message (position, orientation quaternion, frame) that arrived at ``now_ns`` on the
        node clock and ``rx_ns`` on the wall clock (default: now); updates at once with
        ``update_on_pose``."""
        if not valid_pose(px, py, qx, qy, qz, qw):
            self.counts["rejected_poses"] += 1
            if self.counts["rejected_poses"] in (1, 10, 100, 1000):
                self.logger.warning(
                    f"rejected a pose with NaN, inf or a zero quaternion ({self.counts['rejected_poses']} so far)"
                )
            return
        if now_ns == 0:  # use_sim_time before the first /clock: the pose's age could not be known
            return
        self._raw = (px, py, yaw_from_quaternion(qx, qy, qz, qw))
        self._frame = frame
        if self.goal is not None:
            self.pose = goal_state(*self._raw, self.goal, self.config.marker_offset)
        self._pose_ns = now_ns
        self._poses += 1
        self._pose_rx_ns = rx_ns or self._wall_ns()
        if self.config.update_on_pose:
            self.step("pose", now_ns)

    def on_goal(self, px, py, qx, qy, qz, qw, frame: str) -> None:
        """A goal at run time: refused (one log line) unless finite and in the poses' frame."""
        where = f"the goal ({px:.4g}, {py:.4g}) in frame {frame!r}"
        if not valid_pose(px, py, qx, qy, qz, qw):
            return self._refuse(f"{where}: NaN, inf or a zero quaternion")
        if self._raw is None:
            return self._refuse(f"{where}: no pose has arrived yet, so the frame of the poses is not known")
        if frame != self._frame:
            return self._refuse(f"{where}: the poses are in frame {self._frame!r}; a goal must be in their frame")
        self.new_goal((px, py, yaw_from_quaternion(qx, qy, qz, qw)))

    def _refuse(self, why: str) -> None:
        self.refused_goals += 1
        self.logger.warning(f"refused {why}")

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
        self.logger.info(f"new goal {[round(v, 4) for v in self.goal]}{before}")

    def _set_state(self, name: str) -> None:
        if name != self.state_name:
            self.state_name = name
            self._on_state(name)

    def publish(self, u1: float, u2: float, now_ns: int) -> None:
        self._publish(u1, u2, now_ns)

    # --- the loop -------------------------------------------------------------------------
    def step(self, source: str, now_ns: int) -> None:
        """One update at ``now_ns`` (``source``: timer or pose): zero unless a fresh pose is there,
        else the control law; zero before any exception goes on."""
        try:
            self._step(source, now_ns)
        except BaseException:
            self.publish(0.0, 0.0, now_ns)
            raise

    def _step(self, source: str, now: int) -> None:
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
            self.logger.info(f"poses are back at t = {t:.3f} s: resuming")
        if self._blocked:
            self._blocked = False
            self._state = self._resumed(self._state, self.pose)
        was_done, was_final = self._state.done, self._state.final
        fresh, self._poses_used = self._poses != self._poses_used, self._poses
        self._state, up = self._update(self._state, self.pose, t, fresh)
        self.publish(up.u[0], up.u[1], now)
        age_ms = (self._wall_ns() - self._pose_rx_ns) * 1e-6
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
            self.logger.info(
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
            self.logger.info(
                f"driving again at t = {t:.3f} s: at rest outside the tolerance (|x1,x2| = "
                f"{math.hypot(x[0], x[1]):.4f} m, |x3| = {abs(math.remainder(x[2], 2 * math.pi)):.4f} rad now)"
            )
            return
        if self._state.done and not self._at_rest and u[0] == 0.0 and u[1] == 0.0:
            self._at_rest = True
            if not look:
                self.logger.info(f"at rest at t = {t:.3f} s: the braking ramp has ended, holding zero")
                return
            self.logger.info(f"braking ended at t = {t:.3f} s: looking again at rest over {2 * law.stop.settle:g} s")
        if look and self._state.final and not was_final:
            self.logger.info(f"at rest at t = {t:.3f} s: the mean pose at rest is inside the tolerance, holding zero")

    def _begin(self, now: int) -> None:
        self._t0_ns = now
        self.runs += 1
        csv_path, self._summary_path = trial.new_paths(self.config.log_dir)
        self._run_config = dataclasses.replace(self.config, goal=self.goal).to_json()
        self._log = trial.TrialLog(csv_path, self._run_config)
        self._start = {"stamp": now * 1e-9, "x": list(self.pose), "pose": list(self._raw), "frame": self._frame}
        self.logger.info(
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
            self.logger.warning(
                f"no valid pose for {age:.3f} s (pose_timeout {self.config.pose_timeout:g} s) at t = {t:.3f} s: "
                f"stopping until poses return"
            )
        self.counts["stale"] += 1
        zero = (0.0, 0.0)
        self._log.row(t, now * 1e-9, source, "stale", self.pose, self._state.a, zero, zero, math.nan, math.nan)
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

    def finish(self, ended: str) -> None:
        """Close the run in progress (its CSV and summary) and say so in one line; the caller has
        published zero."""
        if self._log is None:
            runs = f"after {self.runs} runs, none in progress" if self.runs else "before a trial started"
            self.logger.info(f"stopped ({ended}) {runs}")
            return
        path = self._end_run(ended)
        if path:
            self.logger.info(f"stopped ({ended}); wrote {path}")

    def _end_run(self, ended: str) -> str | None:
        """Close the run's CSV and write its summary; the path, None where it could not be written."""
        try:
            self._log.close()
        except OSError as exc:  # a full disk must not stop the shutdown: the summary may still fit
            self.logger.error(f"could not finish {self._log.path}: {exc}")
        try:
            return self.write_summary(ended)
        except OSError as exc:
            self.logger.error(f"could not write the trial summary: {exc}")
            return None

"""The identification drive (controllers.field.excitation, docs/identify.md): the plan keeps within its
radius by construction, run closed loop it returns to the centre between segments, bad
arguments are one clear error; the node lyapopt-tb3-excite stops for safety."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.field import excitation as ex
from controllers.field.identify import replay_recording
from controllers.profiles import BURGER, IDEAL
from lyapopt.errors import InputError


@pytest.mark.parametrize("radius,duration", [(0.3, 18.0), (0.5, 40.0), (1.0, 80.0)])
def test_each_segment_stays_within_the_radius_for_robots_of_the_envelope(radius, duration):
    """Checked apart from the plan's own computation: the segments replayed open loop back to
    back, 1.5 s of rest after each, through identify's replay (controllers.field.identify.
    replay_recording) on robots 25 % fast and 20 % slow to turn, with wheels instant or following
    at 0.3 m/s^2 and 0.2 s of latency; each segment's distance from where it starts."""
    p = ex.plan(radius, duration)
    assert p.duration == pytest.approx(duration)
    assert max(p.excursion) + p.tolerance <= radius
    assert {s.name for s in p.segments} == {"turns", "straight", "fast", "steps", "arc", "small"}
    rest = 1.5
    starts = np.cumsum([0.0] + [s.duration + rest for s in p.segments])
    t = np.arange(0.0, starts[-1], 0.02)
    k = np.searchsorted(starts, t, side="right") - 1
    u = np.array([p.segments[i].at(tk + 0.01 - starts[i]) for tk, i in zip(t, k)])
    tp = np.arange(0.0, starts[-1], 0.01)
    worst = 0.0
    for a in (None, 0.3):
        robot = IDEAL.replace(linear_scale=1.25, angular_scale=0.8, wheel_acceleration=a, command_latency=0.2)
        pose = replay_recording(robot, (t * 1e9).astype(np.int64), u, (tp * 1e9).astype(np.int64), (0.0, 0.0, 0.0))
        for i, s0 in enumerate(starts[:-1]):
            inside = (tp >= s0) & (tp < starts[i + 1])
            origin = pose[np.searchsorted(tp, s0), :2]
            worst = max(worst, float(np.max(np.hypot(*(pose[inside, :2] - origin).T))))
    assert 0.3 * radius < worst <= radius - p.tolerance


def test_the_drive_reaches_the_box_and_beyond_the_burgers_wheel_limit():
    p = ex.plan(0.5, 40.0)
    u = np.array([(h.u1, h.u2) for s in p.segments for h in s.holds])
    wheel = np.abs(u[:, 0]) + 0.08 * np.abs(u[:, 1])
    assert np.abs(u[:, 0]).max() == pytest.approx(0.22) and np.abs(u[:, 1]).max() == pytest.approx(2.84)
    assert wheel.max() > 1.3 * BURGER.wheel_speed_limit  # the arcs
    assert 0 < np.abs(u[:, 0])[u[:, 0] != 0].min() < BURGER.truncate * 2  # commands the driver truncates


def test_run_closed_loop_it_returns_to_the_centre_between_segments():
    """A robot 10 % fast and turning 10 % slow (a heading drift the returns must undo), driven by
    command() at 50 Hz from its own pose: every segment starts within the tolerance, the drive
    ends done, and it never leaves the radius."""
    p = ex.plan(0.4, 20.0)
    x = np.zeros(3)
    state, h, t = ex.DriveState(), 0.02, 0.0
    starts, far = [], 0.0
    while state.phase != "done" and t < 120.0:
        before = state
        state, u = ex.command(p, state, t, tuple(x))
        if state.phase == "segment" and (before.phase, before.segment) != ("segment", state.segment):
            starts.append(math.hypot(x[0], x[1]))
        v, w = 1.1 * u[0], 0.9 * u[1]
        x = x + h * np.array([v * math.cos(x[2] + 0.5 * w * h), v * math.sin(x[2] + 0.5 * w * h), w])
        far = max(far, math.hypot(x[0], x[1]))
        t += h
    assert state.ended == "done" and len(starts) == len(p.segments)
    assert max(starts) <= p.tolerance
    assert far <= p.radius
    assert p.duration < t < p.duration + 30.0


def test_homing_turns_toward_the_centre_then_drives():
    assert ex.homing((0.01, 0.0, 0.0), 0.05, 0.22, 2.84) == (0.0, 0.0)
    v, w = ex.homing((0.3, 0.0, 0.0), 0.05, 0.22, 2.84)  # facing away: turn in place first
    assert v == 0.0 and abs(w) == pytest.approx(1.42)
    v, w = ex.homing((0.3, 0.0, math.pi), 0.05, 0.22, 2.84)  # facing the centre: drive
    assert v == pytest.approx(0.11) and w == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"radius": 0.0}, "radius must be in (0, 100] m, got 0.0"),
        ({"radius": math.nan}, "radius must be in (0, 100] m, got nan"),
        ({"duration": 5.0}, "duration must be in [17.9"),
        ({"tolerance": 0.6}, "tolerance must be in (0, 0.5] m (below the radius), got 0.6"),
        ({"tolerance": 0.5}, "tolerance must be in (0, 0.5) m (below the radius), got 0.5"),
        ({"max_linear": -1.0}, "max_linear must be in (0, 10] m/s, got -1.0"),
        ({"radius": 0.08}, "radius must be at least 0.218 m for this drive (runs of 0.3 s at up to 0.22 m/s"),
    ],
)
def test_bad_arguments_are_one_clear_error(kwargs, message):
    with pytest.raises(InputError) as exc:
        ex.plan(**kwargs)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def _run_node(tmp_path, poses, extra=None, topic="/t19e"):
    """lyapopt-tb3-excite against a Driver that plays the robot (PoseStamped at 50 Hz, wall
    clock): ``poses(t)`` -> (x, y, yaw) or None (no pose) at t s after the first; returns the
    exit status, the node's output and the commands it published."""
    import time

    from ros_harness import EXCITE, Driver, Process

    params = {
        "pose_source": "pose", "pose_topic": f"{topic}/pose", "cmd_topic": f"{topic}/cmd_vel", "stamped": True,
        "log_dir": str(tmp_path), "duration": 20.0, "radius": 0.5, **(extra or {}),
    }  # fmt: skip
    with Driver(pose_topic=f"{topic}/pose", cmd_topic=f"{topic}/cmd_vel", clock=False, sim_time=False) as d:
        with Process(EXCITE, params) as node:
            end = time.monotonic() + 60.0
            # matched, and a command (the node sends zero until a pose comes) has arrived: the
            # command path is live before the clock starts
            while node.proc.poll() is None and not (d.wait_matched(0.1) and d.wait_commands(1, 0.1)):
                assert time.monotonic() < end, node.output()
            t0 = time.monotonic()
            while node.proc.poll() is None and time.monotonic() - t0 < 30.0:
                pose = poses(time.monotonic() - t0)
                if pose is not None:
                    d.pose(*pose)
                time.sleep(0.02)
            code = node.wait(10)
            time.sleep(0.2)
            return code, node.output(), d.received()


def _run_loop(log_dir, poses, caplog):
    """The drive's loop (lyapopt_tb3.drive_loop, what lyapopt-tb3-excite runs) on an injected clock:
    ``poses(t)`` -> (x, y, yaw) or None (no pose) at each 20 ms tick, the loop's timer at 50 Hz,
    until the drive ends (at most 30 s); returns the loop, its log lines and its commands."""
    import logging

    from lyapopt_tb3.drive_loop import DriveLoop, resolve

    config = resolve({"pose_source": "pose", "log_dir": str(log_dir), "duration": 20.0, "radius": 0.5})
    cmds: list[tuple[int, float, float]] = []
    clock = [0]
    loop = DriveLoop(config, publish=lambda u1, u2, ns: cmds.append((ns, u1, u2)),
                     logger=logging.getLogger("excite-test"), wall_s=lambda: clock[0] * 1e-9)  # fmt: skip
    with caplog.at_level(logging.INFO, logger="excite-test"):
        for k in range(1, 1501):
            clock[0] = now = k * 20_000_000
            pose = poses(now * 1e-9)
            if pose is not None:
                x, y, yaw = pose
                loop.on_pose(x, y, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2), "odom", now)
            loop.step("timer", now)
            if loop.finished:
                break
        loop.finish("interrupted")
    return loop, [r.getMessage() for r in caplog.records], cmds


def test_the_loop_publishes_zero_and_stops_when_the_robot_leaves_the_radius_or_the_pose_goes_stale(tmp_path, caplog):
    import json

    # the robot found 0.8 m away after 1 s
    loop, lines, cmds = _run_loop(tmp_path / "far", lambda t: (0.8, 0.0, 0.0) if t > 1.0 else (0.0, 0.0, 0.0), caplog)
    assert loop.safety and loop.finished.startswith("the robot is 0.800 m from the centre (radius 0.5 m) at t = 1.0")
    assert any(line.startswith("stopping: the robot is 0.800 m") for line in lines), lines
    assert any(abs(c[2]) > 0.1 for c in cmds) and cmds[-1][1:3] == (0.0, 0.0)
    (summary,) = (tmp_path / "far").glob("trial-*.json")
    doc = json.loads(summary.read_text())
    assert doc["safety_stop"] and doc["ended"].startswith("the robot is 0.800 m")
    # the poses stop after 1 s (the last at 0.98 s): the drive ends once the last is 0.2 s (pose_timeout) old
    caplog.clear()
    loop, lines, cmds = _run_loop(tmp_path / "stale", lambda t: (0.0, 0.0, 0.0) if t < 1.0 else None, caplog)
    assert loop.safety and loop.finished.startswith("the pose is 0.22") and "(pose_timeout 0.2 s)" in loop.finished, loop.finished
    assert cmds[-1][1:3] == (0.0, 0.0) and cmds[-1][0] == 1_200_000_000


@pytest.mark.ros
@pytest.mark.realtime
def test_the_node_ends_a_safety_stop_with_status_1(tmp_path):
    """The drive over ROS (lyapopt-tb3-excite against a Driver): the robot found 0.8 m away after
    1 s: zero, the one line, exit status 1."""
    pytest.importorskip("rclpy")
    import os

    from ros_harness import domain_id, isolate

    os.environ["ROS_DOMAIN_ID"] = str(domain_id())
    isolate()
    code, out, cmds = _run_node(tmp_path / "far", lambda t: (0.8, 0.0, 0.0) if t > 1.0 else (0.0, 0.0, 0.0), topic="/t19far")
    assert code == 1, out
    assert "lyapopt-tb3-excite: stopped: the robot is 0.800 m from the centre (radius 0.5 m)" in out
    assert any(abs(c[2]) > 0.1 for c in cmds) and cmds[-1][1:3] == (0.0, 0.0)


def test_the_parameter_table_in_docs_identify_is_generated_from_the_declarations():
    pytest.importorskip("rclpy")
    import os

    from lyapopt_tb3 import excite, paramdoc

    doc = os.path.join(os.path.dirname(__file__), "..", "docs", "identify.md")
    with open(doc) as fh:
        assert paramdoc.current_table(fh.read()) == paramdoc.parameter_table(excite.PARAMETERS), (
            "docs/identify.md's lyapopt-tb3-excite table is stale: regenerate it with "
            "paramdoc.replace_table(text, paramdoc.parameter_table(excite.PARAMETERS))"
        )


def test_compare_refuses_a_log_of_the_drive_in_one_line(tmp_path, capsys):
    from controllers.field.trial import TrialLog
    from lyapopt_cli import main

    path = str(tmp_path / "drive.csv")
    log = TrialLog(path, {"kind": "excitation", "pose_topic": "/odom", "cmd_topic": "/cmd_vel"})
    for k in range(5):
        log.row(0.02 * k, 0.02 * k, "timer", "run", (0.001 * k, 0.0, 0.0), (math.nan,) * 3, (0.1, 0.0), (0.1, 0.0), math.nan, 0.0)
    log.close()
    capsys.readouterr()
    assert main(["compare", path]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"lyapopt: error: {path}: a log of the identification drive (lyapopt-tb3-excite), not of the "
                   "controller: nothing to re-simulate; lyapopt identify reads it"]  # fmt: skip

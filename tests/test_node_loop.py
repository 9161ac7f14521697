"""The controller node's loop (``lyapopt_tb3.loop.ControlLoop``) on an injected clock, without ROS:
the goal state machine (refused goals, runs one per goal, preempted, reached), the stale and
conflict holds, and the trial logs, driven against the simulated robot's model in one process
(``lyapopt_tb3.inprocess``). The same loop over ROS, with one goal from the goal topic, is
tests/test_deploy_ros.py::test_the_node_drives_to_a_goal_sent_on_goal_pose."""

from __future__ import annotations

import glob
import json
import math
from pathlib import Path

import numpy as np
import pytest
from lyapopt_tb3.inprocess import Run
from lyapopt_tb3.params import resolve

from controllers.field import trial
from controllers.profiles import BURGER

SPEC = str(Path(__file__).resolve().parents[1] / "examples" / "tuned.json")
# the robot the shipped file is made for: burger with the field's 30 ms of command latency
FIELD = BURGER.replace(name="burger+latency", command_latency=0.03)
QUAT = (0.0, 0.0, 0.0, 1.0)


def _quaternion(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def _runs(log_dir: Path) -> list[dict]:
    runs = [json.loads(Path(p).read_text()) for p in glob.glob(str(log_dir / "trial-*.json"))]
    return sorted(runs, key=lambda r: r["run"])


def _reached(run: Run) -> bool:
    return run.loop.reached


def test_goals_are_refused_driven_to_in_turn_and_preempted(tmp_path):
    """RViz's way on the injected clock: the node starts idle (drive_at_start false); a goal
    before any pose and one in another frame than the poses' are refused in one line each and not
    driven to; goals A and B are each reached in turn; C is preempted by D while driving; D is
    reached. The states go idle, driving, reached, driving, reached, driving, driving, reached;
    the trial log has one run per goal, each with its goal, how it ended, its t_conv and how far
    from its goal it stopped; each run starts where the one before left the robot."""
    config = resolve({"spec": SPEC, "pose_source": "odom", "rate_hz": 250.0, "drive_at_start": False,
                      "log_dir": str(tmp_path)})  # fmt: skip
    run = Run(config, FIELD, (-0.5, -0.5, 0.0), rate_hz=500.0)
    goals = {"A": (0.0, 0.0, 0.0), "B": (0.5, -0.5, 0.0), "C": (0.0, -1.2, math.pi / 2), "D": (0.0, 0.0, 0.0)}
    run.loop.on_goal(0.3, 0.3, *QUAT, "odom")  # before any pose: the poses' frame is not known
    run.advance(1.0)
    run.loop.on_goal(0.3, 0.3, *QUAT, "map")
    run.advance(1.0)
    assert run.states == ["idle"] and not glob.glob(str(tmp_path / "trial-*")), run.states
    assert set(u for _, u1, u2 in run.cmd for u in (u1, u2)) == {0.0}  # zero while there is no goal
    refusals = [text for level, text in run.lines if text.startswith("refused")]
    assert len(refusals) == 2 and run.loop.refused_goals == 2, run.lines
    assert "no pose has arrived yet, so the frame of the poses is not known" in refusals[0]
    assert "in frame 'map': the poses are in frame 'odom'; a goal must be in their frame" in refusals[1]
    for name in ("A", "B"):
        x, y, yaw = goals[name]
        run.loop.on_goal(x, y, *_quaternion(yaw), "odom")
        assert run.advance(30.0, until=_reached), (name, run.text()[-3000:])
        run.advance(1.0)
    x, y, yaw = goals["C"]
    run.loop.on_goal(x, y, *_quaternion(yaw), "odom")
    run.advance(1.0)
    assert run.loop.state_name == "driving"
    run.loop.on_goal(*goals["D"][:2], *QUAT, "odom")
    assert run.advance(30.0, until=_reached), run.text()[-3000:]
    run.advance(1.0)
    run.finish("SIGINT")
    assert run.states == ["idle", "driving", "reached", "driving", "reached", "driving", "reached"], run.states
    news = [text for _, text in run.lines if text.startswith("new goal")]
    assert [n.split("; ", 1)[-1] if ";" in n else "" for n in news] == [
        "", "run 1 next goal", "run 2 next goal", "run 3 preempted"], news  # fmt: skip
    runs = _runs(tmp_path)
    assert [r["run"] for r in runs] == [1, 2, 3, 4], [r["csv"] for r in runs]
    assert [r["ended"] for r in runs] == ["next goal", "next goal", "preempted", "SIGINT"]
    assert [r["reached"] for r in runs] == [True, True, False, True]
    law = config.law.controller
    for r, name in zip(runs, "ABCD"):
        assert np.allclose(r["goal"], goals[name], atol=1e-12) and r["config"]["goal"] == r["goal"], (name, r["goal"])
        assert r["start"]["frame"] == "odom"
        m = r["metrics"]
        log = trial.read_trial(str(tmp_path / r["csv"]))
        assert log.config["goal"] == r["goal"] and len(log.columns["t"]) > 10
        if r["reached"]:
            assert 1.0 < m["t_conv"] < 15.0, (name, m)
            assert m["final_error"] <= law.tol_position and m["final_heading"] <= law.tol_heading, (name, m)
        else:
            assert m["t_conv"] is None and m["final_error"] > 0.1, (name, m)  # stopped short of C
    start_b = np.array(runs[1]["start"]["pose"])
    assert np.hypot(*(start_b[:2] - np.array(goals["A"][:2]))) <= law.tol_position + 0.005
    final = run.robot.x
    assert math.hypot(final[0] - goals["D"][0], final[1] - goals["D"][1]) <= law.tol_position + 1e-3, final
    assert run.cmd[-1][1:] == (0.0, 0.0)


def test_stale_poses_hold_zero_and_poses_bring_the_run_back(tmp_path):
    """P3 at 100 Hz: the poses stop reaching the node for 0.5 s (pose_timeout 0.2 s): zero from
    the first update with a pose older than the timeout, one warning, the updates logged stale;
    when poses return the run resumes (one line) and the summary counts one stale event."""
    config = resolve({"preset": "P3", "pose_source": "odom", "rate_hz": 100.0, "update_on_pose": False,
                      "pose_timeout": 0.2, "log_dir": str(tmp_path)})  # fmt: skip
    run = Run(config, BURGER, (-0.5, -0.5, 0.0))
    run.advance(2.0)
    t0, n = run.now_ns, len(run.cmd)
    run.advance(0.5, poses=False)
    cmds = run.cmd[n:]
    moving = [c for c in cmds if c[0] - t0 <= 200_000_000]
    held = [c for c in cmds if c[0] - t0 > 200_000_000]
    assert len(held) == 30 and all(c[1:] == (0.0, 0.0) for c in held) and any(c[1:] != (0.0, 0.0) for c in moving)
    assert run.loop.state_name == "stale"
    warnings = [text for level, text in run.lines if level == "warning"]
    assert len(warnings) == 1 and "no valid pose for 0.2" in warnings[0] and "(pose_timeout 0.2 s)" in warnings[0], warnings
    run.advance(1.0)
    assert run.loop.state_name == "driving" and any("poses are back at t = " in text for _, text in run.lines)
    assert any(c[1:] != (0.0, 0.0) for c in run.cmd[-50:])
    run.finish("SIGINT")
    (summary,) = _runs(tmp_path)
    assert summary["updates"]["stale_events"] == 1 and summary["updates"]["stale"] == 30, summary["updates"]
    rows = trial.read_trial(str(tmp_path / summary["csv"])).columns
    assert np.sum(rows["status"] == "stale") == 30


def test_a_conflict_holds_zero_and_the_run_resumes_when_it_ends(tmp_path):
    """While ``conflict`` is set (the node sets it while the poses or /clock have two publishers)
    every update publishes zero, the state is conflict and the run logs the updates as stale; the
    run resumes from the pose when it is cleared."""
    config = resolve({"preset": "P3", "pose_source": "odom", "rate_hz": 100.0, "update_on_pose": False,
                      "log_dir": str(tmp_path)})  # fmt: skip
    run = Run(config, BURGER, (-0.5, -0.5, 0.0))
    run.advance(1.0)
    run.loop.conflict = "2 publishers of /odom (/a, /b)"
    n = len(run.cmd)
    run.advance(0.5)
    assert run.loop.state_name == "conflict" and all(c[1:] == (0.0, 0.0) for c in run.cmd[n:])
    assert len(run.cmd) - n == 50
    run.loop.conflict = ""
    run.advance(0.5)
    assert run.loop.state_name == "driving" and any(c[1:] != (0.0, 0.0) for c in run.cmd[-50:])
    run.finish("SIGINT")
    (summary,) = _runs(tmp_path)
    assert summary["updates"]["conflict"] == 50, summary["updates"]


@pytest.mark.parametrize("pose", [(math.nan, 0.0, *QUAT), (0.0, math.inf, *QUAT), (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)])
def test_invalid_poses_are_counted_and_never_used(tmp_path, pose):
    """A pose with NaN, inf or a zero quaternion is rejected (a warning at the 1st, 10th, ...), the
    loop keeps the last valid one."""
    config = resolve({"preset": "P3", "rate_hz": 100.0, "update_on_pose": False, "log_dir": str(tmp_path)})
    run = Run(config, BURGER, (-0.5, -0.5, 0.0))
    run.advance(0.1)
    before = run.loop.pose
    for k in range(10):
        run.loop.on_pose(*pose, "odom", run.now_ns + k + 1)
    assert run.loop.pose == before and run.loop.counts["rejected_poses"] == 10
    assert [t for level, t in run.lines if level == "warning"] == [
        "rejected a pose with NaN, inf or a zero quaternion (1 so far)",
        "rejected a pose with NaN, inf or a zero quaternion (10 so far)",
    ]

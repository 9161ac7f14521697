"""lyapopt-tb3 over real ROS 2 (rclpy, rmw_fastrtps_cpp on loopback; docs/robot.md): the node and the
simulated Burger as real processes, or the node against ``Driver``, an in-process rclpy node that
plays the robot with its own /clock. Every test asserts numbers: convergence against
``controllers.simulate``, command parity with the simulator, zeros where the robot must stop."""

from __future__ import annotations

import dataclasses
import glob
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_harness import EXCITE, NODE, SIM, Driver, Operator, Process, domain_id, isolate, ros_args

from controllers.field import trial

pytestmark = pytest.mark.ros
# the tests that drive nodes over rclpy against the wall clock run with the cores to themselves
# (tests/conftest.py); those that only start a process and read what it says share them
realtime = pytest.mark.realtime

os.environ["ROS_DOMAIN_ID"] = str(domain_id())  # one domain per test run, before rclpy starts
isolate()

import jax.numpy as jnp  # noqa: E402

from controllers import BURGER, BURGER_INSTANT, IDEAL, get_preset  # noqa: E402
from controllers.presets import simulate_preset  # noqa: E402
from controllers.profiles import RobotProfile  # noqa: E402
from controllers.robot import applied, published  # noqa: E402
from controllers.simulator import block_for  # noqa: E402

BURGER_YAML = str(Path(__file__).resolve().parents[1] / "deploy" / "config" / "burger.yaml")
SECOND = 1_000_000_000


def _summary(log_dir: Path) -> dict | None:
    found = glob.glob(str(log_dir / "trial-*.json"))
    if not found:
        return None
    with open(found[0]) as fh:
        return json.load(fh)


def _wait_summary(log_dir: Path, ended: str, node: Process, timeout: float) -> dict | None:
    end = time.monotonic() + timeout
    while time.monotonic() < end and node.proc.poll() is None:
        try:
            doc = _summary(log_dir)
        except json.JSONDecodeError:
            doc = None
        if doc and doc["ended"] == ended:
            return doc
        time.sleep(0.2)
    return None


def _simulated(preset: str, mode: str, dt: float, horizon: float, robot: RobotProfile = IDEAL):
    block = 1 if horizon < 5 else block_for(dt)
    m, tr = simulate_preset(
        preset, mode=mode, dt_ctrl=dt, horizon=horizon, robot=robot, block=block, log=True
    )
    return m, [np.asarray(a)[0] for a in tr]


def _node_params(name: str, log_dir: Path, **extra) -> dict:
    return {
        "use_sim_time": True,
        "pose_source": "pose",
        "pose_topic": f"/{name}/pose",
        "cmd_topic": f"/{name}/cmd_vel",
        "log_dir": str(log_dir),
        **extra,
    }


@realtime
def test_closed_loop_over_ros_reaches_the_goal_like_the_simulator(tmp_path, wall_clock_done):
    """P3 in sampling mode at 100 Hz from the published start, the node following the simulated
    Burger's /clock at 4 x real time (Burger YAML, overridden for odometry), node and robot under
    the default burger profile (the robot runs the firmware path): it reaches the 3 cm / 0.05 rad
    tolerance at the simulator's time under burger for the same period, along the simulated path."""
    robot_params = {
        "robot": "burger",
        "clock_factor": 4.0,
        "rate_hz": 200.0,
        "odom_topic": "/t1/odom",
        "pose_topic": "/t1/pose",
        "cmd_topic": "/t1/cmd_vel",
    }
    params = _node_params(
        "t1",
        tmp_path,
        preset="P3",
        pose_source="odom",
        pose_topic="/t1/odom",
        rate_hz=100.0,
        update_on_pose=False,
    )
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    recorded = {"/t1/odom": (Odometry, reliable), "/t1/cmd_vel": (TwistStamped, reliable)}
    with Driver(pose_topic="/t1/unused", cmd_topic="/t1/other", clock=False, sim_time=True, raw_topics=recorded) as rec:
        # the node first (it waits for /clock), then the robot: the recording has the trial's start
        with Process(NODE, params, params_file=BURGER_YAML) as node:
            assert rec.wait_publisher("/t1/cmd_vel", 60), node.output()
            time.sleep(1.5)  # and the node's writer has matched the recorder (messages before are not kept)
            with Process(SIM, robot_params) as robot:
                reached = _wait_summary(tmp_path, "reached", node, timeout=120)
                rested = node.wait_for("at rest at t = ", timeout=30)  # the braking ramp's end, before SIGINT
                assert node.stop(signal.SIGINT) == 0, node.output()
                assert robot.stop(signal.SIGINT) == 0, robot.output()
                node_out, robot_out = node.output(), robot.output()
        mcap = rec.write_bag(tmp_path / "bag", {"/t1/odom": "nav_msgs/msg/Odometry", "/t1/cmd_vel": "geometry_msgs/msg/TwistStamped"})
    wall_clock_done()
    assert reached is not None and rested, node_out[-3000:]
    assert "stopping at t = " in node_out and "x real time" in robot_out
    ros = _summary(tmp_path)
    assert (
        ros["ended"] == "SIGINT"
        and ros["config"]["pose_source"] == "odom"
        and ros["config"]["controller"]["max_linear"] == 0.22
    )
    m = ros["metrics"]
    log = trial.read_trial(str(tmp_path / ros["csv"]))
    from controllers.field.comparison import deviation, resimulate

    # the simulator on the node's own controller (its V, gains, period and profile) from its start
    sim, path = resimulate(log.config, np.array(ros["start"]["x"]), 90.0, BURGER)
    t_sim = sim["t_conv"]
    assert 68.0 < t_sim < 72.0  # 69.8 s: burger's wheels follow at 1 m/s^2 (instant: 57 s)
    # the loop over ROS adds up to a step of command latency: in sampling mode (eps = 1 s) the
    # convergence slips by whole periods, by one, and on 2 loaded cores by two (2.005 s and 2.0 s
    # in 2 of 4 suite runs of issue 31's stop; 0 or 1 alone)
    assert abs(m["t_conv"] - t_sim) <= 2.5, (m, t_sim)
    assert m["final_error"] <= 0.03 and m["final_heading"] <= 0.05
    # the applied motion stays within the wheels; the wheel clamp acts on most updates (0.76 in the simulator)
    assert m["max_u1"] <= BURGER.wheel_limit + 1e-12 and m["max_u2"] <= 2 * BURGER.wheel_limit / 0.16 + 1e-12
    assert abs(m["saturated_fraction"] - sim["saturated_fraction"]) < 0.1
    # after the stop the braking ramp: the faster wheel never speeds up, and it ends at zero
    braking = log.columns["status"] == "reached"
    wheel = np.abs(log.columns["u1"][braking]) + 0.08 * np.abs(log.columns["u2"][braking])
    assert np.all(np.diff(wheel) <= 1e-12) and wheel[-1] == 0.0  # (how many zero rows follow depends on the load)
    c = log.columns
    real = type(path)(
        c["t"], np.stack([c["x1"], c["x2"], c["x3"]], 1), c["t"], np.stack([c["u1"], c["u2"]], 1)
    )
    csv_deviation = deviation(real, path)["max_m"]
    # 1.6 cm alone; with the other cores busy the loop slips a period as t_conv does (above): 2.0
    # and 2.6 cm beside a compiling test process, 3.2 cm in a suite run in two worker processes
    assert csv_deviation < 0.05
    # the recording of the two nodes over ROS (rclpy's own serialization), as compare reads a rosbag2
    from lyapopt_cli import main

    out = tmp_path / "compare.json"
    assert main(["compare", mcap, "--preset", "P3", "--rate-hz", "100.0", "--robot", "burger", "--format", "json", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["kind"] == "rosbag2" and doc["parameters"]["pose_topic"] == "/t1/odom" and doc["law_check"]["matches"]
    # the same run on the clock of both: the bag's trial starts at its first command
    t_bag, t_node = doc["start_stamp"] + doc["real"]["t_conv"], ros["start"]["stamp"] + m["t_conv"]
    assert t_bag == pytest.approx(t_node, abs=0.05), (t_bag, t_node, doc)
    # the path at 200 Hz from the bag's first command (not the node's first pose) parts from the
    # re-simulation by more than the node's own log does: 2.9 cm against 1.6 cm alone, 3.8 cm in
    # a suite run on a slowed machine, 2.6 and 2.8 cm beside a compiling test process
    assert doc["deviation"]["max_m"] < 0.05, (doc["deviation"], csv_deviation)


@realtime
@pytest.mark.parametrize(
    "mode, stamped, executor, sig",
    [("sampling", True, "single", signal.SIGINT), ("continuous", False, "events", signal.SIGTERM)],
)
def test_commands_over_ros_equal_the_simulator_then_zero_on_signal(tmp_path, mode, stamped, executor, sig):
    """The driver publishes /clock and the simulator's poses; the node's command for each (pose,
    time) equals the simulator's to 1e-12 under burger-instant (the firmware path, wheels at once;
    tests/test_controller.py holds the parity through the wheel dynamics): the published command is
    the simulator's, and through the firmware path it is the simulator's motion (TwistStamped and
    Twist, both executors). Then SIGINT or
    SIGTERM: the last command is zero and the node exits 0 (docs/robot.md, "Shutdown")."""
    dt = 0.02
    _, (t, x, u_raw, u, _) = _simulated("P1", mode, dt, 0.9, BURGER_INSTANT)
    name = f"t2{mode}"  # a topic per case: the last case's node may linger in discovery
    params = _node_params(
        name,
        tmp_path,
        preset="P1",
        mode=mode,
        stamped=stamped,
        executor=executor,
        rate_hz=1.0,
        pose_timeout=10.0,
        robot="burger-instant",
    )
    t0 = 10 * SECOND
    with (
        Driver(pose_topic=f"/{name}/pose", cmd_topic=f"/{name}/cmd_vel", stamped=stamped) as d,
        Process(NODE, params) as node,
    ):
        assert d.wait_matched(), node.output()
        n0 = len(d.received())
        d.clock(t0)
        # the clock's jump to t0 may fire the overdue timer once, with no pose yet (a zero): let it
        # arrive before the first pose, so that it cannot be taken for the first pose's command
        d.wait_commands(n0 + 1, timeout=1.5)
        time.sleep(0.3)
        start = len(d.received())
        got = []
        for k in range(len(t)):
            stamp = t0 + round(t[k] * SECOND)
            before = len(d.received())
            d.clock(stamp)
            time.sleep(0.02)  # the node takes the clock before the pose
            d.pose(*x[k])
            assert d.wait_commands(before + 1, timeout=5.0), node.output()
            # a clock message can also fire the timer (a zero while no pose has come yet): wait
            # until the commands settle, so that the last one is the answer to this pose
            settled = len(d.received())
            for _ in range(50):
                time.sleep(0.02)
                if len(d.received()) == settled:
                    break
                settled = len(d.received())
            got.append(d.received()[-1])
        moving = d.received()[-1]
        node.send(sig)
        assert node.wait() == 0, node.output()
        time.sleep(0.3)
        final = d.received()[-1]
        out = node.output()
    got = np.array(got)
    if stamped:
        assert np.all(got[:, 3] == t0 + np.round(t * SECOND)), (
            "header stamps are the node's (simulated) clock"
        )
    pub = np.asarray(published(jnp.asarray(u_raw.T), BURGER_INSTANT)).T
    assert np.max(np.abs(got[:, 1:3] - pub)) <= 1e-12
    assert np.max(np.abs(np.asarray(applied(jnp.asarray(got[:, 1:3].T), BURGER_INSTANT)).T - u)) <= 1e-12
    assert np.any(np.abs(u_raw[:, 1]) > 2.84), "saturation is exercised"
    assert np.any(np.abs(pub[:, 0]) + 0.08 * np.abs(pub[:, 1]) < np.abs(u_raw[:, 0]) + 0.08 * np.minimum(np.abs(u_raw[:, 1]), 2.84) - 1e-6), "the wheel clamp is exercised"
    assert len(d.received()) - start >= len(t)
    log = trial.read_trial(glob.glob(str(tmp_path / "trial-*.csv"))[0])
    c = log.columns
    assert np.max(np.abs(c["t"][: len(t)] - t)) <= 1e-12
    assert np.max(np.abs(np.stack([c["u1_raw"], c["u2_raw"]], 1)[: len(t)] - u_raw)) <= 1e-12
    assert moving[1:3] != (0.0, 0.0) and final[1:3] == (0.0, 0.0), (moving, final)
    assert f"stopped ({signal.Signals(sig).name})" in out and "Traceback" not in out


@realtime
def test_stale_pose_stops_the_robot_and_poses_bring_it_back(tmp_path):
    """Poses stop for 0.6 s while the clock runs: every command after pose_timeout (0.2 s) is zero,
    with a warning, and control resumes when poses return. A NaN pose is rejected, never used.
    The state topic says so: idle (no pose yet), driving, stale, driving."""
    params = _node_params("t3", tmp_path, preset="P1", rate_hz=100.0, pose_timeout=0.2, state_topic="/t3/state")
    x0 = get_preset("P1").x0
    t0, step = 20 * SECOND, SECOND // 100
    with (
        Driver(pose_topic="/t3/pose", cmd_topic="/t3/cmd_vel") as d,
        Operator(state_topic="/t3/state") as op,
        Process(NODE, params) as node,
    ):
        assert d.wait_matched(), node.output()
        d.clock(t0)
        # idle before the first pose, which the watcher must have (it may match after the node's first state)
        assert op.wait_state("idle", 30), (op.history(), node.output()[-2000:])
        # lockstep: each clock tick fires the timer once; waiting for its command keeps a loaded
        # machine (CI) from batching ticks, which would leave fewer commands than the test counts.
        # The first tick is t0 + step: t0 again may fire no timer (it fired at t0 already if the
        # node had the first /clock before its state came)
        for k in range(1, 210):
            before = len(d.received())
            d.clock(t0 + k * step)
            if k < 100 or k >= 160:
                d.pose(*x0)
            if k == 50:
                d.pose(math.nan, 0.0, 0.0)
            assert d.wait_commands(before + 1, timeout=5.0), node.output()
            time.sleep(0.004)
        time.sleep(0.2)
        op.wait_state("stale", 5.0)
        node.stop(signal.SIGINT)
        out = node.output()
        states = op.history()
    cmds = np.array([c for c in d.received() if c[3] > t0])
    stamp, u = cmds[:, 3], cmds[:, 1:3]
    last_pose, resume = t0 + 99 * step, t0 + 160 * step
    before = u[stamp <= last_pose + 0.2 * SECOND]
    stopped = u[(stamp > last_pose + 0.2 * SECOND + step) & (stamp < resume)]
    after = u[(stamp > resume) & (stamp < t0 + 209 * step)]
    assert np.all(np.any(before != 0, axis=1)), "moving until the pose is older than pose_timeout"
    assert len(stopped) >= 30 and np.all(stopped == 0.0)
    assert len(after) >= 30 and np.all(np.any(after != 0, axis=1))
    assert np.all(np.isfinite(u))
    assert "no valid pose for" in out and "poses are back" in out and "rejected a pose" in out
    summary = _summary(tmp_path)
    assert summary["updates"]["rejected_poses"] == 1 and summary["updates"]["stale_events"] == 1
    assert summary["updates"]["stale"] >= 30
    changes = [s for k, s in enumerate(states) if k == 0 or s != states[k - 1]]
    assert changes == ["idle", "driving", "stale", "driving"], states


@realtime
def test_a_second_publisher_of_the_poses_stops_the_robot_until_it_is_gone(tmp_path):
    """Another node starts publishing on the pose topic and /clock: the node says so in one line
    (naming both publishers of each), publishes zero and reports the state conflict until that node is gone; then it
    resumes, in one line. Counted once a wall second (docs/deploy.md, "Safety")."""
    params = _node_params("t20", tmp_path, preset="P1", rate_hz=100.0, pose_timeout=10.0)
    params["state_topic"] = "/t20/state"
    x0 = get_preset("P1").x0
    t0, step = 20 * SECOND, SECOND // 100
    k = 1  # the first tick t0 + step: t0 again may fire no timer (it fired at t0 if the node had it first)

    def drive(until, limit: float = 30.0) -> None:
        nonlocal k
        end = time.monotonic() + limit
        while not until() and time.monotonic() < end:
            before = len(d.received())
            d.clock(t0 + k * step)
            d.pose(*x0)
            assert d.wait_commands(before + 1, timeout=5.0), node.output()
            k += 1
            time.sleep(0.004)

    with (
        Driver(pose_topic="/t20/pose", cmd_topic="/t20/cmd_vel") as d,
        Operator(state_topic="/t20/state") as op,
        Process(NODE, params) as node,
    ):
        assert d.wait_matched(), node.output()
        d.clock(t0)
        # idle before the first pose, which the watcher must have (it may match after the node's first state)
        assert op.wait_state("idle", 30), (op.history(), node.output()[-2000:])
        drive(lambda: k >= 100)
        with Driver(pose_topic="/t20/pose", cmd_topic="/t20/other"):  # poses and /clock (not published)
            drive(lambda: "publishers of /t20/pose" in node.output())
            blocked_from = d.now_ns
            drive(lambda: k >= blocked_from // step - t0 // step + 100)  # a simulated second of it
            blocked_to = d.now_ns
        drive(lambda: "again: resuming" in node.output())
        resumed = d.now_ns
        drive(lambda: d.now_ns >= resumed + SECOND)
        last = d.now_ns
        node.stop(signal.SIGINT)
        out = node.output()
        states = op.history()
    cmds = np.array([c for c in d.received() if c[3] > t0])
    stamp, u = cmds[:, 3], cmds[:, 1:3]
    held = u[(stamp > blocked_from) & (stamp <= blocked_to)]
    after = u[(stamp > resumed + step) & (stamp < last)]  # (the last: SIGINT's zero)
    assert len(held) >= 50 and np.all(held == 0.0), held[np.any(held != 0, axis=1)]
    assert len(after) >= 50 and np.all(np.any(after != 0, axis=1))
    warnings = [line for line in out.splitlines() if "until one publisher is left" in line]
    # one line (two where discovery brought the second topic's publisher a count later)
    assert len(warnings) in (1, 2) and "2 publishers of /t20/pose" in warnings[-1], warnings
    assert "2 publishers of /clock" in warnings[-1], warnings
    assert "lyapopt_test_driver" in warnings[-1] and "stopping the robot (zero)" in warnings[-1]
    assert len([line for line in out.splitlines() if "again: resuming" in line]) == 1
    changes = [s for i, s in enumerate(states) if i == 0 or s != states[i - 1]]
    assert changes == ["idle", "driving", "conflict", "driving"], states
    assert _summary(tmp_path)["updates"]["conflict"] >= 50


@realtime
def test_an_exception_in_the_loop_publishes_zero(tmp_path):
    """A real fault: the trial log hits the file-size limit (as a full disk would) mid-run. The
    node publishes zero, says why, and exits 1."""
    params = _node_params("t4", tmp_path, preset="P1", rate_hz=100.0)
    x0 = get_preset("P1").x0
    t0, step = 30 * SECOND, SECOND // 200
    with (
        Driver(pose_topic="/t4/pose", cmd_topic="/t4/cmd_vel") as d,
        Process(NODE, params, file_size_limit=150_000) as node,
    ):
        assert d.wait_matched(), node.output()
        for k in range(4000):
            d.clock(t0 + k * step)
            d.pose(*x0)
            time.sleep(0.002)
            if node.proc.poll() is not None:
                break
        code = node.wait()
        time.sleep(0.3)
        out = node.output()
    cmds = d.received()
    assert code == 1, out[-2000:]
    assert "error in the control loop, stopping the robot" in out and "File too large" in out
    assert any(c[1:3] != (0.0, 0.0) for c in cmds) and cmds[-1][1:3] == (0.0, 0.0)


@realtime
def test_the_node_drives_the_mujoco_burger_over_ros_to_the_goal(tmp_path, wall_clock_done):
    """lyapopt-tb3-sim plant:=mujoco (the MuJoCo Burger behind burger's firmware path) at 1 kHz,
    /clock at 2 x real time; the node runs the shipped V file at 250 Hz on its odometry. It reaches
    the V file's tolerance near the time of controllers.physics.simulate_physics at the node's period
    from the same start, and the pose where it stops is inside."""
    pytest.importorskip("mujoco")
    from controllers import physics
    from lyapopt import vfile

    spec = str(Path(__file__).resolve().parents[1] / "examples" / "tuned.json")
    x0 = [-0.5, 0.3, 1.0]
    robot_params = {
        "plant": "mujoco", "robot": "burger", "clock_factor": 2.0, "rate_hz": 1000.0, "x0": x0,
        "odom_topic": "/t12/odom", "pose_topic": "/t12/pose", "cmd_topic": "/t12/cmd_vel",
    }  # fmt: skip
    params = _node_params("t12", tmp_path, spec=spec, pose_source="odom", pose_topic="/t12/odom", rate_hz=250.0)
    with Process(SIM, robot_params) as robot, Process(NODE, params) as node:
        reached = _wait_summary(tmp_path, "reached", node, timeout=120)
        assert node.stop(signal.SIGINT) == 0, node.output()
        assert robot.stop(signal.SIGINT) == 0, robot.output()
        node_out, robot_out = node.output(), robot.output()
    wall_clock_done()
    assert reached is not None, node_out[-3000:] + robot_out[-2000:]
    assert "(mujoco)" in robot_out
    m = _summary(tmp_path)["metrics"]
    vf = vfile.load(spec)
    controller, law = physics.vfile_law(vf, 1, 30.0)
    controller = dataclasses.replace(controller, period=0.004)
    sim, _ = physics.simulate_physics(controller, law, np.array([x0]), 30.0)
    t_sim = float(sim["t_conv"][0])
    assert math.isfinite(t_sim)
    assert abs(m["t_conv"] - t_sim) <= 1.0, (m, t_sim)  # the loop over ROS adds latency and jitter
    assert m["final_error"] <= controller.tol_position and m["final_heading"] <= controller.tol_heading
    final = [float(v) for v in robot_out.rsplit("final pose [", 1)[1].split("]", 1)[0].split(",")]
    print("over ROS on MuJoCo: t_conv", m["t_conv"], "simulate_physics", t_sim, "final pose", final)
    assert math.hypot(final[0], final[1]) <= controller.tol_position + 1e-3  # where the robot really stops


@pytest.mark.parametrize(
    "module, params, expected",
    [
        (NODE, {"rate_hz": 0.0}, "parameter 'rate_hz' must be in [1, 10000], got 0.0"),
        (NODE, {"gamm": 1.0}, "unknown parameter 'gamm' (did you mean 'gamma'?)"),
        (NODE, {"rate_hz": "fast"}, "parameter 'rate_hz' must be a number, e.g. 500.0 ([1, 10000]), got 'fast'"),
        (NODE, {"goal": "[1.0, 2.0]"}, "parameter 'goal' must be 3 finite numbers [x, y, yaw], got [1.0, 2.0]"),
        (NODE, {"goal": "[1, x, 0]"}, "parameter 'goal' must be a list of 3 finite numbers, e.g. [0.0, 0.0, 0.0], got [1, x, 0]"),
        (NODE, {"goal": 1.0}, "parameter 'goal' must be a list of 3 finite numbers, e.g. [0.0, 0.0, 0.0], got 1.0"),
        (NODE, {"use_sim_time": 1}, "parameter 'use_sim_time' must be true or false, got 1 (integer)"),
        (NODE, {"goal_topic": "a goal"}, "parameter 'goal_topic' must be a valid topic name, got 'a goal'"),
        (NODE, {"drive_at_start": False, "goal_topic": "''"}, "parameter 'drive_at_start' false waits for a goal on goal_topic"),
        (SIM, {"clock_factr": 1.0}, "unknown parameter 'clock_factr' (did you mean 'clock_factor'?)"),
        (EXCITE, {"radus": 0.5}, "unknown parameter 'radus' (did you mean 'radius'?)"),
        (EXCITE, {"rate_hz": "fast"}, "parameter 'rate_hz' must be a number"),
        (SIM, {"x0": "[0, 0]"}, "parameter 'x0' must be 3 finite numbers [x, y, yaw], got [0.0, 0.0]"),
        (NODE, {"spec": "/nonexistent/V.json"}, "parameter 'spec': /nonexistent/V.json: cannot read"),
        (SIM, {"clock_factor": -1.0}, "parameter 'clock_factor' must be in [0, 1000], got -1.0"),
        (SIM, {"plant": "gazebo"}, "parameter 'plant' must be one of kinematic, mujoco, got 'gazebo'"),
        (SIM, {"plant": "mujoco", "rate_hz": 300.0}, "parameter 'rate_hz' must make 1 / rate_hz a whole number"),
        (SIM, {"plant": "mujoco", "linear_scale": 0.9}, "parameter 'linear_scale' does not apply to plant mujoco"),
    ],
)
def test_bad_parameters_stop_the_node_with_one_line(tmp_path, capfd, module, params, expected):
    """A misspelt parameter (with the closest declared name), a value of the wrong type, a list of
    the wrong length or not all numbers: one line naming the parameter and what it takes, exit 2.
    Each node's ``run``, as its console script calls it, in this process (rclpy and rcl as in the
    node's process; the signal handlers restored after); the exit status of a process is
    test_a_bad_parameter_ends_each_node_process_with_status_2."""
    import importlib

    given = {"log_dir": str(tmp_path), **params} if module in (NODE, EXCITE) else params
    capfd.readouterr()
    code = importlib.import_module(module).run(["prog", *ros_args(given)])
    out = "".join(capfd.readouterr())
    lines = [line for line in out.splitlines() if "error" in line.lower() and "[rcl]" not in line]
    assert code == 2, out
    assert len(lines) == 1 and expected in lines[0], lines
    assert "Traceback" not in out


@pytest.mark.parametrize(
    "module, params, expected",
    [
        (NODE, {"gamm": 1.0}, "lyapopt-tb3: error: unknown parameter 'gamm' (did you mean 'gamma'?)"),
        (SIM, {"clock_factr": 1.0}, "lyapopt-tb3-sim: error: unknown parameter 'clock_factr'"),
        (EXCITE, {"radus": 0.5}, "lyapopt-tb3-excite: error: unknown parameter 'radus'"),
    ],
)
def test_a_bad_parameter_ends_each_node_process_with_status_2(tmp_path, module, params, expected):
    """One bad parameter per node, in a process of its own as the console script runs it: exit
    status 2 and the one line."""
    with Process(module, {"log_dir": str(tmp_path), **params} if module in (NODE, EXCITE) else params) as p:
        code = p.wait(60)
        out = p.output()
    assert code == 2 and expected in out and "Traceback" not in out, out


def test_arguments_are_read_before_rcl_reads_them():
    """``-p`` lists of a double_array parameter are written as doubles (rcl refuses [1, 0.5, 0]),
    also with the node's name before the parameter's; nothing else changes; a list that is not
    all numbers, or ``-p name:=`` without a value, is one line naming the parameter."""
    from lyapopt_tb3 import _ros, params

    args = ["prog", "--ros-args", "-p", "goal:=[1, 0.5, -2]", "-p", "lyapopt_tb3:goal:=[1,2e3,.5]", "-p", "rate_hz:=500"]
    assert _ros.normalise_arrays(args + ["--", "-p", "goal:=[1, 2]"], params.PARAMETERS) == [
        "prog", "--ros-args", "-p", "goal:=[1.0, 0.5, -2.0]", "-p", "lyapopt_tb3:goal:=[1.0, 2e3, .5]",
        "-p", "rate_hz:=500", "--", "-p", "goal:=[1, 2]",
    ]  # fmt: skip
    with pytest.raises(params.ParameterError, match=r"parameter 'goal' must be a list of 3 finite numbers, e.g. \[0.0, 0.0, 0.0\], got \[1, x\]"):
        _ros.normalise_arrays(["p", "--ros-args", "-p", "goal:=[1, x]"], params.PARAMETERS)
    with pytest.raises(params.ParameterError, match="parameter 'spec' has no value"):
        _ros.normalise_arrays(["p", "--ros-args", "--param", "spec:="], params.PARAMETERS)
    with pytest.raises(params.ParameterError, match=r"unknown parameters 'gamm' \(did you mean 'gamma'\?\), 'zzz':"):
        params.resolve({"gamm": 1.0, "zzz": 1.0}, environ={})


def test_integers_are_accepted_for_doubles(tmp_path):
    """``-p gamma:=1`` and, in a params file, ``rate_hz: 500`` and ``goal: [1, 2, 0]`` (integers,
    as YAML reads them) are the doubles 1.0, 500.0 and [1.0, 2.0, 0.0]; ``-p goal:=[1, 0.5, 0]``,
    integers and doubles mixed, which rcl itself refuses, is [1.0, 0.5, 0.0]."""
    params_file = tmp_path / "params.yaml"
    params_file.write_text("lyapopt_tb3:\n  ros__parameters:\n    rate_hz: 500\n    goal: [1, 2, 0]\n")
    with Process(NODE, {"log_dir": str(tmp_path), "gamma": 1}, params_file=str(params_file)) as p:
        started = p.wait_for("state on", 120)
        out = p.output()
        code = p.stop(signal.SIGINT)
    assert started and code == 0, out
    assert "gamma=1 " in out and ", 500 Hz;" in out and "goal [1.0, 2.0, 0.0]" in out, out
    with Process(NODE, {"log_dir": str(tmp_path), "goal": "[1, 0.5, 0]"}) as p:
        started = p.wait_for("state on", 120)
        out = p.output()
        code = p.stop(signal.SIGINT)
    assert started and code == 0, out
    assert "goal [1.0, 0.5, 0.0]" in out, out


@realtime
def test_the_node_drives_to_a_goal_sent_on_goal_pose(tmp_path):
    """RViz's way, wired: the node starts idle (drive_at_start false) and takes PoseStamped goals on
    goal_topic while the simulated Burger (burger profile, /clock at 2 x real time) runs. A goal in
    another frame than the poses' is refused in one line and not driven to; a goal in their frame
    is reached; the state topic goes idle, driving, reached; the trial log has the run with its
    goal. The goal state machine itself (runs in turn, preempted, stale, conflict) is
    tests/test_node_loop.py, on an injected clock."""
    spec = str(Path(__file__).resolve().parents[1] / "examples" / "tuned.json")
    # the robot the shipped file is made for: burger with the field's 30 ms of command latency
    # (without it the file's latency allowance makes some stops rest outside: docs/robot-profile.md,
    # "Wheel dynamics")
    robot_params = {
        "robot": "burger", "command_latency": 0.03, "clock_factor": 2.0, "rate_hz": 500.0, "x0": "[-0.5, -0.5, 0]",
        "odom_topic": "/t13/odom", "pose_topic": "/t13/pose", "cmd_topic": "/t13/cmd_vel",
    }  # fmt: skip
    params = _node_params(
        "t13", tmp_path, spec=spec, pose_source="odom", pose_topic="/t13/odom", rate_hz=250.0,
        drive_at_start=False, goal_topic="/t13/goal_pose", state_topic="/t13/state",
    )  # fmt: skip
    goal = (0.0, 0.0, 0.0)
    with (
        Operator(goal_topic="/t13/goal_pose", state_topic="/t13/state") as op,
        Process(SIM, robot_params) as robot,
        Process(NODE, params) as node,
    ):
        assert op.wait_matched(120), node.output()[-3000:]
        assert op.wait_state("idle", 30), op.history()
        # a goal in the map frame (the poses are in odom): refused; sent until the node has poses
        end = time.monotonic() + 60
        while "the poses are in frame 'odom'" not in node.output() and time.monotonic() < end:
            op.goal(0.3, 0.3, 0.0, "map")
            time.sleep(0.5)
        time.sleep(1.0)
        assert op.history() == ["idle"] and not glob.glob(str(tmp_path / "trial-*")), op.history()
        n = len(op.history())
        op.goal(*goal, "odom")
        assert op.wait_state("reached", 90, after=n), (op.history(), node.output()[-3000:])
        time.sleep(0.5)
        assert node.stop(signal.SIGINT) == 0, node.output()
        assert robot.stop(signal.SIGINT) == 0, robot.output()
        states, node_out, robot_out = op.history(), node.output(), robot.output()
    refusals = [line for line in node_out.splitlines() if "refused the goal" in line]
    assert refusals and all("in frame 'map'" in line for line in refusals), refusals
    assert any("the poses are in frame 'odom'; a goal must be in their frame" in line for line in refusals)
    changes = [s for k, s in enumerate(states) if k == 0 or s != states[k - 1]]
    assert changes == ["idle", "driving", "reached"], states
    (summary,) = [json.loads(Path(p).read_text()) for p in glob.glob(str(tmp_path / "trial-*.json"))]
    assert summary["run"] == 1 and summary["ended"] == "SIGINT" and summary["reached"]
    assert np.allclose(summary["goal"], goal, atol=1e-12) and summary["start"]["frame"] == "odom"
    law = summary["config"]["controller"]
    m = summary["metrics"]
    assert 1.0 < m["t_conv"] < 15.0 and m["final_error"] <= law["tol_position"] and m["final_heading"] <= law["tol_heading"], m
    final = [float(v) for v in robot_out.rsplit("final pose [", 1)[1].split("]", 1)[0].split(",")]
    assert math.hypot(final[0] - goal[0], final[1] - goal[1]) <= law["tol_position"] + 1e-3, final


def test_console_scripts_start_from_anywhere(tmp_path):
    """pip install puts both commands on PATH; they list every parameter they declare."""
    from lyapopt_tb3 import params, sim

    for name, table in (("lyapopt-tb3", params.PARAMETERS), ("lyapopt-tb3-sim", sim.PARAMETERS)):
        exe = shutil.which(name) or str(Path(sys.executable).parent / name)
        out = subprocess.run([exe, "--help"], cwd=tmp_path, capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        assert all(f"  {p.name} " in out.stdout for p in table)

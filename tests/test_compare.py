"""``lyapopt compare`` on trials of the node's loop driving the simulated robot in one process
(``lyapopt_tb3.inprocess``: the node's ``ControlLoop`` against the ``RobotModel`` of
lyapopt-tb3-sim on a simulated clock), read from the node's CSV and from a rosbag2/MCAP written
with ``rosbags``. A recording of the two nodes over ROS is compared in
tests/test_deploy_ros.py (test_closed_loop_over_ros_reaches_the_goal_like_the_simulator)."""

from __future__ import annotations

import glob
import json
import os

import numpy as np
import pytest

from controllers.field import trial
from lyapopt_cli import main

SIM_SECONDS = 10.0
# the node 10 ms off the motor loop's ticks against the re-simulation on them: the paths' largest
# distance over P3's first 10 s (mm), which docs/deploy.md ("In one process") quotes
OFF_PHASE_DEVIATION_MM = 3.6
NODE_P3 = {"preset": "P3", "rate_hz": 100.0, "update_on_pose": False, "robot": "burger-instant",
           "pose_source": "odom", "pose_topic": "/t9/odom", "cmd_topic": "/t9/cmd_vel"}  # fmt: skip


def _drive(log_dir, node: dict, robot, x0, seconds: float, **kw):
    """The node's loop under the parameters ``node`` driving ``robot`` in one process."""
    from lyapopt_tb3.inprocess import drive
    from lyapopt_tb3.params import resolve

    return drive(resolve({**node, "log_dir": str(log_dir)}), robot, x0, seconds, **kw)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """P3 for 10 simulated seconds, the node and the simulated robot both under burger-instant (the
    firmware path with instant wheels: this is a test of compare), the robot stepped at 200 Hz and
    the node at 100 Hz, its updates 10 ms after the robot's motor ticks (at 50 Hz, as a node
    started at any time has them); its odometry and commands written to an MCAP bag, and to a
    second one as a recorder that subscribed to the poses 0.6 s into the trial would write it."""
    from lyapopt_tb3.inprocess import write_bag

    from controllers.profiles import get_profile

    root = tmp_path_factory.mktemp("compare")
    run = _drive(root / "logs", NODE_P3, get_profile("burger-instant"), (-0.5, -0.5, 0.0), SIM_SECONDS)
    topics = {"odom_topic": "/t9/odom", "cmd_topic": "/t9/cmd_vel"}
    mcap = str(write_bag(run, root / "bag", **topics))
    late_mcap = str(write_bag(run, root / "late", since_ns=run.cmd[0][0] + 600_000_000, **topics))
    csv = glob.glob(str(root / "logs" / "trial-*.csv"))[0]
    return root, csv, mcap, {"/t9/odom": len(run.odom), "/t9/cmd_vel": len(run.cmd)}, late_mcap


def _compare(args, out) -> dict:
    assert main(["compare", *args, "--format", "json", "--out", str(out)]) == 0
    return json.loads(out.read_text())


def test_compare_a_node_csv_with_the_simulator(recorded, capsys):
    root, csv, _, _, _ = recorded
    plot = root / "csv.png"
    doc = _compare([csv, "--plot", str(plot)], root / "csv.json")
    real, sim = doc["real"], doc["simulated"]
    assert (
        doc["kind"] == "csv"
        and doc["parameters"]["source"] == "preset P3"
        and doc["start"] == [-0.5, -0.5, 0.0]
    )
    assert real["t_conv"] is None and sim["t_conv"] is None  # 10 s: P3 needs about 46 s
    # the same law on the same robot model: the paths agree to millimetres (OFF_PHASE_DEVIATION_MM),
    # the metrics closely
    assert round(doc["deviation"]["max_m"] * 1e3, 1) == OFF_PHASE_DEVIATION_MM and doc["deviation"]["rms_m"] < 0.002, (
        doc["deviation"]
    )
    # the node's updates fall 10 ms after the motor loop's ticks, the re-simulation's on them (0.3 %
    # apart in path length, 0.07 % in effort): test_in_phase_... below has them in phase
    for name, rel in (("path_length", 0.01), ("effort", 0.01), ("final_error", 0.01)):
        assert real[name] == pytest.approx(sim[name], rel=rel), (name, real, sim)
    # burger: 0.2097 m/s published, truncated to 0.20, cast to 252 wheel units
    assert (
        real["path_length"] > 0.5
        and real["max_u1"] == pytest.approx(252 / 1263.632956882)
        and sim["max_u1"] == pytest.approx(252 / 1263.632956882)
    )
    assert plot.stat().st_size > 20_000
    # the recorded commands are the law's: the first second of them against the re-simulated ones
    check = doc["law_check"]
    assert check["matches"] and check["rms"] < 0.02 and check["seconds"] == 1.0, check
    assert main(["compare", csv]) == 0
    table = capsys.readouterr().out
    assert "real" in table and "simulated" in table and "deviation_max_m" in table and "path_length" in table


def test_in_phase_with_the_motor_loop_the_node_is_the_simulator_to_a_rounding(tmp_path):
    """The node's loop with its updates on the motor loop's ticks (started 10 ms after the robot):
    compare's re-simulation (``controllers.simulate`` of the trial's own controller) is the node's
    trial to rounding, path and metrics: the node runs the simulator's update."""
    from controllers.profiles import get_profile

    _drive(tmp_path / "logs", NODE_P3, get_profile("burger-instant"), (-0.5, -0.5, 0.0), 4.0, node_start=0.01)
    (csv,) = glob.glob(str(tmp_path / "logs" / "trial-*.csv"))
    doc = _compare([csv], tmp_path / "c.json")
    assert doc["deviation"]["max_m"] < 1e-12, doc["deviation"]
    for name in ("path_length", "effort", "final_error", "max_u1", "max_u2", "saturated_fraction"):
        assert doc["real"][name] == pytest.approx(doc["simulated"][name], rel=1e-9, abs=1e-12), name


def test_compare_an_mcap_recording_gives_the_same_comparison(recorded):
    root, csv, mcap, counts, _ = recorded
    assert counts["/t9/odom"] > 1000 and counts["/t9/cmd_vel"] > 500
    from_csv = _compare([csv], root / "a.json")
    from_bag = _compare([mcap, "--preset", "P3", "--rate-hz", "100.0", "--robot", "burger-instant"], root / "b.json")
    # the topics it read (found by type: the recording's own names)
    assert from_bag["kind"] == "rosbag2" and from_bag["parameters"]["pose_topic"] == "/t9/odom"
    assert from_bag["parameters"]["cmd_topic"] == "/t9/cmd_vel"
    # the bag's trial starts at the node's first command, or where the recorder's first pose came
    # later (its subscription matched late) a whole number of oscillation periods on: the node's
    # state there, in the law's phase at the start
    c = trial.read_trial(csv).columns
    row = int(np.argmin(np.abs(c["stamp"] - from_bag["start_stamp"])))
    assert c["stamp"][row] == pytest.approx(from_bag["start_stamp"], abs=1e-9)
    periods = c["t"][row] / 1.0  # P3: omega = 2 pi
    assert abs(periods - round(periods)) < 0.005 and row < len(c["t"]) // 2, (row, c["t"][row])
    # the pose the node used, or (the bag cannot say which arrived first) the one stamped with its
    # update: 5 ms of motion apart once the robot moves, the same pose at rest
    assert from_bag["start"] == pytest.approx([c["x1"][row], c["x2"][row], c["x3"][row]], abs=1e-9 if row == 0 else 2e-3)
    assert from_bag["deviation"]["max_m"] < 0.01
    # the bag's trial from its start row: the same commands; from row 0 the same metrics
    for name in ("path_length", "effort", "max_u1", "max_u2") if row == 0 else ("max_u1", "max_u2"):
        assert from_bag["real"][name] == pytest.approx(from_csv["real"][name], rel=0.03), name
    assert from_bag["real"]["saturated_fraction"] is None  # raw commands are not on the bag


def test_a_recording_whose_poses_begin_late_starts_a_whole_period_on(recorded):
    root, csv, _, _, late = recorded
    doc = _compare([late, "--preset", "P3", "--rate-hz", "100.0", "--robot", "burger-instant"], root / "late.json")
    c = trial.read_trial(csv).columns
    row = int(np.argmin(np.abs(c["stamp"] - doc["start_stamp"])))
    # P3's period is 1 s (omega = 2 pi): the first update at least 0.6 s in with the start's phase
    assert c["stamp"][row] == pytest.approx(doc["start_stamp"], abs=1e-9)
    assert c["t"][row] == pytest.approx(1.0, abs=0.005), (row, c["t"][row])
    assert doc["start"] == pytest.approx([c["x1"][row], c["x2"][row], c["x3"][row]], abs=2e-3)
    assert doc["deviation"]["max_m"] < 0.01
    # started at the first pose's update instead (0.56-1.8 s in, before this alignment) the paths
    # parted by 9-15 cm; the path from the start row is the robot's
    assert doc["real"]["path_length"] == pytest.approx(
        float(np.sum(np.hypot(np.diff(c["x1"][row:]), np.diff(c["x2"][row:])))), rel=0.05
    )


def test_compare_rejects_what_it_cannot_read(tmp_path, recorded, capsys):
    _, _, mcap, _, _ = recorded
    other = tmp_path / "other.csv"
    other.write_text("t,x\n0,1\n")
    assert main(["compare", str(other)]) == 2
    assert main(["compare", mcap, "--cmd-topic", "/nothing"]) == 2
    assert main(["compare", mcap, "--rate-hz", "0"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert "not a lyapopt-tb3 trial log" in err[0]
    assert "--cmd-topic: the recording has no topic '/nothing'" in err[1]
    assert "--rate-hz must be in [1, 10000]" in err[2]


def test_compare_a_folder_takes_its_newest_trial_and_says_which(recorded, tmp_path, capsys):
    """``compare lyapopt_trials/`` once the folder holds two trials: the newest (by the name the
    node gives it, its start) is compared, named on stderr; the older one here is not a trial at
    all, so comparing it would fail. A folder without trials is refused in one line."""
    import shutil

    _, csv, _, _, _ = recorded
    logs = tmp_path / "lyapopt_trials"
    logs.mkdir()
    newest = logs / "trial-20261224-120000-1.csv"
    shutil.copy(csv, newest)
    (logs / "trial-20261224-120000.csv").write_text("t,x\n0,1\n")  # the same second, earlier
    os.utime(newest, (1.0, 1.0))  # older by its time stamp: the name decides
    doc = _compare([str(logs)], tmp_path / "folder.json")
    assert doc["log"] == str(newest) and doc["parameters"]["source"] == "preset P3"
    err = capsys.readouterr().err
    assert f"{logs}: the newest of its 2 trials, {newest}" in err, err
    (tmp_path / "empty").mkdir()
    assert main(["compare", str(tmp_path / "empty")]) == 2
    assert "no trial-*.csv in this folder" in capsys.readouterr().err


def test_trials_are_ordered_by_the_start_in_their_names(tmp_path):
    names = ["trial-20261224-120001.csv", "trial-20261224-120000-10.csv", "trial-20261224-120000.csv",
             "trial-20261224-120000-2.csv", "trial-20251231-235959.csv"]  # fmt: skip
    for name in names:
        (tmp_path / name).write_text("")
    (tmp_path / "trial-1.json").write_text("")
    got = [os.path.basename(p) for p in trial.trials_in(str(tmp_path))]
    assert got == ["trial-20251231-235959.csv", "trial-20261224-120000.csv", "trial-20261224-120000-2.csv",
                   "trial-20261224-120000-10.csv", "trial-20261224-120001.csv"]  # fmt: skip


def test_compare_refuses_commands_that_are_not_the_law(recorded, tmp_path, capsys):
    """The P3 sampling trial re-simulated as P1, or in continuous mode: the first second of its
    commands is another law's, and compare says so in one line (exit 2) unless told to go on."""
    root, csv, mcap, _, _ = recorded
    assert main(["compare", mcap, "--preset", "P1", "--rate-hz", "100.0", "--robot", "burger-instant"]) == 2
    assert main(["compare", csv, "--mode", "continuous"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2, err
    assert "are not preset P1's sampling law" in err[0] and "--any-commands" in err[0]
    assert "are not preset P3's continuous law" in err[1]
    doc = _compare([csv, "--mode", "continuous", "--any-commands"], tmp_path / "any.json")
    assert not doc["law_check"]["matches"] and doc["law_check"]["rms"] > 0.1
    assert "warning: " in capsys.readouterr().err


FITTED_PLANT = {"command_latency": 0.03, "wheel_limit": 0.18, "linear_scale": 0.9, "angular_scale": 0.95}


def test_compare_a_trial_on_another_robot_with_that_robot_as_the_plant(tmp_path):
    """The shipped V file (examples/tuned.json, its controller under the default burger) drives a
    simulated Burger that is not the one it predicts with (30 ms latency, wheels clamped at 0.18 m/s,
    scales 0.9 and 0.95) for 14 s, to rest; compare with that robot as --robot, or with the one
    identify fits from the trial, re-simulates the node's own controller on it: simulated and real
    t_conv agree within 1 %."""
    from controllers.profiles import BURGER

    plant = BURGER.replace(name="slow-burger", **FITTED_PLANT)
    plant_file = tmp_path / "plant.json"
    plant_file.write_text(json.dumps(plant.to_json()))
    log_dir = tmp_path / "logs"
    node = {"spec": "examples/tuned.json", "pose_source": "odom", "pose_topic": "/t10/odom", "cmd_topic": "/t10/cmd_vel"}
    run = _drive(log_dir, node, plant, (-0.5, 0.3, 0.4), 14.0, rate_hz=500.0)
    assert run.loop.stopped_for_good, run.text()[-3000:]
    csv = glob.glob(str(log_dir / "trial-*.csv"))[0]
    doc = _compare([csv, "--robot", str(plant_file)], tmp_path / "c.json")
    real, sim = doc["real"]["t_conv"], doc["simulated"]["t_conv"]
    assert doc["law_check"]["matches"], doc["law_check"]
    assert real is not None and 5.0 < real < 15.0, doc["real"]
    assert sim == pytest.approx(real, rel=0.01), (real, sim)
    assert doc["deviation"]["max_m"] < 0.01, doc["deviation"]
    # the robot identify fits from the same trial as the plant: within 1 % too
    fitted = tmp_path / "fitted.json"
    assert main(["identify", csv, "--out", str(fitted)]) == 0
    doc = _compare([csv, "--robot", str(fitted)], tmp_path / "f.json")
    assert doc["simulated"]["t_conv"] == pytest.approx(real, rel=0.01), (real, doc["simulated"])
    # the node's own robot as the plant is another robot: the times part by more than 10 %
    own = _compare([csv], tmp_path / "own.json")
    assert abs(own["simulated"]["t_conv"] - real) > 0.1 * real, (real, own["simulated"]["t_conv"])


def test_compare_a_third_party_gazebo_recording_draws_and_measures_the_real_path(tmp_path):
    """Teleop-like Twist commands at 5 Hz of up to 0.6 m/s (recording time only), odometry at
    29 Hz stamped in simulated time, a topic of a type with no definition, as a bare .mcap: the
    real path is the robot's 6 m, and the deviation from the re-simulated P1 is not 0."""
    import shutil

    from test_identify import write_bag

    from controllers.field.identify import replay_recording
    from controllers.field.recordings import Recording
    from controllers.profiles import IDEAL

    rng = np.random.default_rng(3)
    t_cmd = np.arange(0.0, 14.0, 0.2)
    u = np.stack([rng.uniform(0.3, 0.6, t_cmd.size), rng.uniform(-0.8, 0.8, t_cmd.size)], axis=1)
    t_pose = np.arange(0.0, 14.0, 1 / 29)
    tc, tp = (t_cmd * 1e9).astype(np.int64) + 5_000_000, (t_pose * 1e9).astype(np.int64)
    fast = IDEAL.replace(max_linear=1.0)
    pose = replay_recording(fast, tc, u, tp, (1.0, 2.0, 0.3))
    write_bag(tmp_path / "gz", Recording("x", "/odom", tp, pose, "/cmd_vel", tc, u), stamped=False, log_offset=1_700_000_000 * 10**9)
    bare = tmp_path / "gazebo.mcap"
    shutil.copy(next((tmp_path / "gz").glob("*.mcap")), bare)
    # 0.6 m/s teleop is no law's: refused in one line, compared when told to
    assert main(["compare", str(bare)]) == 2
    doc = _compare([str(bare), "--any-commands", "--plot", str(tmp_path / "gz.png")], tmp_path / "gz.json")
    assert not doc["law_check"]["matches"]
    assert doc["real"]["path_length"] == pytest.approx(float(np.sum(np.abs(u[:-1, 0]) * 0.2)), rel=0.02)
    assert doc["real"]["path_length"] > 5.5
    assert doc["deviation"]["max_m"] > 0.5 and doc["deviation"]["rms_m"] > 0.1
    assert (tmp_path / "gz.png").stat().st_size > 20_000

"""``lyapopt compare`` on a trial from a real node run (lyapopt-tb3 against lyapopt-tb3-sim over
ROS 2), read from the node's CSV and from a rosbag2/MCAP recorded in the test with ``rosbags``."""

from __future__ import annotations

import glob
import json
import os
import signal
import time

import numpy as np
import pytest
from ros_harness import NODE, SIM, Driver, Process, domain_id, isolate

from controllers import trial

pytestmark = pytest.mark.ros  # every test runs nodes over rclpy (and test_compare reads rosbags)

os.environ["ROS_DOMAIN_ID"] = str(domain_id())
isolate()

from lyapopt.cli import main  # noqa: E402

SIM_SECONDS = 10.0


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """P3 for 10 simulated seconds, the node and the simulated robot both under the default burger
    profile (the node publishes the box-and-wheel-clipped command, the robot applies the firmware
    path to it); the driver records /t9/odom and /t9/cmd_vel as serialized CDR, in simulated
    time, and writes them to an MCAP bag."""
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    root = tmp_path_factory.mktemp("compare")
    reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    topics = {"/t9/odom": (Odometry, reliable), "/t9/cmd_vel": (TwistStamped, reliable)}
    robot_params = {
        "clock_factor": 2.0,
        "rate_hz": 200.0,
        "robot": "burger",
        "odom_topic": "/t9/odom",
        "pose_topic": "/t9/pose",
        "cmd_topic": "/t9/cmd_vel",
    }
    node_params = {
        "use_sim_time": True,
        "preset": "P3",
        "pose_topic": "/t9/odom",
        "cmd_topic": "/t9/cmd_vel",
        "rate_hz": 100.0,
        "update_on_pose": False,
        "log_dir": str(root / "logs"),
    }
    with Driver(cmd_topic="/t9/cmd_vel", clock=False, raw_topics=topics) as d:
        # the node first (it waits for /clock), then the robot: the recording misses little of the start
        with Process(NODE, node_params) as node:
            assert d.wait_publisher("/t9/cmd_vel", 60), node.output()
            robot = Process(SIM, robot_params)
            assert node.wait_for("trial started", timeout=60), node.output()
            started = d.node.get_clock().now().nanoseconds
            while d.node.get_clock().now().nanoseconds - started < SIM_SECONDS * 1e9:
                assert node.proc.poll() is None and robot.proc.poll() is None, node.output()
                time.sleep(0.1)
            assert node.stop(signal.SIGINT) == 0
            time.sleep(0.3)
            with robot:
                assert robot.stop(signal.SIGINT) == 0
        raw = {topic: list(messages) for topic, messages in d.raw.items()}
    store = get_typestore(Stores.ROS2_JAZZY)
    bag = root / "bag"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, msgtype in (
            ("/t9/odom", "nav_msgs/msg/Odometry"),
            ("/t9/cmd_vel", "geometry_msgs/msg/TwistStamped"),
        ):
            conn = writer.add_connection(topic, msgtype, typestore=store)
            for stamp, data in raw[topic]:
                writer.write(conn, stamp, data)
    csv = glob.glob(str(root / "logs" / "trial-*.csv"))[0]
    mcap = glob.glob(str(bag / "*.mcap"))[0]
    return root, csv, mcap, {topic: len(m) for topic, m in raw.items()}


def _compare(args, out) -> dict:
    assert main(["compare", *args, "--format", "json", "--out", str(out)]) == 0
    return json.loads(out.read_text())


def test_compare_a_node_csv_with_the_simulator(recorded, capsys):
    root, csv, _, _ = recorded
    plot = root / "csv.png"
    doc = _compare([csv, "--plot", str(plot)], root / "csv.json")
    real, sim = doc["real"], doc["simulated"]
    assert (
        doc["kind"] == "csv"
        and doc["parameters"]["source"] == "preset P3"
        and doc["start"] == [-0.5, -0.5, 0.0]
    )
    assert real["t_conv"] is None and sim["t_conv"] is None  # 10 s: P3 needs about 46 s
    # the same law on the same robot model: the paths agree to millimetres, the metrics closely
    assert doc["deviation"]["max_m"] < 0.01 and doc["deviation"]["rms_m"] < 0.005
    # the node's updates fall on the simulated clock as the CPU allows (2 x real time here), not on
    # an exact 10 ms grid: the oscillation-dominated effort differs most
    for name, rel in (("path_length", 0.03), ("effort", 0.06), ("final_error", 0.05)):
        assert real[name] == pytest.approx(sim[name], rel=rel), (name, real, sim)
    # burger: 0.2097 m/s published, truncated to 0.20, cast to 252 wheel units
    assert (
        real["path_length"] > 0.5
        and real["max_u1"] == pytest.approx(252 / 1263.632956882)
        and sim["max_u1"] == pytest.approx(252 / 1263.632956882)
    )
    assert plot.stat().st_size > 20_000
    assert main(["compare", csv]) == 0
    table = capsys.readouterr().out
    assert "real" in table and "simulated" in table and "deviation_max_m" in table and "path_length" in table


def test_compare_an_mcap_recording_gives_the_same_comparison(recorded):
    root, csv, mcap, counts = recorded
    assert counts["/t9/odom"] > 1000 and counts["/t9/cmd_vel"] > 500
    from_csv = _compare([csv], root / "a.json")
    from_bag = _compare([mcap, "--preset", "P3", "--rate-hz", "100.0", "--robot", "burger"], root / "b.json")
    assert from_bag["kind"] == "rosbag2" and from_bag["parameters"]["pose_topic"] == "/odom"
    # the bag's trial starts at its first command after its first pose: the node's state then
    c = trial.read_trial(csv).columns
    row = int(np.argmin(np.abs(c["stamp"] - from_bag["start_stamp"])))
    assert c["stamp"][row] == pytest.approx(from_bag["start_stamp"], abs=1e-9) and row < 50
    assert from_bag["start"] == pytest.approx([c["x1"][row], c["x2"][row], c["x3"][row]], abs=1e-9)
    assert from_bag["deviation"]["max_m"] < 0.01
    for name in ("path_length", "effort", "max_u1", "max_u2"):
        assert from_bag["real"][name] == pytest.approx(from_csv["real"][name], rel=0.03), name
    assert from_bag["real"]["saturated_fraction"] is None  # raw commands are not on the bag


def test_compare_rejects_what_it_cannot_read(tmp_path, recorded, capsys):
    _, _, mcap, _ = recorded
    other = tmp_path / "other.csv"
    other.write_text("t,x\n0,1\n")
    assert main(["compare", str(other)]) == 2
    assert main(["compare", mcap, "--cmd-topic", "/nothing"]) == 2
    assert main(["compare", mcap, "--rate-hz", "0"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert "not a lyapopt-tb3 trial log" in err[0]
    assert "--cmd-topic: the recording has no topic '/nothing'" in err[1]
    assert "--rate-hz must be in [1, 10000]" in err[2]


@pytest.mark.ros
def test_compare_a_third_party_gazebo_recording_draws_and_measures_the_real_path(tmp_path):
    """Teleop-like Twist commands at 5 Hz of up to 0.6 m/s (recording time only), odometry at
    29 Hz stamped in simulated time, a topic of a type with no definition, as a bare .mcap: the
    real path is the robot's 6 m, and the deviation from the re-simulated P1 is not 0."""
    import shutil

    from test_identify import write_bag

    from controllers.identify import replay_recording
    from controllers.profiles import IDEAL
    from controllers.recordings import Recording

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
    doc = _compare([str(bare), "--plot", str(tmp_path / "gz.png")], tmp_path / "gz.json")
    assert doc["real"]["path_length"] == pytest.approx(float(np.sum(np.abs(u[:-1, 0]) * 0.2)), rel=0.02)
    assert doc["real"]["path_length"] > 5.5
    assert doc["deviation"]["max_m"] > 0.5 and doc["deviation"]["rms_m"] > 0.1
    assert (tmp_path / "gz.png").stat().st_size > 20_000

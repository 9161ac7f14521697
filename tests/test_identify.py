"""``lyapopt identify`` (docs/identify.md): synthetic recordings replayed through a known profile
are recovered; bags with unknown message types, bare .mcap files, and the errors."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from controllers.field.identify import identify, replay_recording
from controllers.field.recordings import Recording
from controllers.profiles import (
    BURGER_CLAMP as BURGER,  # identify fits the clamp; the servo's refusal is not fitted yet
)
from controllers.profiles import get_profile
from lyapopt.errors import InputError
from lyapopt_cli import main

BURGER_INSTANT = BURGER.replace(name="burger-instant", wheel_acceleration=None)


def _commands(seed: int = 0, seconds: float = 20.0, period: float = 0.05, hold: float = 0.5):
    """Commands every ``period`` s, a new random level every ``hold`` s, up to the Burger's box."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, period)
    n = int(seconds / hold) + 1
    lv, la = rng.uniform(-0.05, 0.22, n), rng.uniform(-2.5, 2.5, n)
    k = (t / hold).astype(int)
    return t, np.stack([lv[k], la[k]], axis=1)


def synthetic(truth, seed=0, x0=(0.3, -0.2, 0.5), pose_hz=30.0, seconds=20.0):
    t_cmd, u = _commands(seed, seconds)
    t_pose = np.arange(0.02, seconds, 1.0 / pose_hz)
    tc, tp = (t_cmd * 1e9).astype(np.int64), (t_pose * 1e9).astype(np.int64)
    pose = replay_recording(truth, tc, u, tp, x0)
    return Recording("synthetic", "/odom", tp, pose, "/cmd_vel", tc, u)


def test_a_synthetic_recording_is_recovered_exactly():
    truth = BURGER_INSTANT.replace(command_latency=0.05, wheel_limit=0.18, linear_scale=0.9, angular_scale=1.1)
    fields = ("command_latency", "wheel_limit", "linear_scale", "angular_scale")
    fit = identify(synthetic(truth), BURGER_INSTANT, fields)
    for f in fields:
        assert fit.values[f] == pytest.approx(getattr(truth, f), abs=1e-3), f
    assert fit.report["rms_error_m"] < 1e-4 < 0.01 < fit.report["baseline_rms_error_m"]
    # a field not fitted keeps the starting profile's value
    assert fit.profile.name == "burger-instant+fitted" and fit.profile.wheel_acceleration is None


def test_an_acceleration_limit_is_recovered_with_the_latency_it_trades_against():
    """Latency and a wheel acceleration limit both delay the response: their joint fit is looser
    (docs/identify.md, "Limits")."""
    truth = BURGER.replace(
        command_latency=0.05, wheel_limit=0.18, wheel_acceleration=1.5, linear_scale=0.9, angular_scale=1.1
    )
    fit = identify(synthetic(truth), BURGER)
    v = fit.values
    assert v["command_latency"] == pytest.approx(0.05, abs=0.012)
    assert v["wheel_acceleration"] == pytest.approx(1.5, rel=0.15)
    assert v["wheel_limit"] == pytest.approx(0.18, abs=0.002)
    assert v["linear_scale"] == pytest.approx(0.9, abs=0.005)
    assert v["angular_scale"] == pytest.approx(1.1, abs=0.005)
    assert fit.report["rms_error_m"] < 0.1 * fit.report["baseline_rms_error_m"]


def test_the_replay_of_a_rise_only_limiter_is_the_ramp_in_closed_form():
    """Gazebo's speed limiter (v rises at most 1 m/s^2, falls at once): commands at 20 Hz of
    0.1, then 0.22, then -0.15, then 0 m/s, straight. v(t) ramps up at 1 m/s^2 where the command
    rises (0.1 -> 0.22, and -0.15 -> 0) and jumps where it falls; x is its integral, computed here
    on a 10 us grid. The replay once dropped v to a later command at every step boundary that
    held fewer command edges than another step (1.45 m off on the identification drive)."""
    from controllers.profiles import IDEAL

    robot = IDEAL.replace(linear_acceleration=1.0)
    seg = [(0.1, 1.0), (0.22, 1.0), (-0.15, 1.0), (0.0, 1.0)]
    t_cmd = np.arange(0.0, 4.0, 0.05)
    u = np.array([[next(v for (v, _), k in zip(seg, range(4)) if tc < k + 1.0), 0.0] for tc in t_cmd])
    t_pose = np.arange(0.0, 4.0 + 1e-9, 1.0 / 30)
    x = replay_recording(robot, (t_cmd * 1e9).astype(np.int64), u, (t_pose * 1e9).astype(np.int64), (0.0, 0.0, 0.0))
    fine = np.arange(0.0, 4.0, 1e-5)
    target = np.array([0.1, 0.22, -0.15, 0.0])[np.minimum(fine.astype(int), 3)]
    v = np.empty_like(fine)
    now = 0.0
    for i, g in enumerate(target):
        now = min(g, now + 1e-5) if g > now else g
        v[i] = now
    x_ref = np.interp(t_pose, fine, np.cumsum(v) * 1e-5)
    assert np.max(np.abs(x[:, 0] - x_ref)) < 1e-3 and np.all(np.abs(x[:, 1:]) < 1e-12)
    assert x[-1, 0] == pytest.approx(x_ref[-1], abs=1e-3)


def test_commands_the_robot_does_not_answer_are_counted():
    """Commands below the driver's 0.01 truncation do not move the robot."""
    t = np.arange(0.0, 6.0, 0.05)
    u = np.where((t >= 2.0)[:, None] & (t < 4.0)[:, None], [0.005, 0.004], [0.1, 0.5])
    tc = (t * 1e9).astype(np.int64)
    tp = (np.arange(0.01, 6.0, 1 / 30) * 1e9).astype(np.int64)
    pose = replay_recording(BURGER_INSTANT, tc, u, tp, (0, 0, 0))
    fit = identify(Recording("synthetic", "/odom", tp, pose, "/cmd_vel", tc, u), BURGER_INSTANT, ("linear_scale",))
    r = fit.report
    assert 35 <= r["unmoved_commands"] <= 41 and r["unmoved_s"] == pytest.approx(2.0, abs=0.15)
    assert r["unmoved_explained"] == r["unmoved_commands"]


# --- bags written with rosbags (pure Python, no rclpy) ---------------------------------------

CUSTOM = "gazebo_msgs/msg/LinkStatesLike"
CUSTOM_DEF = "string[] name\nfloat64[] value\n"


def write_bag(folder, rec: Recording, stamped=True, unknown=True, poses=True, commands=True, log_offset=0):
    """rec as an MCAP rosbag2 (Odometry on /odom, Twist(Stamped) on /cmd_vel), plus a topic of a
    custom type the reader has no definition for. Messages are recorded at their stamp +
    ``log_offset`` ns (a Gazebo run: odometry stamped in simulated time, recorded in wall time)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(CUSTOM_DEF, CUSTOM))
    T = store.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    V3 = T["geometry_msgs/msg/Vector3"]
    Tw = T["geometry_msgs/msg/Twist"]

    def header(ns):
        return Header(stamp=Time(sec=int(ns // 10**9), nanosec=int(ns % 10**9)), frame_id="odom")

    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        if poses:
            c = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=store)
            for ns, (x, y, yaw) in zip(rec.t_pose, rec.pose):
                P = T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
                )
                msg = T["nav_msgs/msg/Odometry"](
                    header=header(ns),
                    child_frame_id="base",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=P, covariance=np.zeros(36)),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=Tw(linear=V3(x=0.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.0)), covariance=np.zeros(36)),
                )
                w.write(c, int(ns) + log_offset, store.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
        if commands:
            kind = "geometry_msgs/msg/TwistStamped" if stamped else "geometry_msgs/msg/Twist"
            c = w.add_connection("/cmd_vel", kind, typestore=store)
            for ns, (v, om) in zip(rec.t_cmd, rec.u):
                tw = Tw(linear=V3(x=v, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=om))
                msg = T[kind](header=header(ns), twist=tw) if stamped else tw
                w.write(c, int(ns) + log_offset, store.serialize_cdr(msg, kind))
        if unknown:
            c = w.add_connection("/gazebo/link_states", CUSTOM, typestore=store)
            for ns in rec.t_pose[::10]:
                w.write(c, int(ns) + log_offset, store.serialize_cdr(T[CUSTOM](name=["a"], value=np.array([1.0])), CUSTOM))


def _identify_json(args, capsys) -> dict:
    capsys.readouterr()
    assert main(["identify", *args, "--format", "json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.ros
def test_a_bare_mcap_with_an_unknown_type_is_read_and_fitted(tmp_path, capsys):
    truth = BURGER.replace(command_latency=0.04, linear_scale=0.92)
    rec = synthetic(truth, seed=1, seconds=12.0)
    write_bag(tmp_path / "bag", rec, stamped=False)  # Twist: no header, the recording times are used
    bare = tmp_path / "bare.mcap"
    shutil.copy(next((tmp_path / "bag").glob("*.mcap")), bare)
    out = tmp_path / "fitted.json"
    doc = _identify_json([str(bare), "--fit", "command_latency,linear_scale", "--out", str(out)], capsys)
    assert set(("profile", "rms_error_m", "max_error_m", "baseline_rms_error_m", "duration_s", "commands", "poses")) <= set(doc)
    assert doc["profile"]["schema"] == "lyapopt.robot/1" and doc["profile"]["name"] == "burger-clamp+fitted"
    assert doc["profile"]["command_latency"] == pytest.approx(0.04, abs=1e-3)
    assert doc["profile"]["linear_scale"] == pytest.approx(0.92, abs=1e-3)
    assert doc["commands"] == len(rec.t_cmd) and doc["poses"] == len(rec.t_pose)
    assert doc["recording"]["skipped"] == [["/gazebo/link_states", CUSTOM]]
    assert get_profile(str(out)).linear_scale == pytest.approx(0.92, abs=1e-3)
    # the folder reads the same; the table names the skipped topic
    assert main(["identify", str(tmp_path / "bag"), "--fit", "linear_scale", "--robot", str(out), "--plot", str(tmp_path / "p.png")]) == 0
    table = capsys.readouterr().out
    assert "linear_scale" in table and "/gazebo/link_states" in table and (tmp_path / "p.png").stat().st_size > 10_000


@pytest.mark.ros
def test_a_recording_without_commands_or_poses_is_one_line_exit_2(tmp_path, capsys):
    rec = synthetic(BURGER, seconds=3.0)
    write_bag(tmp_path / "nocmd", rec, commands=False)
    write_bag(tmp_path / "nopose", rec, poses=False)
    capsys.readouterr()
    assert main(["identify", str(tmp_path / "nocmd")]) == 2
    assert main(["identify", str(tmp_path / "nopose")]) == 2
    assert main(["identify", str(tmp_path / "nopose"), "--fit", "latency"]) == 2
    assert main(["compare", str(tmp_path / "nocmd")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 4
    assert "no commands" in err[0] and "Twist" in err[0]
    assert "no poses" in err[1] and "Odometry" in err[1]
    assert "--fit: unknown field 'latency'" in err[2]
    assert "no commands" in err[3]


def test_identify_recovers_a_simulated_robot_it_was_not_told(tmp_path, capsys):
    """The simulated robot's model (what lyapopt-tb3-sim steps, lyapopt_tb3.robot_model) as the
    box with a command latency of 0.03 s, a wheel limit of 0.18 m/s and a linear scale of 0.9, at
    250 steps/s, driven by a scripted publisher of varied commands (20 Hz, a new level every 0.5
    s); rosbags writes its odometry and the commands; identify starts from burger-clamp with
    instant wheels (the simulated box's wheels follow at once and clamp; no wheel quantum: it has
    none)."""
    from types import SimpleNamespace

    from lyapopt_tb3.inprocess import write_bag
    from lyapopt_tb3.robot_model import RobotModel

    from controllers.profiles import IDEAL

    box = IDEAL.replace(name="box", truncate=0.01).replace(max_linear=0.22, max_angular=2.84)
    robot = box.replace(name="box+fields", command_latency=0.03, wheel_limit=0.18, linear_scale=0.9)
    model = RobotModel(robot, (0.4, -1.0, 1.0), 250.0)
    t_cmd, u = _commands(seed=5, seconds=14.0)
    recording, k = SimpleNamespace(odom=[], cmd=[]), 0
    while model.sim_ns < 14.5e9:
        while k < len(t_cmd) and model.sim_ns >= round(t_cmd[k] * 1e9):
            model.command(u[k], model.sim_ns)
            recording.cmd.append((model.sim_ns, float(u[k, 0]), float(u[k, 1])))
            k += 1
        model.tick(model.sim_ns)
        recording.odom.append((model.sim_ns, *(float(v) for v in model.x), *model.u_applied))
    write_bag(recording, tmp_path / "bag", odom_topic="/t11/odom", cmd_topic="/t11/cmd_vel")
    mcap = str(next((tmp_path / "bag").glob("*.mcap")))
    fields = "command_latency,wheel_limit,linear_scale,angular_scale"
    # the clamping Burger with instant wheels: the simulated box clamps, it refuses nothing
    doc = _identify_json([mcap, "--robot", "burger-clamp", "--wheel-acceleration", "none", "--wheel-quantum", "0",
                          "--fit", fields], capsys)  # fmt: skip
    p = doc["profile"]
    # the model applies a command at its first 4 ms step 30 ms or more after it arrived: 32 ms
    # after commands on a 50 ms grid; identify's replay then is the model to rounding
    assert p["command_latency"] == pytest.approx(0.032, abs=1e-9)
    assert p["wheel_limit"] == pytest.approx(0.18, abs=1e-9)
    assert p["linear_scale"] == pytest.approx(0.9, abs=1e-9)
    assert p["angular_scale"] == pytest.approx(1.0, abs=1e-9)
    assert doc["rms_error_m"] < 1e-9 < doc["baseline_rms_error_m"]


def test_a_wheel_limit_below_every_published_command_is_found_from_below():
    """A node under burger publishes only commands inside the 0.2097 m/s diamond; a robot whose
    wheels stop at 0.18 m/s is found although the start (0.2097) clips nothing (the fit scans the
    limit below the largest commanded wheel speed)."""
    rng = np.random.default_rng(3)
    t_cmd = np.arange(0.0, 20.0, 0.05)
    k = (t_cmd / 0.5).astype(int)
    lv, la = rng.uniform(-0.1, 0.2, k.max() + 1), rng.uniform(-2.6, 2.6, k.max() + 1)
    u = np.stack([lv[k], la[k]], axis=1)
    wheel = np.abs(u[:, 0]) + 0.08 * np.abs(u[:, 1])
    u = u * np.minimum(1.0, BURGER.wheel_limit / wheel)[:, None]  # inside the diamond, as published
    truth = BURGER.replace(wheel_limit=0.18)
    t_pose = np.arange(0.02, 20.0, 1 / 30)
    tc, tp = (t_cmd * 1e9).astype(np.int64), (t_pose * 1e9).astype(np.int64)
    rec = Recording("synthetic", "/odom", tp, replay_recording(truth, tc, u, tp, (0.3, -0.2, 0.5)), "/cmd_vel", tc, u)
    fit = identify(rec, BURGER, ("wheel_limit", "linear_scale"))
    assert fit.values["wheel_limit"] == pytest.approx(0.18, abs=1e-3)
    assert fit.values["linear_scale"] == pytest.approx(1.0, abs=1e-3)


def test_a_recording_with_nan_is_refused_with_one_line():
    rec = synthetic(BURGER)
    pose = rec.pose.copy()
    pose[5, 0] = np.nan
    with pytest.raises(InputError, match="the recording has 1 poses with NaN or inf"):
        identify(rec._replace(pose=pose), BURGER)


# --- what a recording determines (docs/identify.md, "Determined or not") --------------------

# the robot of the identification drive's tests: its fields hidden from identify, which starts
# from burger (latency 0, wheel limit 0.2097, acceleration 1, scales 1)
# the identification drive in one process (test_identify_recovers_every_field_from_the_identification_
# drive_on_the_simulated_robot): the latency it fits (s) and its largest miss of the truth, in
# stated errors; docs/identify.md quotes both
DRIVE_FIT = {"command_latency": 0.02902, "worst_errors": 1.61}
HIDDEN = BURGER.replace(
    command_latency=0.03, wheel_limit=0.2, wheel_acceleration=0.8, linear_scale=0.95, angular_scale=1.04
)


def write_trial(path, rec: Recording) -> str:
    """``rec`` as a lyapopt-tb3 trial log (controllers.field.trial.TrialLog): a row per command and per
    pose, in time order, each with the pose and the command held then."""
    from controllers.field.trial import TrialLog

    log = TrialLog(str(path), {"pose_topic": rec.pose_topic, "cmd_topic": rec.cmd_topic})
    events = sorted([(int(t), 1, i) for i, t in enumerate(rec.t_pose)] + [(int(t), 0, i) for i, t in enumerate(rec.t_cmd)])
    x, u = rec.pose[0], (0.0, 0.0)
    nan3 = (math.nan,) * 3
    for t, kind, i in events:
        if kind:
            x = rec.pose[i]
        else:
            u = tuple(rec.u[i])
        log.row(t * 1e-9, t * 1e-9, "pose" if kind else "timer", "run", x, nan3, u, u, math.nan, 0.0)
    log.close()
    return str(path)


def drive_recording(segments, truth=HIDDEN, seed=0, noise=0.0, pose_hz=50.0):
    """The open-loop commands of drive segments (controllers.field.excitation) back to back at 50 Hz,
    replayed through ``truth``; poses with Gaussian noise (m; a fifth of it in rad on the heading)."""
    from controllers.field import excitation

    plan = excitation.Plan(tuple(segments), 1.0, 0.05, (0.0,) * len(segments), 0.22, 2.84)
    t, u = excitation.commands(plan, 0.02)
    tp = np.arange(0.01, t[-1] + 1.0, 1.0 / pose_hz)
    tc, tpn = (t * 1e9).astype(np.int64), (tp * 1e9).astype(np.int64)
    pose = np.array(replay_recording(truth, tc, u, tpn, (0.2, -0.1, 0.3)))
    rng = np.random.default_rng(seed)
    pose[:, :2] += rng.normal(0.0, noise, pose[:, :2].shape)
    pose[:, 2] += rng.normal(0.0, noise / 5, len(pose))
    return Recording("synthetic", "/odom", tpn, pose, "/cmd_vel", tc, u)


def _strict_json(text: str) -> dict:
    def refuse(name):
        raise AssertionError(f"{name} in identify's JSON")

    return json.loads(text, parse_constant=refuse)


def test_a_recording_where_the_robot_never_moves_is_refused_in_one_line(tmp_path, capsys):
    """Twist (0, 0.3) sent 101 times, the pose constant: exit 2, one line that says why."""
    t = (np.arange(101) * 0.05 * 1e9).astype(np.int64)
    tp = (np.arange(0.01, 5.0, 1 / 30) * 1e9).astype(np.int64)
    rec = Recording("synthetic", "/odom", tp, np.tile([0.4, -1.0, 1.0], (len(tp), 1)), "/cmd_vel", t, np.tile([0.0, 0.3], (101, 1)))
    path = write_trial(tmp_path / "still.csv", rec)
    capsys.readouterr()
    assert main(["identify", path]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err.splitlines()
    assert len(err) == 1 and "shows no motion" in err[0] and "the commands ask for motion during 5.00 s" in err[0], err
    assert "nothing to identify" in err[0]


def test_a_recording_that_only_turns_keeps_the_linear_fields_at_the_start(tmp_path, capsys):
    """In-place turns only (the drive's turn segment, three times, 1 mm of noise): the linear
    scale is unobservable and keeps burger's 1.0 (JSON, table and one warning line); the other
    fields are recovered and their stated errors cover the truth."""
    from controllers.field import excitation

    turns = [s for s in excitation.plan(0.5, 40.0).segments if s.name == "turns"]
    rec = drive_recording(turns * 3, seed=3, noise=0.001)
    path = write_trial(tmp_path / "turns.csv", rec)
    capsys.readouterr()
    assert main(["identify", path, "--format", "json"]) == 0
    captured = capsys.readouterr()
    doc = _strict_json(captured.out)
    assert list(doc["unobservable"]) == ["linear_scale"] and "no linear motion" in doc["unobservable"]["linear_scale"]
    assert doc["kept"] == {"linear_scale": 1.0} and doc["profile"]["linear_scale"] == 1.0
    assert "linear_scale" not in doc["fitted"] and "linear_scale" not in doc["stderr"]
    warnings = captured.err.splitlines()
    assert warnings == [
        "lyapopt: warning: identify: linear_scale is not determined (no linear motion: the commands ask for it "
        "during 0.00 s (needs 0.5 s)): kept at 1 of burger-clamp"
    ]
    for f in ("command_latency", "wheel_limit", "wheel_acceleration", "angular_scale"):
        truth, got, err = getattr(HIDDEN, f), doc["fitted"][f], doc["stderr"][f]
        assert 0 < err and abs(got - truth) <= 3 * err, (f, got, err)
        assert abs(got - truth) <= (0.005 if f == "command_latency" else 0.1 * truth), f
    assert main(["identify", path, "--fit", "linear_scale,angular_scale"]) == 0
    table = capsys.readouterr().out
    assert "linear_scale" in table and "kept" in table and "unobservable (written as the recording supports):" in table
    assert "linear_scale: no linear motion" in table and "kept at 1 of burger-clamp" in table


def test_a_wheel_limit_no_command_reaches_is_not_determined():
    """A dry run: the simulated robot's box (no wheel limit, no acceleration limit) driven by
    commands inside burger's wheel diamond: the limit and the acceleration are unobservable (their
    standard error was 0 once); the limit keeps burger's value (no wheel was seen faster, and it
    replays as well as none), the acceleration is written as none, which replays the box's
    instant wheels better than burger's 1 m/s^2 (docs/identify.md, "What is written"); latency
    and scales are recovered, the latency's stated error at least the replay's step / sqrt 12."""
    rng = np.random.default_rng(4)
    t_cmd = np.arange(0.0, 16.0, 0.05)
    k = (t_cmd / 0.5).astype(int)
    u = np.stack([rng.uniform(-0.1, 0.2, k.max() + 1)[k], rng.uniform(-2.6, 2.6, k.max() + 1)[k]], axis=1)
    u = u * np.minimum(1.0, BURGER.wheel_limit / (np.abs(u[:, 0]) + 0.08 * np.abs(u[:, 1])))[:, None]
    box = BURGER.replace(wheel_limit=None, wheel_quantum=0.0, wheel_acceleration=None, command_latency=0.02)
    tp = (np.arange(0.02, 16.0, 1 / 30) * 1e9).astype(np.int64)
    tc = (t_cmd * 1e9).astype(np.int64)
    rec = Recording("synthetic", "/odom", tp, replay_recording(box, tc, u, tp, (0.3, -0.2, 0.5)), "/cmd_vel", tc, u)
    start = BURGER.replace(wheel_quantum=0.0)  # the box has none (a quantum it lacks biases the scales 0.2 %)
    fit = identify(rec, start)
    assert set(fit.unobservable) == {"wheel_limit", "wheel_acceleration"}, fit.unobservable
    assert "no command asks a wheel for more than the fitted" in fit.unobservable["wheel_limit"]
    assert fit.profile.wheel_limit == BURGER.wheel_limit and fit.profile.wheel_acceleration is None
    assert fit.report["written"]["wheel_limit"]["from"] == "start" and fit.report["kept"] == {"wheel_limit": BURGER.wheel_limit}
    assert fit.report["written"]["wheel_acceleration"]["from"] == "none"
    for f, truth in (("command_latency", 0.02), ("linear_scale", 1.0), ("angular_scale", 1.0)):
        assert fit.values[f] == pytest.approx(truth, abs=1e-3), f
        if f == "command_latency":  # the replay's time resolution, 4 ms / sqrt 12, and nothing else here
            assert fit.stderr[f] == pytest.approx(0.004 / math.sqrt(12), rel=0.01), f
        else:
            assert 0 < fit.stderr[f] < 1e-3, f  # noise-free: tiny, never 0


def test_stated_errors_cover_fits_over_re_noised_copies():
    """The drive at half length, three copies with 1 mm (and 0.2 mrad... 0.2 x) of fresh noise:
    every field determined, within 10 % (the latency 5 ms) of the truth, and within three stated
    errors of it in every copy (docs/identify.md has the spread over more copies)."""
    from controllers.field import excitation

    segments = excitation.plan(0.5, 18.0).segments
    for seed in range(3):
        fit = identify(drive_recording(segments, seed=seed, noise=0.001), BURGER)
        assert not fit.unobservable, fit.unobservable
        for f, got in fit.values.items():
            truth, err = getattr(HIDDEN, f), fit.stderr[f]
            assert abs(got - truth) <= 3 * err, (seed, f, got, err)
            assert abs(got - truth) <= (0.005 if f == "command_latency" else 0.1 * truth), (seed, f, got)


def test_identify_recovers_every_field_from_the_identification_drive_on_the_simulated_robot(tmp_path, capsys):
    """The identification drive's loop (what lyapopt-tb3-excite runs) drives the simulated robot's
    model (what lyapopt-tb3-sim runs: burger-clamp, the clamping model identify fits, with the
    HIDDEN fields: latency 0.03 s, wheel limit 0.2 m/s, acceleration 0.8 m/s^2, scales 0.95 and
    1.04; 500 steps/s) in one process on a simulated clock (lyapopt_tb3.inprocess), through the
    drive at its shortest (18 s of segments); identify, started from burger, reads the drive's
    trial log: every field determined, within 10 % of the truth (the latency within 5 ms of 0.03
    s), the drive within its radius, and the stated errors cover the truth (3 errors). In one
    process a command reaches the robot when it is published and a pose the node when it is
    stamped: the loop's latency is the robot's own."""
    from lyapopt_tb3.drive_loop import resolve
    from lyapopt_tb3.inprocess import Run

    hidden = {f: getattr(HIDDEN, f) for f in ("command_latency", "wheel_limit", "wheel_acceleration", "linear_scale", "angular_scale")}
    robot = get_profile("burger-clamp").replace(name="burger-clamp+hidden", **hidden)
    config = resolve({"duration": 18.0, "radius": 0.5, "pose_source": "odom", "stamped": True, "log_dir": str(tmp_path)})
    run = Run(config, robot, (0.4, -1.0, 1.0), rate_hz=500.0)
    assert run.advance(60.0, until=lambda r: bool(r.loop.finished)), run.text()[-3000:]
    run.finish("the run's time is up")
    (csv,) = tmp_path.glob("trial-*.csv")
    summary = json.loads(csv.with_suffix(".json").read_text())
    assert summary["ended"] == "the drive is done" and not summary["safety_stop"]
    assert summary["max_distance_m"] <= 0.5 and summary["plan"]["duration_s"] == pytest.approx(18.0)
    doc = _identify_json([str(csv)], capsys)
    assert doc["unobservable"] == {}
    for f, truth in hidden.items():
        got, err = doc["fitted"][f], doc["stderr"][f]
        print(f"{f}: truth {truth:g}, fitted {got:.5g} +- {err:.2g} ({(got - truth) / err:+.2f} errors)")
        assert abs(got - truth) <= (0.005 if f == "command_latency" else 0.1 * truth), f
        assert abs(got - truth) <= 3 * err, f
    # DRIVE_FIT: the latency fitted, the largest miss in stated errors
    assert round(doc["fitted"]["command_latency"], 5) == DRIVE_FIT["command_latency"]
    assert round(max(abs(doc["fitted"][f] - t) / doc["stderr"][f] for f, t in hidden.items()), 2) == DRIVE_FIT["worst_errors"]
    assert doc["profile"]["name"] == "burger-clamp+fitted" and doc["rms_error_m"] < 0.1 * doc["baseline_rms_error_m"]

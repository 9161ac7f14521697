"""``lyapopt identify`` writes what the data support (docs/identify.md, "What is written"): a
robot faster than the start's limits, fields that trade exactly, the fit's values where the
start's replay worse, the latency's timing terms, and a folder of trials."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

import controllers.field.identify as identify_module
from controllers.field.identify import identify, replay_recording
from controllers.field.recordings import Recording
from controllers.profiles import BURGER, BURGER_CLAMP, IDEAL
from lyapopt_cli import main


def _held(levels, hold: float, period: float = 0.05):
    """Commands every ``period`` s holding each (u1, u2) of ``levels`` for ``hold`` s."""
    t = np.arange(0.0, len(levels) * hold, period)
    return t, np.asarray(levels, float)[np.minimum((t / hold).astype(int), len(levels) - 1)]


def _recording(truth, t_cmd, u, pose_hz=30.0, x0=(0.3, -0.2, 0.5), step=0.004, t_apply=None, pose_delay=None):
    """Poses of ``truth`` driven by the commands (each acting from ``t_apply`` where given, else its
    stamp), taken at ``pose_hz`` and stamped ``pose_delay(n)`` s later (default at once)."""
    t_pose = np.arange(0.02, t_cmd[-1] + 0.5, 1.0 / pose_hz)
    tc = np.round((t_cmd if t_apply is None else t_apply) * 1e9).astype(np.int64)
    tp = np.round(t_pose * 1e9).astype(np.int64)
    pose = replay_recording(truth, tc, u, tp, x0, step=step)
    stamps = tp if pose_delay is None else np.round((t_pose + pose_delay(len(t_pose))) * 1e9).astype(np.int64)
    return Recording("synthetic", "/odom", stamps, pose, "/cmd_vel", np.round(t_cmd * 1e9).astype(np.int64), u)


# a Gazebo TurtleBot3 without the firmware's clamp (controllers.profiles.GAZEBO's wheels, with a
# latency): teleop-like levels up to 0.6 m/s straight and turning, every fourth at 0.6 m/s
FAST = IDEAL.replace(name="fast", command_latency=0.03)


def _fast_commands(seed: int = 0, seconds: float = 16.0):
    rng = np.random.default_rng(seed)
    n = int(seconds / 0.5)
    levels = np.stack([rng.choice(np.arange(-0.1, 0.61, 0.05), n), rng.choice(np.arange(-2.5, 2.51, 0.25), n)], axis=1)
    levels[::4, 0] = 0.6
    return _held(np.round(levels, 2), 0.5)


@pytest.fixture(scope="module")
def fast_recording():
    t, u = _fast_commands()
    return _recording(FAST, t, u)


def test_a_robot_faster_than_the_start_s_wheel_limit_is_written_as_seen(fast_recording):
    """The "done when" case of issue 30: a robot seen at 0.6 m/s, identify from burger-clamp
    (wheels clamped at 0.2097 m/s). The limit and the acceleration are not determined (no command
    reaches the fitted limit; the wheels never ramp): the limit is written as none or at least
    what the robot did, never burger's, and the written profile replays the recording within 1.5
    times the fit's own window error (it replayed at 200 mm for the fit's 1.4 mm before)."""
    fit = identify(fast_recording, BURGER_CLAMP)
    r = fit.report
    assert set(fit.unobservable) == {"wheel_limit", "wheel_acceleration"}, fit.unobservable
    limit = fit.profile.wheel_limit
    assert limit is None or limit >= 0.6 - 0.005, limit
    assert r["written"]["wheel_limit"]["from"] in ("seen", "none") and "wheel_limit" not in r["kept"]
    assert fit.profile.wheel_acceleration is None and r["written"]["wheel_acceleration"]["from"] == "none"
    assert r["profile_fit_rms_error_m"] <= 1.5 * r["fit_rms_error_m"], (r["profile_fit_rms_error_m"], r["fit_rms_error_m"])
    assert r["fit_rms_error_m"] < 0.005 and r["baseline_rms_error_m"] > 0.1  # burger-clamp replays it at 0.2 m
    assert r["rms_error_m"] < 0.02 * r["baseline_rms_error_m"]
    assert fit.values["command_latency"] == pytest.approx(0.03, abs=0.002)
    assert r["contradicted"] == {}  # burger-clamp has no firmware path


def test_a_robot_beyond_burger_s_firmware_limits_does_not_run_its_firmware(fast_recording, tmp_path, capsys):
    """From burger (the ROS 2 firmware: v constrained to 0.2108 m/s, a goal beyond 0.2097 m/s
    refused): the limits the recorded robot exceeds are dropped and listed, with one warning line;
    the fit then finds the latency and the scales, and the written profile replays as the fit."""
    from test_identify import write_trial

    path = write_trial(tmp_path / "trial-20260101-120000.csv", fast_recording)
    capsys.readouterr()
    assert main(["identify", path, "--robot", "burger", "--format", "json", "--out", str(tmp_path / "r.json")]) == 0
    captured = capsys.readouterr()
    import json

    doc = json.loads(captured.out)
    assert set(doc["contradicted"]) == {"body_max_linear", "servo_limit"}, doc["contradicted"]
    assert doc["dropped"] == {"body_max_linear": BURGER.body_max_linear, "servo_limit": BURGER.servo_limit}
    p = doc["profile"]
    assert p["body_max_linear"] is None and p["servo_limit"] is None
    assert p["body_max_angular"] == BURGER.body_max_angular  # 2.5 rad/s commanded: not exceeded
    assert p["wheel_limit"] is None or p["wheel_limit"] >= 0.6 - 0.005
    assert doc["fitted"]["command_latency"] == pytest.approx(0.03, abs=0.003)
    assert doc["profile_fit_rms_error_m"] <= 1.5 * doc["fit_rms_error_m"]
    lines = captured.err.splitlines()
    firmware = [line for line in lines if "does not run the firmware path of burger" in line]
    assert len(firmware) == 1 and "dropped body_max_linear, servo_limit (written as none)" in firmware[0], lines
    assert all(line.startswith("lyapopt: warning: identify: ") for line in lines), lines


def test_fields_that_trade_exactly_are_written_together():
    """Every straight run beyond the wheel limit (both wheels clamped), every turn below it: only
    the product wheel_limit x linear_scale shows (0.2 x 0.95). Both are not determined alone; they
    are written at the fit's values, a determined combination (burger's 0.2097 and 1 replayed at
    the top speed 0.2097 for 0.19 before), and the report names the trade."""
    seg = [(0.3, 0.0), (0.0, 0.0), (0.0, 1.0), (-0.3, 0.0), (0.0, -1.5), (0.3, 0.0)] * 2 + [(0.0, 0.0)]
    t, u = _held(seg, 1.0)
    truth = IDEAL.replace(wheel_limit=0.2, linear_scale=0.95, angular_scale=1.04, command_latency=0.03)
    start = BURGER_CLAMP.replace(wheel_quantum=0.0, truncate=0.0, wheel_acceleration=None)
    fit = identify(_recording(truth, t, u), start, ("command_latency", "wheel_limit", "linear_scale", "angular_scale"))
    r = fit.report
    assert set(fit.unobservable) == {"wheel_limit", "linear_scale"}, fit.unobservable
    assert all("trades exactly against" in why for why in fit.unobservable.values())
    assert {f: w["from"] for f, w in r["written"].items()} == {"wheel_limit": "combined", "linear_scale": "combined"}
    assert fit.profile.wheel_limit * fit.profile.linear_scale == pytest.approx(0.19, rel=1e-4)
    (combined,) = r["combined"]
    assert combined["trade"]["wheel_limit"] == 1.0 and combined["trade"]["linear_scale"] == pytest.approx(-1.0, abs=1e-3)
    assert r["profile_fit_rms_error_m"] <= 1.5 * r["fit_rms_error_m"] + 1e-9 and r["rms_error_m"] < 1e-4
    assert fit.values["angular_scale"] == pytest.approx(1.04, abs=1e-4)


def test_a_field_whose_start_replays_worse_takes_the_fit_s_value(monkeypatch):
    """A latency the recording determines less precisely than asked (the precision round's
    threshold lowered to 1 ns here) is not determined; burger's 0 s replays the recording far
    worse than 1.5 times the fit's window error, so the fit's value (0.05 s) is written."""
    monkeypatch.setattr(identify_module, "LATENCY_ERROR", 1e-9)
    rng = np.random.default_rng(0)
    t, u = _held(np.stack([rng.uniform(-0.05, 0.2, 24), rng.uniform(-2.0, 2.0, 24)], axis=1), 0.5)
    truth = IDEAL.replace(command_latency=0.05, linear_scale=0.9)
    fit = identify(_recording(truth, t, u), IDEAL, ("command_latency", "linear_scale", "angular_scale"))
    r = fit.report
    assert list(fit.unobservable) == ["command_latency"] and "is more than" in fit.unobservable["command_latency"]
    w = r["written"]["command_latency"]
    assert w["from"] == "fit" and w["value"] == pytest.approx(0.05, abs=1e-4) and "written at the fit's 0.05" in w["note"]
    assert fit.profile.command_latency == w["value"] and r["kept"] == {}
    assert r["profile_fit_rms_error_m"] <= 1.5 * r["fit_rms_error_m"] + 1e-9
    # the written profile's window error as the fit measures it is the fit's own for the fit's values
    assert r["profile_fit_rms_error_m"] == pytest.approx(r["fit_rms_error_m"], rel=1e-3, abs=1e-9)


def test_the_latency_s_stated_error_includes_the_replay_s_resolution_and_the_pose_jitter():
    """A simulated robot that acts on each command at its next 2 ms tick after the 40 ms latency,
    poses taken every 10th tick and stamped on arrival 0 to 3 ms later (uniform): the loop's
    latency is 40 ms plus both mean delays. The statistical errors alone (the windows' sandwich,
    jackknife, Gauss-Newton) put it 3 errors off; the stated error adds in quadrature the
    replay's step / sqrt 12 and the pose stamps' jitter (3 ms / sqrt 12) the recording shows."""
    rng = np.random.default_rng(2)
    t, u = _held(np.stack([rng.uniform(-0.05, 0.2, 32), rng.uniform(-2.0, 2.0, 32)], axis=1), 0.5)
    t = t + 0.0173
    applied = np.ceil((t + 0.04) / 0.002) * 0.002
    delays = []

    def delay(n):
        delays.append(rng.uniform(0.0, 0.003, n))
        return delays[-1]

    rec = _recording(IDEAL.replace(linear_scale=0.95), t, u, pose_hz=50.0, step=0.0005, t_apply=applied, pose_delay=delay)
    loop = 0.04 + float(np.mean(applied - t - 0.04)) + float(np.mean(delays[0]))
    fit = identify(rec, IDEAL, ("command_latency", "linear_scale", "angular_scale"))
    e = fit.report["errors"]["command_latency"]
    timing = fit.report["timing"]
    assert timing["resolution_s"] == pytest.approx(0.004 / math.sqrt(12)) and timing["command_jitter_s"] == 0.0
    assert timing["pose_jitter_s"] == pytest.approx(0.003 / math.sqrt(12), rel=0.1)
    statistical = max(e["gauss_newton"], e["windows"], e["jackknife"])
    stated = fit.stderr["command_latency"]
    assert stated == pytest.approx(math.hypot(statistical, e["resolution"], e["jitter"]), rel=1e-9)
    got = fit.values["command_latency"]
    print(f"latency {got:.5f} for the loop's {loop:.5f}: {(got - loop) / statistical:+.2f} statistical errors, "
          f"{(got - loop) / stated:+.2f} stated ({stated:.5f})")  # fmt: skip
    assert abs(got - loop) <= 2 * stated


def test_a_folder_of_trials_reads_its_newest(tmp_path, capsys):
    """identify FOLDER takes the newest trial (by the stamp in its name, then new_paths's number,
    then mtime) and names it on stderr in one line; a folder with no trial is one line naming it,
    exit 2."""
    from test_identify import write_trial

    t, u = _held([(0.1, 0.5), (0.15, -0.8), (0.0, 1.0), (0.12, 0.0)] * 3, 0.5)
    rec = _recording(BURGER_CLAMP.replace(command_latency=0.02), t, u)
    for name in ("trial-20260101-120000.csv", "trial-20260101-120000-1.csv", "trial-20251231-235959.csv", "trial-x.csv"):
        write_trial(tmp_path / name, rec)
    os.utime(tmp_path / "trial-x.csv")  # the newest by mtime, but with no stamp in its name
    (tmp_path / "notes.txt").write_text("not a trial")
    capsys.readouterr()
    assert main(["identify", str(tmp_path), "--fit", "command_latency,linear_scale", "--format", "json"]) == 0
    captured = capsys.readouterr()
    import json

    doc = json.loads(captured.out)
    assert doc["recording"]["path"] == str(tmp_path / "trial-20260101-120000-1.csv")
    took = [line for line in captured.err.splitlines() if "newest of its" in line]
    newest = tmp_path / "trial-20260101-120000-1.csv"
    assert took == [f"lyapopt identify: {tmp_path}: the newest of its 4 trials, {newest}"]
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("not a trial")
    assert main(["identify", str(empty)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and str(empty) in err[0] and "no trial-*.csv in this folder" in err[0], err


"""The MuJoCo Burger (controllers/physics/, docs/physics-plant.md): the servo follows the
firmware's wheel commands, the base moves as they imply, the published start converges, bad inputs
are refused."""

import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("mujoco")

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from controllers import physics  # noqa: E402
from controllers.presets import get_preset  # noqa: E402
from controllers.profiles import BURGER, BURGER_CLAMP, BURGER_ROS1, VELOCITY_CONSTANT  # noqa: E402
from controllers.robot import from_wheels, motor_tick, servo_goals, wheel_commands  # noqa: E402
from lyapopt import vfile  # noqa: E402
from lyapopt.errors import InputError  # noqa: E402

SETTLED = 0.5  # s: the mean over the last 0.5 s of a 1.5 s hold (the servo settles in ~0.1 s)


def _steady(u, duration=1.5, firmware=BURGER):
    held = physics.hold_command(u, duration, firmware=firmware)
    last = held.t > duration - SETTLED
    return held, held.wheels[last].mean(axis=0)


def _rolling_tolerance() -> float:
    """|v / v_commanded - 1| allowed: the resting penetration of the tyre (the rolling radius lies
    between the axle height and 0.033 m) plus 2 %, twice the slip measured in the model (the base
    runs 0.94 % slower than its wheels straight and 1.0 % turning in place: the tyres creep under
    the soft friction cone while the body rocks on them, docs/physics-plant.md, "Findings")."""
    model, (qpos, _) = physics.burger_model()
    return (physics.WHEEL_RADIUS - qpos[2]) / physics.WHEEL_RADIUS + 0.02


def test_steady_wheel_speed_is_the_commanded_one_below_the_clamp():
    held, wheels = _steady((0.1, 0.0))
    expected = np.asarray(wheel_commands(np.array([0.1, 0.0]), BURGER))
    np.testing.assert_allclose(held.commanded, expected)
    np.testing.assert_allclose(wheels, expected, rtol=1e-3)


def test_steady_wheel_speed_is_clamped_at_the_firmware_limit_above_it():
    """The former model's clamp (burger-clamp: every goal clamped to 265 units, none refused)."""
    _, wheels = _steady((0.3, 0.0), firmware=BURGER_CLAMP)
    np.testing.assert_allclose(wheels, BURGER_CLAMP.wheel_limit, rtol=2e-3)  # the body rocks at this speed
    assert physics.XL430_12V.no_load_speed * physics.WHEEL_RADIUS > BURGER_CLAMP.wheel_limit  # not the servo's


def test_straight_command_drives_the_base_straight_at_its_speed():
    held, _ = _steady((0.1, 0.0))
    last = held.t > held.t[-1] - SETTLED
    dt = held.t[last][-1] - held.t[last][0]
    moved = held.pose[last][-1] - held.pose[last][0]
    v_cmd = float(np.asarray(from_wheels(*wheel_commands(np.array([0.1, 0.0]), BURGER), BURGER.separation))[0])
    assert abs(moved[0] / dt / v_cmd - 1) < _rolling_tolerance()
    assert abs(moved[2]) / dt < 1e-3  # rad/s: straight
    assert abs(held.pose[-1, 1]) < 1e-3  # m of lateral drift after 1.5 s


def test_turn_in_place_command_turns_at_its_rate():
    held, wheels = _steady((0.0, 1.0))
    commanded = np.asarray(wheel_commands(np.array([0.0, 1.0]), BURGER))
    np.testing.assert_allclose(wheels, commanded, rtol=1e-3)
    last = held.t > held.t[-1] - SETTLED
    dt = held.t[last][-1] - held.t[last][0]
    rate = (held.pose[last][-1, 2] - held.pose[last][0, 2]) / dt
    omega_cmd = float(np.asarray(from_wheels(commanded[0], commanded[1], BURGER.separation))[1])
    assert abs(rate / omega_cmd - 1) < _rolling_tolerance()
    assert np.hypot(*held.pose[-1, :2]) < 2e-3  # m: in place


def _tuned(batch=1):
    return physics.vfile_law(vfile.load("examples/tuned.json"), batch, 60.0)


def test_published_start_converges_with_the_tuned_controller():
    controller, params = _tuned()
    x0 = np.array([get_preset("P1").x0])
    metrics, traj = physics.simulate_physics(controller, params, x0, 60.0, log=True)
    assert np.isfinite(metrics["t_conv"][0]) and metrics["t_conv"][0] < 15.0
    assert metrics["stopped"][0]
    assert metrics["final_error"][0] <= controller.tol_position
    assert metrics["final_heading"][0] <= controller.tol_heading
    assert traj["x"].shape[0] == 1 and traj["x"].shape[2] == 3
    np.testing.assert_allclose(traj["x"][0, 0], x0[0], atol=1e-9)


@pytest.mark.parametrize(
    "change, field",
    [
        (dict(x0=np.zeros((2,))), "x0"),
        (dict(x0=np.zeros((1, 2))), "x0"),
        (dict(horizon=0.0), "horizon"),
        (dict(horizon=-1.0), "horizon"),
        (dict(timestep=3e-4), "timestep"),
        (dict(command_delay=-1), "command_delay"),
        (dict(pose_noise=-0.1), "pose_noise"),
        (dict(x0=np.zeros((2, 3))), "params"),
    ],
)
def test_bad_inputs_name_the_field(change, field):
    controller, params = _tuned()
    kw = dict(x0=np.zeros((1, 3)), horizon=1.0) | change
    with pytest.raises(InputError, match=field):
        physics.simulate_physics(controller, params, **kw)


def test_a_non_finite_command_raises():
    controller, params = _tuned()
    bad = params._replace(gains=params.gains._replace(gamma=np.array([np.nan])))
    with pytest.raises(FloatingPointError, match="non-finite"):
        physics.simulate_physics(controller, bad, np.array([[0.3, 0.2, 0.0]]), 0.1)


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--controller", "astolfi"], "--plant mujoco: runs the gradient law"),
        (["--pose-rate-hz", "20"], "--pose-rate-hz is not supported"),
        (["--wheel-time-constant", "0.1"], "--wheel-time-constant is not supported"),
        (["--wheel-acceleration", "1.0"], "--wheel-acceleration is not supported"),
    ],
)
def test_the_command_line_refuses_what_the_physics_plant_does_not_model(capsys, flags, message):
    from lyapopt_cli import main

    assert main(["simulate", "--plant", "mujoco", "--mode", "sampling", *flags]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err


# --- the ROS 2 firmware's path in front of the servos (controllers/physics/, controllers/servo.py) ---


@pytest.mark.parametrize("u", [(0.0, 2.84), (0.3, 0.0)])
def test_goals_the_servo_refuses_do_not_move_the_burger(u):
    """(0, 2.84) and (0.3, 0) become goals of 266 units on both wheels (the body constraint's
    2.635 rad/s and 0.2108 m/s), beyond the Velocity Limit of 265: each servo keeps its goal 0."""
    held = physics.hold_command(u, 0.5)
    assert np.all(np.abs(held.commanded) * VELOCITY_CONSTANT > BURGER.servo_limit * VELOCITY_CONSTANT)
    np.testing.assert_array_equal(held.goals, 0.0)
    assert np.abs(held.pose).max() < 1e-6 and np.abs(held.wheels).max() < 1e-6


def test_a_refused_right_wheel_turns_the_burger_clockwise():
    """(0.2, 0.2): the right wheel's goal (272 units) is refused, the left's (232) accepted: the
    Burger pivots clockwise about its right wheel."""
    held, wheels = _steady((0.2, 0.2))
    np.testing.assert_array_equal(held.goals[-1], [0.0, held.commanded[1]])
    assert np.rint(held.commanded * VELOCITY_CONSTANT).tolist() == [272, 232]
    assert abs(wheels[0]) < 1e-3 and abs(wheels[1] / held.commanded[1] - 1) < 1e-3
    last = held.t > held.t[-1] - SETTLED
    rate = (held.pose[last][-1, 2] - held.pose[last][0, 2]) / (held.t[last][-1] - held.t[last][0])
    expected = -held.commanded[1] / BURGER.separation  # rad/s, about the right wheel
    assert rate < 0 and abs(rate / expected - 1) < _rolling_tolerance()


def test_an_accepted_arc_is_driven_at_its_rates():
    held, wheels = _steady((0.1, 1.0))
    np.testing.assert_array_equal(held.goals[-1], held.commanded)
    np.testing.assert_allclose(wheels, held.commanded, rtol=2e-3)
    v_cmd, w_cmd = np.asarray(from_wheels(*held.commanded, BURGER.separation))
    last = held.t > held.t[-1] - SETTLED
    dt = held.t[last][-1] - held.t[last][0]
    rate = (held.pose[last][-1, 2] - held.pose[last][0, 2]) / dt
    speed = np.hypot(*(held.pose[last][-1, :2] - held.pose[last][0, :2])) / dt  # chord: 0.03 % short
    assert abs(rate / w_cmd - 1) < _rolling_tolerance() and abs(speed / v_cmd - 1) < _rolling_tolerance()


def test_the_ros1_firmware_clamps_what_the_ros2_servo_refuses():
    """burger-ros1: (0.3, 0) is clamped to 265 units a wheel, which the servo accepts."""
    held, wheels = _steady((0.3, 0.0), firmware=BURGER_ROS1)
    np.testing.assert_allclose(held.goals[-1], BURGER_ROS1.wheel_limit)
    np.testing.assert_allclose(wheels, BURGER_ROS1.wheel_limit, rtol=2e-3)  # the body rocks at this speed
    assert held.pose[-1, 0] > 0.2 and abs(held.pose[-1, 1]) < 1e-3


def test_goals_change_only_at_the_motor_loop_ticks():
    """Commands received every 5.5 ms, drawn from three, on the 50 Hz loop at phase 13.7 ms: the
    servos' goals change only in steps where motor_tick says the loop ticks, and then to the
    latest command's goals less those refused ((0.3, 0) is refused: the previous goals stay)."""
    robot = physics.Burger(firmware=BURGER, phase=0.0137)
    dt, commands = robot.timestep, [(0.1, 0.5), (0.05, -1.0), (0.3, 0.0)]
    draws = np.random.default_rng(1).integers(0, 3, 40)
    before, latest, changes, ticks = robot.goals, None, 0, 0
    for k in range(400):
        if k % 11 == 0:
            latest = robot.command(commands[draws[k // 11]])
        robot.step()
        tick = bool(motor_tick(k * dt, dt, 0.0137, BURGER))
        expected = np.asarray(servo_goals(jnp.asarray(latest), jnp.asarray(before), BURGER)) if tick else before
        np.testing.assert_array_equal(robot.goals, expected, err_msg=f"step {k}")
        changes += bool(np.any(robot.goals != before))
        ticks += tick
        before = robot.goals
    assert ticks == 10 and changes >= 3, (ticks, changes)


def test_the_batchs_goals_change_at_each_runs_own_ticks():
    """The closed loop's servos (controllers.servo.Wheels, B runs with drawn phases): a goal moves
    only in the physics steps where motor_tick ticks for that run's phase."""
    from controllers.servo import Wheels

    phase = physics.motor_phases(BURGER.replace(motor_phase=None), 3, seed=0)
    wheels, dt = Wheels(physics.XL430_12V, BURGER, phase, np.zeros(2)), 5e-4
    before = wheels.goals.copy()
    for k in range(200):
        if k % 30 == 0:
            wheels.receive(np.asarray(wheel_commands(jnp.array([[0.05 + 0.01 * k / 30] * 3, [0.0] * 3]), BURGER)))
        tick = np.asarray(motor_tick(k * dt, dt, jnp.asarray(phase), BURGER))
        np.testing.assert_array_equal(wheels.send(k * dt, dt), tick)
        np.testing.assert_array_equal(wheels.goals[:, ~tick], before[:, ~tick])
        np.testing.assert_array_equal(wheels.goals[:, tick], wheels.pending[:, tick])
        before = wheels.goals.copy()


def test_a_motor_phase_of_none_is_drawn_per_run_from_the_seed():
    drawn = BURGER.replace(motor_phase=None)
    a, b = physics.motor_phases(drawn, 8, seed=3), physics.motor_phases(drawn, 8, seed=4)
    np.testing.assert_array_equal(a, physics.motor_phases(drawn, 8, seed=3))
    assert np.all((a >= 0) & (a < BURGER.motor_period)) and len(set(a.tolist())) == 8 and np.any(a != b)
    np.testing.assert_array_equal(physics.motor_phases(BURGER.replace(motor_phase=0.005), 3, seed=3), 0.005)


def test_the_servo_gains_are_the_control_tables():
    s = physics.XL430_12V
    assert (s.velocity_p_gain, s.velocity_i_gain, s.pwm_limit) == (100, 1000, 885)
    assert s.kvp == 100 / 128 and s.kvi == 1000 / 65536
    assert s.no_load_units == pytest.approx(61 / 0.229) and physics.XL430_11V1.no_load_units == pytest.approx(57 / 0.229)


# --- the step response against its record (benchmarks/servo_step.py, docs/physics-plant.md) ---------

RECORD = Path(__file__).resolve().parents[1] / "benchmarks" / "records" / "servo_step.json"


def _servo_step():
    path = RECORD.parent.parent / "servo_step.py"
    spec = importlib.util.spec_from_file_location("servo_step", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rows() -> dict:
    doc = json.loads(RECORD.read_text().strip().splitlines()[-1])
    return {r["name"]: r for r in doc["rows"]}, doc


def test_the_default_step_response_reproduces_its_record():
    rows, doc = _rows()
    name = "straight 12.0 V 4 kHz tau_m 10 ms"
    assert doc["default_sample_rate_hz"] == 1.0 / physics.XL430_12V.sample_period
    row = _servo_step().measure("straight", "12.0", 4000.0, 0.01, doc["T"])
    assert row["name"] == name
    for key in ("t10", "t90", "t_goal", "t_0p2"):
        assert row[key] == pytest.approx(rows[name][key], abs=6e-4), key  # one physics step
    for key in ("overshoot", "mean_accel_0_90", "peak_accel", "final_speed", "max_speed"):
        assert row[key] == pytest.approx(rows[name][key], rel=1e-4, abs=1e-6), key


def test_the_records_findings_hold():
    """docs/physics-plant.md, "Which acceleration", read from the record: the mean acceleration
    0-90 % scales with the servo's sampling rate (the integral gain per second), hardly with the
    rotor's inertia; the quasi-static lag's t90 is at most 20 % long; at 11.1 V the wheels never reach
    the 252-unit goal; the kinematic default ramps at 1 m/s^2."""
    rows, _ = _rows()
    for motion in ("straight", "in place"):
        for volts in ("12.0", "11.1"):
            a = [rows[f"{motion} {volts} V {k} kHz tau_m 10 ms"]["mean_accel_0_90"] for k in (1, 2, 4, 8)]
            assert all(1.8 < hi / lo < 2.4 for lo, hi in zip(a, a[1:])), (motion, volts, a)
            for k in (1, 2, 4, 8):
                r = rows[f"{motion} {volts} V {k} kHz tau_m 10 ms"]
                assert 0.0 < 1.0 - r["t90"] / r["t90_quasi_static"] < 0.2, r["name"]
                assert r["reaches_goal"] == (volts == "12.0") or r["name"] == "in place 12.0 V 1 kHz tau_m 10 ms"
    for volts in ("12.0", "11.1"):
        t90 = [rows[f"straight {volts} V 4 kHz tau_m {m} ms"]["t90"] for m in (5, 10, 20)]
        assert max(t90) / min(t90) < 1.15, t90  # at most 7 % from the default's
    assert rows["straight kinematic burger"]["mean_accel_0_90"] == pytest.approx(1.0, rel=0.01)

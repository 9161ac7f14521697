"""The MuJoCo Burger (controllers/physics.py, docs/physics-plant.md): the servo follows the
firmware's wheel commands, the base moves as they imply, the published start converges, bad inputs
are refused."""

import pytest

pytest.importorskip("mujoco")

import numpy as np  # noqa: E402

from controllers import physics  # noqa: E402
from controllers.presets import get_preset  # noqa: E402
from controllers.profiles import BURGER  # noqa: E402
from controllers.robot import from_wheels, wheel_commands  # noqa: E402
from lyapopt import vfile  # noqa: E402
from lyapopt.errors import InputError  # noqa: E402

SETTLED = 0.5  # s: the mean over the last 0.5 s of a 1.5 s hold (the servo settles in ~0.1 s)


def _steady(u, duration=1.5):
    held = physics.hold_command(u, duration)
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
    _, wheels = _steady((0.3, 0.0))
    np.testing.assert_allclose(wheels, BURGER.wheel_limit, rtol=1e-3)
    assert physics.XL430_12V.no_load_speed * physics.WHEEL_RADIUS > BURGER.wheel_limit  # not the servo's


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
    from lyapopt.cli import main

    assert main(["simulate", "--plant", "mujoco", "--mode", "sampling", *flags]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err

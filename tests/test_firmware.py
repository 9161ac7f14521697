"""The ROS 2 OpenCR firmware path of the Burger (docs/robot.md, "The firmware path"): the board's
arithmetic against an independent NumPy reference written from the firmware's source, the servo's
refusal per wheel, the motor loop's sample and hold, and the controller's saturation, which must
never publish a command whose wheel goal the servo refuses (checked over the driver's whole
lattice)."""

import jax.numpy as jnp
import numpy as np
import pytest

from controllers.profiles import (
    BURGER,
    BURGER_CLAMP,
    BURGER_INSTANT,
    BURGER_ROS1,
    GOAL_LIMIT_UNITS,
    SERVO_LIMIT_UNITS,
    VELOCITY_CONSTANT,
    from_json,
)
from controllers.robot import drive, motor_tick, published, refuses, rest_wheels, servo_goals, wheel_commands


def firmware_units(v, w):
    """The ROS 2 firmware's goal (right, left) in units for a cmd_vel (v, w), as its source does it:
    the driver sends int32(x * 100), the board constrains to its model's limits, computes
    v -/+ w d/2 in float32, times VELOCITY_CONSTANT_VALUE, constrained to +-337, cast to int32."""
    f = np.float32
    lin = np.trunc(np.asarray(v, np.float64) * 100).astype(np.int32)
    ang = np.trunc(np.asarray(w, np.float64) * 100).astype(np.int32)
    max_lin = f(0.033 * 2 * np.pi * 61 / 60)
    max_ang = f(max_lin / f(0.080))
    lin = np.clip(lin.astype(f) * f(0.01), -max_lin, max_lin)
    ang = np.clip(ang.astype(f) * f(0.01), -max_ang, max_ang)
    half = f(0.160) / f(2)
    right = np.clip((lin + ang * half) * f(VELOCITY_CONSTANT), -GOAL_LIMIT_UNITS, GOAL_LIMIT_UNITS)
    left = np.clip((lin - ang * half) * f(VELOCITY_CONSTANT), -GOAL_LIMIT_UNITS, GOAL_LIMIT_UNITS)
    return np.trunc(right).astype(np.int32), np.trunc(left).astype(np.int32)


# the driver's lattice: every cmd_vel the board can receive within the teleop box (0.22, 2.84)
N_V, N_W = np.meshgrid(np.arange(-22, 23), np.arange(-284, 285), indexing="ij")
LATTICE = np.stack([N_V.ravel() * 0.01, N_W.ravel() * 0.01])


def test_board_goals_equal_the_firmware_reference_on_the_whole_lattice():
    # the lattice values nudged into their cells, as the driver sees a published command
    u = LATTICE + 1e-6 * 0.01 * np.sign(LATTICE)
    model = np.asarray(wheel_commands(jnp.asarray(u), BURGER)) * VELOCITY_CONSTANT
    right, left = firmware_units(*u)
    assert np.array_equal(np.rint(model[0]).astype(int), right)
    assert np.array_equal(np.rint(model[1]).astype(int), left)


def test_the_published_examples_of_the_refusal():
    """turtlebot3 issue 765 and the firmware's numbers: full speed ahead is 266 units and refused
    by both wheels, (0, 2.84) by both, (0.2, 0.2) by the right wheel only."""
    for u, refused in (((0.22, 0.0), (True, True)), ((0.0, 2.84), (True, True)), ((0.2, 0.2), (True, False)),
                       ((0.1, 1.0), (False, False)), ((0.2, -0.2), (False, True))):  # fmt: skip
        r, lf = firmware_units(*u)
        assert (abs(r) > SERVO_LIMIT_UNITS, abs(lf) > SERVO_LIMIT_UNITS) == refused
        assert tuple(np.asarray(refuses(jnp.asarray(u, float), BURGER))) == refused
    assert tuple(firmware_units(0.22, 0.0)) == (266, 266)


def test_published_commands_are_never_refused_anywhere_on_the_lattice():
    """Every command the controller can want, on and between the driver's lattice points and past
    the box, is published as one whose goals the servo accepts after the firmware's arithmetic."""
    rng = np.random.default_rng(0)
    jitter = rng.uniform(-0.01, 0.01, LATTICE.shape)
    wants = np.concatenate([LATTICE, LATTICE + jitter, LATTICE * 1.5], axis=1)
    for profile in (BURGER, BURGER_INSTANT):
        out = np.asarray(published(jnp.asarray(wants), profile))
        right, left = firmware_units(*out)
        assert np.max(np.abs(right)) <= SERVO_LIMIT_UNITS and np.max(np.abs(left)) <= SERVO_LIMIT_UNITS
        assert not np.any(np.asarray(refuses(jnp.asarray(out), profile)))


def test_published_commands_keep_the_drivers_lattice_point_where_nothing_is_refused():
    """Inside the diamond the published command truncates to the point the driver would have made
    of the wanted one: the saturation changes only what the servo would refuse."""
    rng = np.random.default_rng(1)
    wants = np.stack([rng.uniform(-0.1, 0.1, 4000), rng.uniform(-1.2, 1.2, 4000)])
    out = np.asarray(published(jnp.asarray(wants), BURGER))
    assert np.array_equal(np.trunc(out * 100 + 0.0), np.trunc(wants * 100))


def test_the_published_command_loses_at_most_the_steps_the_servo_needs():
    """Where the driver's point would be refused, the published one is within 13 steps of omega or
    2 of v of it (the closed form of controllers.robot.accepted_command), and the faster wheel sits
    within one step of the limit."""
    grid = jnp.asarray(LATTICE * 1.5 + 0.004)
    wants = np.asarray(published(grid, BURGER.replace(truncate=0.0)))  # clipped to the diamond only
    out = np.asarray(published(grid, BURGER))
    dv, dw = np.abs(np.trunc(out * 100) - np.trunc(wants * 100))
    assert dv.max() <= 2 and dw.max() <= 13
    faster = np.maximum(*np.abs(firmware_units(*out)))
    clipped = np.maximum(*np.abs(firmware_units(*wants))) >= SERVO_LIMIT_UNITS - 1
    assert np.all(faster[clipped] >= SERVO_LIMIT_UNITS - 14)


def test_a_refused_goal_keeps_the_wheels_previous_goal():
    goals = jnp.array([0.1, 0.1])
    target = wheel_commands(jnp.array([0.2, 0.2]), BURGER)  # right 272 units: refused
    held = np.asarray(servo_goals(target, goals, BURGER))
    assert held[0] == pytest.approx(0.1) and held[1] == pytest.approx(float(target[1]))


def _drive_for(profile, u, seconds=1.0, h=0.002, phase=0.0):
    """The true displacement (x, y, heading) after holding u from rest (the kinematic plant)."""
    from controllers.robot import unicycle_step

    x, state = jnp.zeros(3), rest_wheels()
    for k in range(int(round(seconds / h))):
        v, state = drive(jnp.asarray(u, float), state, profile, h, motor_tick(k * h, h, phase, profile))
        x = unicycle_step(x, v, h)
    return np.asarray(x)


def test_the_ros2_burger_ignores_what_its_servos_refuse_and_the_ros1_burger_clamps():
    assert np.allclose(_drive_for(BURGER, (0.0, 2.84)), 0.0)
    assert np.allclose(_drive_for(BURGER, (0.3, 0.0)), 0.0)
    cw = _drive_for(BURGER, (0.2, 0.2))
    assert cw[2] < -0.5  # the right wheel stands, the left drives: clockwise
    arc = _drive_for(BURGER, (0.1, 1.0), seconds=1.0)
    assert arc[2] == pytest.approx(1.0 * (1.0 - 0.05), abs=0.08) and arc[0] > 0.05  # 1 rad/s less the ramp
    ahead = _drive_for(BURGER_ROS1, (0.3, 0.0))
    assert ahead[0] == pytest.approx(265 / VELOCITY_CONSTANT * (1.0 - 0.105), abs=0.01) and abs(ahead[2]) < 1e-9
    assert _drive_for(BURGER_CLAMP, (0.0, 2.84))[2] > 2.0


def test_the_motor_loop_sends_goals_every_20_ms_at_its_phase():
    h = 0.002
    ticks = [bool(motor_tick(k * h, h, 0.0, BURGER)) for k in range(30)]
    assert [k for k, t in enumerate(ticks) if t] == [0, 10, 20]
    ticks = [bool(motor_tick(k * h, h, 0.007, BURGER)) for k in range(30)]
    assert [k for k, t in enumerate(ticks) if t] == [6, 16, 26]  # ticks at 13, 33, 53 ms
    assert motor_tick(0.123, h, 0.0, BURGER.replace(motor_period=0.0)) is True
    # a command held for less than a motor period between ticks never reaches the wheels
    state = rest_wheels()
    for k in range(20):
        u = jnp.array([0.1, 0.0]) if 2 <= k < 8 else jnp.zeros(2)
        _, state = drive(u, state, BURGER_INSTANT, h, motor_tick(k * h, h, 0.0, BURGER_INSTANT))
        assert float(state[0]) == 0.0


def test_old_profile_files_keep_the_former_path():
    """A profile written before the firmware fields has none of their effect."""
    doc = BURGER_CLAMP.to_json()
    for name in ("body_max_linear", "body_max_angular", "motor_period", "motor_phase", "servo_limit"):
        doc.pop(name)
    assert from_json(doc) == BURGER_CLAMP


def test_no_command_of_the_shipped_file_over_ring32_is_refused():
    """Every command the shipped controller publishes (logged at every update) from the 32 ring
    starts on burger in the field, until it has stopped and braked, has goals the servo accepts."""
    from pathlib import Path

    from controllers import simulate
    from controllers.scoring import vfile_arguments
    from controllers.simulator import controller_settings
    from controllers.spec import file_spec
    from controllers.starts import ring32
    from controllers.tune.objective import field_robot
    from lyapopt import vfile

    vf = vfile.load(str(Path(__file__).resolve().parents[1] / "examples" / "tuned.json"))
    starts = ring32()
    settings = controller_settings(file_spec(vf), field_robot(BURGER), 11.0, log=True, block=1)
    m, traj = simulate(settings, starts, **vfile_arguments(vf, len(starts)))
    assert np.all(np.isfinite(np.asarray(m.t_conv)))  # every run stopped inside within the horizon
    u = np.asarray(traj.u_published).reshape(-1, 2).T
    right, left = firmware_units(*u)
    assert max(np.abs(right).max(), np.abs(left).max()) <= SERVO_LIMIT_UNITS
    assert np.abs(right).max() >= SERVO_LIMIT_UNITS - 14  # the runs do reach the servo's limit


def test_identifys_replay_keeps_a_refused_goal_as_the_simulator_does():
    """identify's replay (controllers.field.identify.replay_recording) of commands the servo partly
    refuses equals the simulator's drive held command by command (no motor loop: identify fits its
    mean delay as latency)."""
    from controllers.field.identify import replay_recording
    from controllers.robot import unicycle_step

    robot = BURGER.replace(motor_period=0.0, wheel_acceleration=2.0)
    plan = [((0.1, 0.0), 1.0), ((0.3, 0.0), 0.6), ((0.2, 0.2), 0.8), ((0.0, 2.84), 0.4), ((0.05, -1.0), 0.6)]
    dt = 0.02
    u = np.concatenate([np.tile(c, (int(round(d / dt)), 1)) for c, d in plan])
    t_cmd = np.arange(len(u)) * dt
    t_pose = np.arange(0.0, t_cmd[-1] + dt, 0.1)
    replayed = replay_recording(robot, (t_cmd * 1e9).astype(np.int64), u, (t_pose * 1e9).astype(np.int64), (0.0, 0.0, 0.0))
    h, x, state, poses = 0.001, jnp.zeros(3), rest_wheels(), []
    for k in range(int(round(t_pose[-1] / h)) + 1):
        if k % 100 == 0:
            poses.append(np.asarray(x))
        v, state = drive(jnp.asarray(u[min(k // 20, len(u) - 1)]), state, robot, h)
        x = unicycle_step(x, v, h)
    # drive moves a ramping wheel at its speed at the end of each 1 ms (the replay integrates the
    # ramp exactly): about a h / 2 of wheel speed per ramp apart
    np.testing.assert_allclose(replayed, np.array(poses)[: len(replayed)], atol=1e-3)
    # the refused full-speed command kept 0.1 m/s: about 0.06 m over its 0.6 s, not 0.126
    assert replayed[16, 0] - replayed[10, 0] == pytest.approx(0.06, abs=0.004)

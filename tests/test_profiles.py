"""Robot profiles: validation of every field and of profile files, the firmware path against a
hand computation (docs/robot.md, "The firmware path"), and the simulator under a profile."""

import dataclasses
import json
import math

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from controllers import BURGER, BURGER_INSTANT, IDEAL, RobotProfile, get_profile
from controllers.presets import simulate_preset
from controllers.profiles import (
    BURGER_CLAMP,
    BURGER_WHEEL_LIMIT,
    BURGER_WHEEL_QUANTUM,
    OVERRIDES,
    PoseModel,
    load,
    save,
)
from controllers.robot import applied, follow, held_motion, motion, published, wheel_commands
from controllers.spec import ControllerSpec
from lyapopt.errors import InputError
from lyapopt.stoprule import IMMEDIATE

C = 1263.632956882  # VELOCITY_CONSTANT_VALUE, goal-velocity units per m/s


def test_burger_constants_are_the_firmware_units():
    assert BURGER_WHEEL_LIMIT == pytest.approx(0.2097, abs=5e-5) and BURGER_WHEEL_LIMIT * C == pytest.approx(265)
    assert BURGER_WHEEL_QUANTUM == pytest.approx(0.00079, abs=5e-6)
    assert BURGER.truncate == 0.01 and BURGER.separation == 0.16 and BURGER.name == "burger"
    assert IDEAL.wheel_limit is None and IDEAL.truncate == 0 and IDEAL.wheel_quantum == 0 and IDEAL.ideal


def firmware_by_hand(v: float, w: float) -> tuple[float, float]:
    """The driver and the OpenCR firmware, step by step in plain Python: int32(v * 100) / 100,
    wheel = v -/+ w d / 2, times C, clamped to +-265, cast to int32, back to m/s."""
    v, w = int(v * 100) / 100, int(w * 100) / 100
    right, left = v + w * 0.08, v - w * 0.08
    units = [int(max(-265.0, min(265.0, s * C))) for s in (right, left)]
    return units[0] / C, units[1] / C


def test_a_command_outside_the_diamond_changes_direction_as_the_firmware_does():
    # v = 0.22 with omega = 2.84: the right wheel would need 0.4472 m/s and is clamped
    u = jnp.array([0.22, 2.84])
    wheels = np.asarray(wheel_commands(u, BURGER_CLAMP))
    right, left = firmware_by_hand(0.22, 2.84)
    np.testing.assert_allclose(wheels, [right, left], rtol=0, atol=1e-15)
    assert right == pytest.approx(265 / C) and left == pytest.approx(-9 / C)  # int(-0.0072 * C) = -9
    v, w = np.asarray(motion(wheel_commands(u, BURGER_CLAMP), BURGER_CLAMP))
    assert v == pytest.approx((265 - 9) / C / 2) and w == pytest.approx((265 + 9) / C / 0.16)
    # the direction changed: omega / v is 13.4 commanded, 26.8 applied
    assert w / v == pytest.approx(2.0 * 274 / 256 / 0.16, rel=1e-12)
    # at v = 0.22 the robot cannot turn toward the commanded side with both wheels
    assert np.asarray(applied(jnp.array([0.22, 0.0]), BURGER_CLAMP))[1] == 0.0


@given(st.floats(-0.5, 0.5), st.floats(-6, 6))
def test_firmware_path_equals_the_hand_computation(v, w):
    wheels = np.asarray(wheel_commands(jnp.array([v, w]), BURGER_CLAMP))
    np.testing.assert_allclose(wheels, firmware_by_hand(v, w), rtol=0, atol=1e-15)


@given(st.floats(-1, 1), st.floats(-10, 10))
def test_the_published_command_is_never_clipped_by_the_firmware(v, w):
    pub = published(jnp.array([v, w]), BURGER)
    right, left = np.asarray(wheel_commands(pub, BURGER.replace(truncate=0.0, wheel_quantum=0.0)))
    expected = np.asarray(pub)
    np.testing.assert_allclose([0.5 * (right + left), (right - left) / 0.16], expected, atol=1e-15)


def test_ideal_profile_is_the_box():
    u = jnp.array([0.5, -5.0])
    np.testing.assert_array_equal(np.asarray(applied(published(u, IDEAL), IDEAL)), [0.22, -2.84])


def test_acceleration_limits_each_wheel_per_period():
    robot = IDEAL.replace(wheel_acceleration=2.0)
    out = np.asarray(follow(jnp.array([0.0, 0.1]), jnp.array([0.2, 0.1]), robot, 0.01))
    np.testing.assert_allclose(out, [0.02, 0.1])


def _driven(robot, u, seconds, h=0.002, wheels=(0.0, 0.0)):
    """The true (v, omega) of every period of a command u held for ``seconds`` from ``wheels``."""
    from controllers.robot import drive

    w, out = jnp.asarray(wheels), []
    for _ in range(int(round(seconds / h))):
        v, w = drive(jnp.asarray(u), w, robot, h)
        out.append(np.asarray(v))
    return np.array(out)


def test_a_wheel_lag_is_the_first_order_step_response():
    """w(t) = w* (1 - exp(-t / tau)) at the end of each period, exactly (a held target)."""
    tau, h = 0.1, 0.002
    robot = IDEAL.replace(wheel_time_constant=tau)
    out = _driven(robot, (0.2, 0.0), 0.5, h)
    t = h * np.arange(1, len(out) + 1)
    np.testing.assert_allclose(out[:, 0], 0.2 * (1.0 - np.exp(-t / tau)), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(out[:, 1], 0.0, atol=1e-15)


@pytest.mark.parametrize("h", [0.002, 0.0005])
def test_a_lag_with_an_acceleration_limit_ramps_then_lags_at_every_period(h):
    """Lag tau and per-wheel limit a together: the limits cap the change the lag asks for, so
    dw/dt = clip((w* - w) / tau, -a, a): from rest toward w* = 0.2 m/s with a = 1 m/s^2 and tau =
    0.1 s the ramp at a until w = w* - a tau = 0.1 m/s (t = 0.1 s), then w* - a tau exp(-(t - 0.1)
    / tau), the same at each period h to its discretisation (the first-order step's; not a h / tau
    of a, which a limit taken relative to the lagging speed gave)."""
    from controllers.robot import follow

    profile = BURGER.replace(wheel_time_constant=0.1)
    w = jnp.zeros(2)
    seen = {}
    for k in range(1, int(round(0.3 / h)) + 1):
        w = follow(w, jnp.array([0.2, 0.2]), profile, h)
        seen[round(k * h, 6)] = float(w[0])
    assert seen[0.05] == pytest.approx(0.05, abs=1e-12)  # the ramp at a: a t
    for t in (0.2, 0.3):
        assert seen[t] == pytest.approx(0.2 - 0.1 * math.exp(-(t - 0.1) / 0.1), abs=2e-3 * h / 0.002 + 1e-4)


def test_a_body_acceleration_limit_ramps_v_at_the_limit_and_brakes_as_gazebo_does():
    """The Gazebo DiffDrive's max_linear_acceleration alone: v rises at exactly a until it meets
    the command; it falls (forward braking, or speeding up backwards) at once, since gz-math's
    SpeedLimiter leaves the lower bound at -inf; omega is not limited."""
    robot = IDEAL.replace(linear_acceleration=1.0)
    out = _driven(robot, (0.2, 1.0), 0.4)
    t = 0.002 * np.arange(1, len(out) + 1)
    np.testing.assert_allclose(out[:, 0], np.minimum(1.0 * t, 0.2), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out[:, 1], 1.0, rtol=1e-12)
    at_speed = IDEAL.replace(linear_acceleration=1.0)
    stop = _driven(at_speed, (0.0, 0.0), 0.01, wheels=(0.2, 0.2))
    np.testing.assert_allclose(stop[0], [0.0, 0.0], atol=1e-15)
    back = _driven(at_speed, (-0.2, 0.0), 0.01)
    np.testing.assert_allclose(back[0], [-0.2, 0.0], atol=1e-12)
    # with a deceleration limit too, braking from 0.2 takes 0.2 / 0.5 = 0.4 s
    both = IDEAL.replace(linear_acceleration=1.0, linear_deceleration=0.5)
    slow = _driven(both, (0.0, 0.0), 0.5, wheels=(0.2, 0.2))
    np.testing.assert_allclose(slow[:, 0], np.maximum(0.2 - 0.5 * 0.002 * np.arange(1, 251), 0.0), atol=1e-12)


def test_an_angular_acceleration_limit_ramps_omega_both_ways():
    robot = IDEAL.replace(angular_acceleration=10.0)
    out = _driven(robot, (0.0, 2.0), 0.3)
    t = 0.002 * np.arange(1, len(out) + 1)
    np.testing.assert_allclose(out[:, 1], np.minimum(10.0 * t, 2.0), rtol=1e-12, atol=1e-12)
    down = _driven(robot, (0.0, -2.0), 0.1, wheels=(0.16, -0.16))  # omega 2 rad/s
    np.testing.assert_allclose(down[:, 1], 2.0 - 10.0 * 0.002 * np.arange(1, 51), atol=1e-12)


def test_profiles_without_the_dynamics_fields_load_as_instant_wheels():
    """A profile file written before the dynamics fields (V files, trial logs) has none of them."""
    from controllers.profiles import ADDED_FIELDS, from_json

    old = {k: v for k, v in BURGER_CLAMP.to_json().items() if k not in ADDED_FIELDS}
    assert from_json(old) == BURGER_CLAMP
    gazebo = BURGER.replace(linear_acceleration=1.0, wheel_time_constant=0.05)
    assert from_json(gazebo.to_json()) == gazebo


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("linear_acceleration", 0.0, r"'linear_acceleration' must be in \(0, 10000\]"),
        ("linear_deceleration", -1.0, r"'linear_deceleration' must be in \(0, 10000\]"),
        ("angular_acceleration", math.inf, r"'angular_acceleration' must be in \(0, 100000\]"),
        ("wheel_time_constant", -0.1, r"'wheel_time_constant' must be in \[0, 10\]"),
    ],
)
def test_bad_dynamics_fields_are_refused_by_name(field, value, message):
    with pytest.raises(InputError, match=message):
        BURGER.replace(**{field: value})


def test_scales_multiply_the_motion():
    robot = IDEAL.replace(linear_scale=0.9, angular_scale=1.1)
    np.testing.assert_allclose(np.asarray(applied(jnp.array([0.1, 1.0]), robot)), [0.09, 1.1], rtol=1e-14)


FIELDS = [
    ("separation", 0.0), ("separation", -1.0), ("max_linear", 0.0), ("max_angular", math.inf),
    ("truncate", -0.01), ("wheel_limit", 0.0), ("wheel_quantum", -1e-3), ("wheel_acceleration", 0.0),
    ("dead_zone", -0.1), ("command_latency", 2.0), ("linear_scale", 0.0), ("angular_scale", math.nan),
    ("name", ""), ("wheel_limit", "fast"),
]


@pytest.mark.parametrize("field,value", FIELDS)
def test_every_bad_field_is_named(field, value):
    with pytest.raises(InputError, match=f"'{field}'"):
        dataclasses.replace(BURGER, **{field: value})


@pytest.mark.parametrize(
    "field,value", [("rate_hz", 0.0), ("latency", -0.01), ("noise", -1.0), ("heading_noise", 4.0)]
)
def test_every_bad_pose_field_is_named(field, value):
    with pytest.raises(InputError, match=f"'pose.{field}'"):
        RobotProfile(pose=PoseModel(**{field: value}))


def test_quantum_above_the_wheel_limit_is_refused():
    with pytest.raises(InputError, match="wheel_quantum"):
        BURGER.replace(wheel_quantum=0.3)


def test_profile_files_round_trip_and_bad_files_name_the_field(tmp_path):
    path = tmp_path / "robot.json"
    custom = BURGER.replace(name="mine", command_latency=0.02, wheel_acceleration=3.0, pose_rate_hz=50.0)
    save(custom, str(path))
    assert load(str(path)) == custom and get_profile(str(path)) == custom
    assert json.loads(path.read_text())["schema"] == "lyapopt.robot/1"
    doc = custom.to_json()
    for change, message in (
        ({"schema": "x"}, "field 'schema' must be 'lyapopt.robot/1'"),
        ({"colour": 1}, "unknown keys \\['colour'\\]"),
        ({"pose": {"rate_hz": 1.0}}, "field 'pose' must have exactly the keys"),
        ({"wheel_limit": -1}, "field 'wheel_limit' must be in \\(0, 10\\] m/s"),
        ({"pose": {**doc["pose"], "latency": "slow"}}, "field 'pose.latency'"),
    ):
        path.write_text(json.dumps({**doc, **change}))
        with pytest.raises(InputError, match=message):
            load(str(path))
    missing = {k: v for k, v in doc.items() if k != "truncate"}
    path.write_text(json.dumps(missing))
    with pytest.raises(InputError, match="missing keys \\['truncate'\\]"):
        load(str(path))
    path.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        load(str(path))
    with pytest.raises(InputError, match="unknown profile 'turtle'"):
        get_profile("turtle")
    with pytest.raises(InputError, match="cannot read"):
        get_profile(str(tmp_path / "absent.json"))


def test_every_override_flag_names_a_real_field():
    for flag, (field, _, optional) in OVERRIDES.items():
        value = None if optional else 0.5 if "scale" in field else 0.01
        changed = BURGER.replace(**{field: value})
        key = field[5:] if field.startswith("pose_") else field
        obj = changed.pose if field.startswith("pose_") else changed
        assert getattr(obj, key) == value, flag


def test_controller_section_profile():
    """The profile a controller section saturates and predicts with (ControllerSpec.profile):
    without ``robot`` the Burger with the section's box (the Burger itself at its own box); with
    one, that profile; a bad field of it is refused by name."""
    section = dict(
        law="gradient", gamma=0.05, k1=0.5, k2=8.0, omega=6.28, mode="sampling", period=5e-4,
        max_linear=0.22, max_angular=2.84, tol_position=0.005, tol_heading=0.05,
    )  # fmt: skip
    assert ControllerSpec.from_json(section).profile == BURGER
    narrow = {**section, "max_linear": 0.2, "max_angular": 2.0}
    assert ControllerSpec.from_json(narrow).profile == BURGER.replace(max_linear=0.2, max_angular=2.0)
    assert ControllerSpec.from_json({**section, "robot": IDEAL.to_json()}).profile == IDEAL
    with pytest.raises(InputError, match="field 'controller.robot'"):
        ControllerSpec.from_json({**section, "robot": {**IDEAL.to_json(), "truncate": -1}})


def test_burger_is_slower_than_the_box_and_its_motion_stays_within_the_wheels():
    # under the published stop rule, as the golden value was recorded (tests/test_simulator.py)
    ideal, _ = simulate_preset("P3", mode="sampling", horizon=60.0, robot=IDEAL, stop=IMMEDIATE)
    # the firmware path alone (wheels at once: every applied speed is a firmware output)
    burger, traj = simulate_preset("P3", mode="sampling", horizon=60.0, robot=BURGER_INSTANT, log=True, stop=IMMEDIATE)
    assert float(ideal.t_conv[0]) == pytest.approx(45.823, abs=1e-6)
    assert float(burger.t_conv[0]) > float(ideal.t_conv[0]) + 5.0
    u = np.asarray(traj.u)[0]
    wheels = np.abs(np.stack([u[:, 0] + 0.08 * u[:, 1], u[:, 0] - 0.08 * u[:, 1]]))
    assert wheels.max() <= BURGER_WHEEL_LIMIT * (1 + 1e-12)
    # whole quanta after 0.01 truncation: every applied wheel speed is an integer number of units
    units = wheels * C
    assert np.max(np.abs(units - np.round(units))) < 1e-6


def test_pose_rate_holds_the_pose_between_updates():
    fast, _ = simulate_preset("P3", mode="continuous", horizon=20.0, robot=IDEAL)
    slow, _ = simulate_preset("P3", mode="continuous", horizon=20.0, robot=IDEAL.replace(pose_rate_hz=20.0))
    assert float(fast.path_length[0]) != float(slow.path_length[0])
    # a rate equal to the controller's is the same as a pose at every update
    same, _ = simulate_preset("P3", mode="continuous", horizon=20.0, robot=IDEAL.replace(pose_rate_hz=2000.0))
    assert float(same.path_length[0]) == float(fast.path_length[0])


def test_the_published_observations_hold_on_the_default_burger_whose_wheels_accelerate_at_1():
    """The published Experiment 1 (docs/robot-profile.md, "Wheel dynamics"): sampling P1 converges
    and continuous P1 runs close to the pi/4 line from a third of the distance on. On the default
    ``burger`` (per-wheel 1 m/s^2, the Gazebo classic model) both hold; on ``burger-instant``
    neither does (sampling does not converge in 100 s, the path strays 0.28 m)."""
    from controllers.presets import get_preset

    p = get_preset("P1")
    accel = get_profile("burger")
    assert accel == BURGER and accel.wheel_acceleration == 1.0 and accel.linear_acceleration is None
    assert get_profile("burger-instant") == BURGER.replace(name="burger-instant", wheel_acceleration=None)

    def off_the_line(robot, mode, horizon):
        m, tr = simulate_preset("P1", mode=mode, robot=robot, horizon=horizon, log=True, dt_ctrl=0.002, block=5)
        x = np.asarray(tr[1])[0]
        r0 = math.hypot(*p.x0[:2])
        late = np.hypot(x[:, 0], x[:, 1]) <= 2 * r0 / 3
        d = np.abs(x[:, 0] - x[:, 1]) / math.sqrt(2)  # from the line x1 = x2 (the start is on it)
        return float(np.asarray(m.t_conv)[0]), float(d[late].max())

    t_sampling, _ = off_the_line(accel, "sampling", 100.0)
    assert 60.0 < t_sampling < 80.0  # 70.0 s
    _, off = off_the_line(accel, "continuous", 40.0)
    assert off < 0.1  # 0.072 m
    t_instant, _ = off_the_line(BURGER_INSTANT, "sampling", 100.0)
    _, off_instant = off_the_line(BURGER_INSTANT, "continuous", 40.0)
    assert math.isinf(t_instant) and off_instant > 0.2


def test_the_gazebo_profile_is_the_turtlebot3_gz_model():
    gz = get_profile("gazebo")
    assert (gz.truncate, gz.wheel_limit, gz.linear_acceleration, gz.linear_deceleration) == (0.0, None, 1.0, None)
    assert gz.pose.rate_hz == 30.0 and (gz.max_linear, gz.max_angular) == (0.22, 2.84)


def test_held_motion_ramps_through_the_wheels_as_the_simulator_moves_them():
    """Commands of a logged trial, each held to the next: on instant wheels the motion is each
    command's applied motion; with wheels at 1 m/s^2 (burger) a step from rest to 0.15 m/s ramps,
    the motion over each 10 ms update being the wheel speed at its end (controllers.robot.drive,
    the simulator's convention): k * 0.01 m/s after k updates until 0.15 (truncated, in wheel
    units); the integral is the ramp's, 11.25 mm short of the instant wheels' over 0.15 s."""
    from controllers.profiles import BURGER, BURGER_INSTANT

    t = np.arange(0.0, 1.0, 0.01)
    u = np.tile([0.15, 0.0], (len(t), 1))
    inst = held_motion(t, u, BURGER_INSTANT)
    np.testing.assert_allclose(inst, np.tile(np.asarray(applied(jnp.asarray([0.15, 0.0]), BURGER_INSTANT)), (len(t), 1)))
    v = held_motion(t, u, BURGER)[:, 0]
    target = float(applied(jnp.asarray([0.15, 0.0]), BURGER)[0])
    np.testing.assert_allclose(v[:14], 0.01 * np.arange(1, 15), atol=1e-12)
    np.testing.assert_allclose(v[16:], target, atol=1e-12)
    assert abs(np.sum(inst[:, 0] - v) * 0.01 - 0.5 * target**2 / 1.0) < 1.5e-3
    # uneven intervals: each update's motion is the wheel speed after its own interval
    t2 = np.array([0.0, 0.05, 0.06, 0.16])
    np.testing.assert_allclose(held_motion(t2, u[:4], BURGER)[:, 0], [0.05, 0.06, target, target], atol=1e-12)



def test_a_profile_file_may_state_its_fields_errors(tmp_path):
    """The optional stderr object (docs/robot-profile.md): saved beside the profile, read back by
    stated_errors, not part of the profile; a key naming no numeric field, or a bad value, named."""
    import json

    from controllers.profiles import BURGER, load, save, stated_errors
    from lyapopt.errors import InputError

    path = str(tmp_path / "robot.json")
    save(BURGER, path, {"command_latency": 0.002})
    assert load(path) == BURGER and stated_errors(path) == {"command_latency": 0.002}
    assert stated_errors("burger") == {}
    doc = json.loads(open(path).read())
    for bad, needle in (({"pose": 0.1}, "stderr.pose"), ({"command_latency": -1}, "stderr.command_latency")):
        (tmp_path / "bad.json").write_text(json.dumps({**doc, "stderr": bad}))
        with pytest.raises(InputError, match=needle):
            load(str(tmp_path / "bad.json"))

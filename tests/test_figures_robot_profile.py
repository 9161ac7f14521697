"""docs/robot-profile.md: every decimal number of the page's prose held by name, exactly.

The Burger's numbers are settings of controllers/profiles.py (``P``: the module, a field such as
``BURGER.wheel_limit`` or ``VELOCITY_CONSTANT``); the measured ones are fields of
benchmarks/records/wheel_dynamics.json (benchmarks/wheel_dynamics.py) and
benchmarks/records/lag_stop.json (benchmarks/lag_stop.py); the shipped file's stop rule is
examples/tuned.json's; the identification's window is ``identify``'s default. Two groups of figures
are arithmetic on those settings, done here in plain Python as the page does it and named as
fields of this module: tune's plant family around the field robot (``FAMILY``, the code's own
``plant_ranges``) and the worked example (``WORKED``, BURGER's settings step by step). The
generated tables are left out (``prose``); tests/test_docblocks.py checks each of them to be its
record's rendering. A decimal number that no figure and no stated formula covers fails the test.
"""

from __future__ import annotations

import argparse
import inspect
import math
import re

from records import Figure, assert_every_figure_named, prose

from controllers import profiles
from controllers.field.identify import identify
from controllers.profiles import BURGER
from controllers.tune.objective import field_robot, plant_ranges
from studies import docblocks

PAGE = "docs/robot-profile.md"
P = "controllers:profiles"  # the module: its settings by name
WD = "benchmarks/records/wheel_dynamics.json"
LS = "benchmarks/records/lag_stop.json"
V = "examples/tuned.json"  # the shipped file
HERE = f"{__name__}:"  # this module's FAMILY and WORKED
MUJOCO = "identification.mujoco.fits."
QUANTUM_RANGE = [r[0] for r in profiles._RANGES].index("wheel_quantum")
LAG_01, LAG_005 = 7, 9  # closed_loop rows: the file's controller under the wheel lags
SETTLE_03_LAG_01 = 5  # lag_stop rows: settle 0.3 s under the 0.1 s lag

# tune's plant family around the field robot of burger (docs/tune.md, "Robust to the plant")
FAMILY = plant_ranges(field_robot(BURGER))


def _worked_example() -> dict[str, float]:
    """The page's worked example from BURGER's settings, step by step in plain Python: the box
    and the body constraint, the wheels, the tighter wheel limit, back to (v, omega), the driver's
    lattice point (published a millionth of a step beyond it, controllers.robot.accepted_command),
    the driver's truncation, the wheels cast to whole units, the motion; and the raw corner sent
    unclipped."""
    b, d = BURGER, BURGER.separation
    half, step, q = 0.5 * d, b.truncate, b.wheel_quantum
    v, w = min(b.max_linear, b.body_max_linear), min(b.max_angular, b.body_max_angular)
    right, left = v + half * w, v - half * w
    limit = min(b.wheel_limit, b.servo_limit)
    r, lft = max(-limit, min(limit, right)), max(-limit, min(limit, left))
    cv, cw = (r + lft) / 2, (r - lft) / d
    n_v, n_w = int(cv * (1 / step)), int(cw * (1 / step))
    pub_v, pub_w = (n_v + 1e-6) * step, (n_w + 1e-6) * step  # what the controller publishes
    tv, tw = int(pub_v * (1 / step)) * step, int(pub_w * (1 / step)) * step  # the driver's int32
    wr, wl = tv + half * tw, tv - half * tw
    ur, ul = wr * (1 / q), wl * (1 / q)
    gr, gl = int(ur) * q, int(ul) * q
    raw_units = (v + half * w) * (1 / q)  # the raw corner: the driver leaves it, the body constrains it
    return {
        "d": d, "half": half, "half_w": half * w, "v": v, "w": w, "right": right, "left": left,
        "limit": limit, "board_limit": b.wheel_limit, "right_clamped": r, "left_clamped": lft,
        "clipped_v": cv, "clipped_w": cw, "step": step, "lattice_v": n_v * step, "lattice_w": n_w * step,
        "published_v": pub_v, "published_w": pub_w, "published_ratio": pub_w / pub_v,
        "asked_ratio": b.max_angular / b.max_linear, "truncated_v": tv, "truncated_w": tw,
        "wheel_right": wr, "wheel_left": wl, "units_right": ur, "units_left": ul,
        "cast_right": int(ur), "cast_left": int(ul), "goal_right": gr, "goal_left": gl,
        "motion_v": (gr + gl) / 2, "motion_w": (gr - gl) / d, "raw_units": raw_units,
        "raw_clamped_units": int(min(raw_units, b.wheel_limit * (1 / q))),
        "servo_units": round(b.servo_limit * (1 / q)),
    }  # fmt: skip


WORKED = _worked_example()


def fig(source: str, quote: str, *fields: str) -> Figure:
    return Figure(quote, source, fields)


def p(quote: str, *fields: str) -> Figure:
    return fig(P, quote, *fields)


def worked(quote: str, *fields: str) -> Figure:
    return fig(HERE + "WORKED", quote, *fields)


FIGURES: list[Figure] = [
    # ---- Fields: the Burger defaults (hand-written table, one figure per row)
    p("| m | {:.3f} | (0, 10] | wheel separation d |", "BURGER.separation"),
    p("| m/s | {:.2f} | (0, 10] | the box on u_1", "BURGER.max_linear"),
    p("| rad/s | {:.2f} | (0, 100] | the box on u_2", "BURGER.max_angular"),
    p("| m/s and rad/s | {:.2f} | [0, 1]; 0 = none | the driver's step", "BURGER.truncate"),
    p("| m/s | {:.4f} (0.033 x 2 pi", "BURGER.body_max_linear"),
    p("| rad/s | {:.3f} ({:.4f} / 0.080) |", "BURGER.body_max_angular", "BURGER.body_max_linear"),
    p("| s | {:.2f} | [0, 1]; 0 = every update", "BURGER.motor_period"),
    p(
        "| m/s per wheel | {:.4f} ({} / {}) | (0, 10], or null = none | the board's per-wheel clamp",
        "BURGER.wheel_limit",
        "GOAL_LIMIT_UNITS",
        "VELOCITY_CONSTANT",
    ),
    p(
        "| m/s | {:.5f} (1 / {}) | [0, {}], 0 = none",
        "BURGER.wheel_quantum",
        "VELOCITY_CONSTANT",
        f"_RANGES[{QUANTUM_RANGE}][2]",
    ),
    p(
        "| m/s per wheel | {:.4f} ({} / {}) | (0, 10], or null = none | the servo's Velocity Limit",
        "BURGER.servo_limit",
        "SERVO_LIMIT_UNITS",
        "VELOCITY_CONSTANT",
    ),
    p("| m/s^2 per wheel | {:.1f} | (0, 1e4]", "BURGER.wheel_acceleration"),
    # ---- The order in which the model applies a profile
    p("int32(v * 100) for the {:.2f} step", "DRIVER_TRUNCATION"),
    # ---- Wheel dynamics: the Gazebo models' accelerations
    p("{:.1f}, no minimum: gz-math leaves it", "GAZEBO.linear_acceleration"),
    p("({:.1f} in the TurtleBot3 model of that era", "BURGER_WHEEL_ACCELERATION"),
    fig(WD, "{:.0f} s on 2 cores", "seconds"),
    # identification: identify's window (benchmarks/wheel_dynamics.py passes none), the MuJoCo fits
    fig(
        "controllers.field.identify:identify",
        "The rms position error of the {:g} s windows",
        "__defaults__[2]",
    ),
    fig(WD, "explain it to {:.2f} mm", MUJOCO + "instant.window_rms_error_m*1e3"),
    fig(
        WD,
        "better ({:.2f} and {:.2f} mm, their fields not determined)",
        MUJOCO + "wheel_acceleration.window_rms_error_m*1e3",
        MUJOCO + "wheel_time_constant.window_rms_error_m*1e3",
    ),
    p("for that reason ( {:.1f}); the instant Burger", "BURGER.wheel_acceleration"),
    # closed loop: the file's controller under the lags it is not told of
    fig(WD, 'in the row "{}";', f"closed_loop[{LAG_005}].plant"),
    fig(WD, 'under that of "{}", in place of', f"closed_loop[{LAG_01}].plant"),
    fig(WD, "one run of 128 is lost ({:.2f}\nof 32 per seed)", f"closed_loop[{LAG_01}].field.converged"),
    # heading at rest: the shipped file's settle, the shorter one under the 0.1 s lag
    fig(V, "settle S = {:g} s): where the mean pose", "controller.stop.settle"),
    fig(
        LS,
        "S = {:g} s leaves two runs at {:g} s\nresting just outside (the lag's run-on is not over after {:g} s)",
        f"rows[{SETTLE_03_LAG_01}].stop.settle",
        f"rows[{SETTLE_03_LAG_01}].lag",
        f"rows[{SETTLE_03_LAG_01}].stop.settle",
    ),
    # tune's plant family around burger's field robot
    fig(
        HERE + "FAMILY",
        "wheels at {:g} to {:g} m/s^2, {:.0f} to {:.0f} ms of command latency and scales {:.2f} to\n{:.2f}.",
        "wheel_acceleration[0]",
        "wheel_acceleration[1]",
        "command_latency[0]*1e3",
        "command_latency[1]*1e3",
        "linear_scale[0]",
        "linear_scale[1]",
    ),
    # ---- Shipped profiles
    p(
        "box {:.2f} m/s, {:.2f} rad/s;\n  driver truncation {:.2f}; body constraint {:.4f} m/s, {:.3f} rad/s; "
        "a {:.0f} ms motor loop",
        "BURGER.max_linear",
        "BURGER.max_angular",
        "BURGER.truncate",
        "BURGER.body_max_linear",
        "BURGER.body_max_angular",
        "BURGER.motor_period*1e3",
    ),
    p(
        "clamped to {} units ( {:.4f} m/s) in whole units of {:.5f} m/s",
        "GOAL_LIMIT_UNITS",
        "BURGER.wheel_limit",
        "BURGER.wheel_quantum",
    ),
    p("refusal beyond {} units ( {:.4f} m/s)", "SERVO_LIMIT_UNITS", "BURGER.servo_limit"),
    p("( {:.1f}, the Gazebo classic TurtleBot3 model's", "BURGER.wheel_acceleration"),
    p(
        "a {:.0f} ms motor loop, each wheel clamped to {} units ( {:.4f} m/s, no",
        "BURGER_ROS1.motor_period*1e3",
        "WHEEL_LIMIT_UNITS",
        "BURGER_ROS1.wheel_limit",
    ),
    p("( {:.1f}), odometry at {:.0f} Hz", "GAZEBO.linear_acceleration", "GAZEBO.pose.rate_hz"),
    p(
        "the box |u_1| <= {:.2f}, |u_2| <= {:.2f} with no imperfection",
        "IDEAL.max_linear",
        "IDEAL.max_angular",
    ),
    # ---- Selecting a profile: the flag's value (the CLI's const, checked below)
    p("= {:.2f}, the driver's step |", "DRIVER_TRUNCATION"),
    # ---- Worked example
    p("v = {:.2f} m/s and omega = {:.2f} rad/s, on the", "BURGER.max_linear", "BURGER.max_angular"),
    p("(d = {:.3f} m, so", "BURGER.separation"),
    worked("so d/2 = {:.2f} m):", "half"),
    p("omega, {:.4f} m/s and {:.3f} rad/s, so the", "BURGER.body_max_linear", "BURGER.body_max_angular"),
    worked("the corner becomes ({:.4f}, {:.3f}).", "v", "w"),
    worked(
        "Wheel speeds: {:.4f} + {:.2f} x {:.3f} = **{:.4f}** m/s (right) and {:.4f} - {:.4f} = **{:g}** m/s",
        "v",
        "half",
        "w",
        "right",
        "v",
        "half_w",
        "left",
    ),
    worked(
        "Per-wheel clamp to {:.4f} m/s (the servo's limit, tighter than the board's {:.4f}): the right\n"
        "   wheel becomes **{:.4f}**, the left stays **{:g}**.",
        "limit",
        "board_limit",
        "right_clamped",
        "left_clamped",
    ),
    worked(
        "v = {:.4f} / 2 = **{:.4f}** m/s, omega = {:.4f} / {:.3f} = **{:.4f}** rad/s.",
        "right_clamped",
        "clipped_v",
        "right_clamped",
        "d",
        "clipped_w",
    ),
    worked(
        "truncated to {:.2f} steps that is ({:.2f}, {:.2f}), whose wheels", "step", "lattice_v", "lattice_w"
    ),
    worked("This ({:.2f}, {:.2f}) is the command the controller publishes", "published_v", "published_w"),
    worked("(omega / v is {:.1f} rad/m\ninstead of {:.1f})", "published_ratio", "asked_ratio"),
    worked(
        "Driver truncation to {:.2f} steps: ({:.2f}, {:.2f}); the body", "step", "truncated_v", "truncated_w"
    ),
    worked(
        "Wheels: {:.2f} +- {:.2f} x {:.2f} = {:.4f} and {:.4f} m/s, i.e. {:.2f} and {:.2f} goal-velocity\n"
        "   units, cast to {:d} and {:d} units = {:.5f} and {:.5f} m/s.",
        "truncated_v",
        "half",
        "truncated_w",
        "wheel_right",
        "wheel_left",
        "units_right",
        "units_left",
        "cast_right",
        "cast_left",
        "goal_right",
        "goal_left",
    ),
    worked("Motion: v = {:.5f} m/s, omega = {:.5f} rad/s.", "motion_v", "motion_w"),
    p("Had the raw ({:.2f}, {:.2f}) been sent", "BURGER.max_linear", "BURGER.max_angular"),
    worked(
        "constrained it to ({:.4f},\n{:.3f}) and clamped the right wheel's goal of {:.2f} units to {:d}, "
        "a goal beyond the servo's {:d}",
        "v",
        "w",
        "raw_units",
        "raw_clamped_units",
        "servo_units",
    ),
    p("controller's log would claim ({:.2f}, {:.2f})", "BURGER.max_linear", "BURGER.max_angular"),
]

# numbers the page sets itself, no record holds: each with its reason
STATED = {
    "(0.033 x 2 pi x 61 / 60)": "the firmware's formula of its v limit (turtlebot3.cpp: wheel radius 0.033 m, "
    "model_motor_rpm 61), as controllers/profiles.py writes BURGER_FIRMWARE_LINEAR; checked below to be it",
    "/ 0.080)": "the firmware's divisor of its omega limit, as controllers/profiles.py writes "
    "BURGER_FIRMWARE_ANGULAR; checked below to be it",
    "command_latency = 0.003 s is simulated as 2 controller\nperiods = 0.004 s (dt_ctrl = 0.002 s)": "an example "
    "of the warning: its latency and controller period are the example's input, 0.004 s their rounding "
    "(tests/test_simulator.py checks this exact message)",
}
# figures that no record or code holds, kept out of the assertion by their quote, each with why:
# none (the measured figures of former runs that no record holds are in docs/changelog.md)
UNBACKED: dict[str, str] = {}


def _page() -> str:
    with open(f"{docblocks.ROOT}/{PAGE}", encoding="utf-8") as fh:
        return fh.read()


def test_every_decimal_number_of_docs_robot_profile_is_a_named_figure():
    rest = prose(_page())  # without the generated blocks (each checked whole elsewhere) and the code
    assert_every_figure_named(rest, FIGURES, STATED | UNBACKED)


def test_each_generated_block_of_docs_robot_profile_is_one_a_test_renders_from_its_record():
    """prose() drops every generated block; each of the page's is one that tests/test_docblocks.py
    (docblocks.BLOCKS) checks to be exactly its record's rendering."""
    on_page = set(re.findall(r"<!-- ([\w:-]+):begin -->", _page()))
    checked = {n for n, (page, _) in docblocks.BLOCKS.items() if page == PAGE}
    assert on_page and on_page <= checked, sorted(on_page - checked)


def test_the_stated_formulas_and_the_named_rows_are_what_the_page_says():
    """The firmware's formulas the page writes are the code's settings exactly; the rows and the
    defaults named above are the ones the sentences mean."""
    assert 0.033 * 2.0 * math.pi * 61 / 60 == BURGER.body_max_linear == profiles.BURGER_FIRMWARE_LINEAR
    assert profiles.BURGER_FIRMWARE_LINEAR / 0.080 == BURGER.body_max_angular
    assert inspect.signature(identify).parameters["window"].default == identify.__defaults__[2]
    wd = docblocks.read_record(f"{docblocks.ROOT}/{WD}")
    for i, plant in ((LAG_01, "wheel lag 0.1 s"), (LAG_005, "wheel lag 0.05 s")):
        assert (wd["closed_loop"][i]["plant"], wd["closed_loop"][i]["controller"]) == (
            plant,
            "the file's (burger)",
        )
    assert wd["closed_loop"][LAG_005]["field"]["converged"] == 32.0  # every start on every seed
    assert 4 * (32 - wd["closed_loop"][LAG_01]["field"]["converged"]) == 1  # one run of 128 lost
    mujoco = wd["identification"]["mujoco"]
    assert mujoco["best"] == "instant"
    assert all(
        v is None
        for s in ("wheel_acceleration", "wheel_time_constant")
        for v in mujoco["fits"][s]["fitted"].values()
    )
    row = docblocks.read_record(f"{docblocks.ROOT}/{LS}")["rows"][SETTLE_03_LAG_01]
    assert (row["rule"], row["runs"] - row["converged"]) == ("settle 0.3 s", 2)  # two runs rest outside
    file_rule = docblocks.read_record(f"{docblocks.ROOT}/{LS}")["rows"][0]
    assert file_rule["rule"] == "file's rule"
    assert file_rule["stop"] == docblocks.read_record(f"{docblocks.ROOT}/{V}")["controller"]["stop"]


def test_the_truncate_flag_sets_the_drivers_step():
    from lyapopt_cli._common import add_robot_options

    parser = argparse.ArgumentParser()
    add_robot_options(parser)
    assert float(parser.parse_args(["--truncate"]).truncate) == profiles.DRIVER_TRUNCATION


def test_the_worked_example_is_the_firmware_path_the_page_describes():
    """The corner is outside the wheel diamond, the servo's limit is the tighter, the left wheel
    is at 0 (so v = right / 2), the lattice point's goals are accepted, the published command is
    less than half of each input asked for, and the raw corner's goal is clamped and refused."""
    w = WORKED
    assert w["right"] > w["limit"] == BURGER.servo_limit < BURGER.wheel_limit and w["left"] == 0.0
    assert (w["truncated_v"], w["truncated_w"]) == (w["lattice_v"], w["lattice_w"])
    assert abs(w["goal_right"]) <= BURGER.servo_limit and abs(w["goal_left"]) <= BURGER.servo_limit
    assert w["published_v"] < BURGER.max_linear / 2 and w["published_w"] < BURGER.max_angular / 2
    assert (
        w["raw_clamped_units"] == profiles.GOAL_LIMIT_UNITS > w["servo_units"] == profiles.SERVO_LIMIT_UNITS
    )
    assert FAMILY["linear_scale"] == FAMILY["angular_scale"]  # "scales": both


def test_the_worked_example_is_what_the_codes_firmware_path_gives():
    """The page's step-by-step arithmetic (WORKED) against controllers.robot itself: the command
    the controller publishes for the box's corner, the wheel goals the board sends for it, and
    the motion those goals make."""
    import jax.numpy as jnp
    import numpy as np

    from controllers import robot

    w = WORKED
    corner = jnp.array([BURGER.max_linear, BURGER.max_angular])
    pub = np.asarray(robot.published(corner, BURGER))
    np.testing.assert_allclose(pub, [w["published_v"], w["published_w"]], rtol=0, atol=1e-12)
    goals = np.asarray(robot.wheel_commands(jnp.asarray(pub), BURGER))
    np.testing.assert_allclose(goals, [w["goal_right"], w["goal_left"]], rtol=0, atol=1e-12)
    motion = np.asarray(robot.from_wheels(goals[0], goals[1], BURGER.separation))
    np.testing.assert_allclose(motion, [w["motion_v"], w["motion_w"]], rtol=0, atol=1e-12)

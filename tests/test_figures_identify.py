"""docs/identify.md: every decimal number of the page's prose is held by name, exactly: a field of a
record (benchmarks/records/your_robot/identify.json), a setting the code defines (the identify
package's thresholds and defaults, the drive's envelope, the Burger's profile) or a module-level
constant of the tests that pin it (tests/test_identify.py, tests/test_identify_bounds.py); the
rest is listed below as stated by the page or as unbacked, each with its reason.

The page has no table rendered from a record; its generated block (the lyapopt-tb3-excite
parameters, checked by tests/test_excitation.py) is not prose."""

from __future__ import annotations

import math
from pathlib import Path

from records import Figure, assert_every_figure_named, prose

PAGE = Path(__file__).resolve().parents[1] / "docs" / "identify.md"

ID = "controllers.field.identify"  # the package re-exports the thresholds of .fit and .observability
RUN = "benchmarks/records/your_robot/identify.json"  # an identify run at the default --step
HIDDEN = "test_identify:HIDDEN"  # the simulated robot's hidden fields (the drive test's truth)
PARAMETERS = "lyapopt_tb3.drive_loop:PARAMETERS"  # lyapopt-tb3-excite's declared parameters
TOLERANCE = 2  # the index of `tolerance` in PARAMETERS (checked below)


def _code(quote: str, name: str, field: str = "") -> Figure:
    return Figure(quote, f"{ID}:{name}", (field,))


FIGURES = [
    # -- the identification drive in one process (tests/test_identify.py pins its fit)
    Figure(
        "fits command_latency {:.5f} s, and every field lands\nwithin {:.2f} stated errors",
        "test_identify:DRIVE_FIT",
        ('["command_latency"]', '["worst_errors"]'),
    ),
    # -- the replay, the windows, the fit: identify's defaults and thresholds
    _code("steps of  ({:g} s), each cut", "identify", "__defaults__[1]"),  # step
    _code("windows of  s ({:g} s):", "identify", "__defaults__[2]"),  # window
    _code("times  ({:g} m/rad;", "identify", "__defaults__[3]"),  # heading_weight
    _code("markedly ({:g} %) lower", "RESTART_GAIN", "*100"),
    # -- determined or not
    _code("every pose within {:g} mm and", "MOTION_DISTANCE", "*1e3"),
    _code("and {:g} rad of the first", "MOTION_TURN"),
    _code("{:g} s of linear commands", "EXCITED_S"),
    _code("{:g} s of turning", "EXCITED_S"),
    _code("{:g} s in all (any limit above every command", "LIMIT_S"),
    _code("ramp for less than {:g} s in all", "RAMP_S"),
    _code("error above {:g} % of the field's value", "RELATIVE_ERROR", "*100"),
    _code("({:g} ms for the latency)", "LATENCY_ERROR", "*1e3"),
    Figure("({:.2f} ms at the default", RUN, ("timing.resolution_s*1e3",)),
    _code("at the default {:g} ms:", "identify", "__defaults__[1]*1e3"),
    Figure("resolution ({:.2f} ms for the 4 ms step", RUN, ("timing.resolution_s*1e3",)),
    # -- what is written
    _code("10 % (the scales are not known yet) for {:g} s in all", "LIMIT_S"),
    Figure(
        "refuses every goal\n  beyond {:.4f} m/s would leave", "controllers.profiles:BURGER", ("servo_limit",)
    ),
    _code("by 2 % for {:g} s in all)", "LIMIT_S"),
    _code("replay the recording within {:g} times the fit's", "REPLAY_RATIO"),
    _code("at least\n{:g} s later", "SEEN_S"),
    _code("more\nthan {:g} s left out", "SEEN_S", "*2"),
    _code("(times the margin) for {:g} s in all", "LIMIT_S"),
    # the case of issue 30 (tests/test_identify_bounds.py)
    Figure("with a latency of {:g} s) driven", "test_identify_bounds:FAST", ("command_latency",)),
    Figure("(wheels clamped at {:.4f} m/s)", "controllers.profiles:BURGER_CLAMP", ("wheel_limit",)),
    _code("within\n{:g} times the fit's own error", "REPLAY_RATIO"),
    Figure("the angular constraint, {:.3f} rad/s", "controllers.profiles:BURGER", ("body_max_angular",)),
    # -- output
    Figure("slower than {:g} mm/s", "controllers.field.identify.replay:STILL_SPEED", ("*1e3",)),
    Figure("and {:g} rad/s), with", "controllers.field.identify.replay:STILL_TURN", ("",)),
    # -- the identification drive
    Figure("at the box's {:.2f} (", "controllers.profiles:BURGER_MAX_ANGULAR", ("",)),
    Figure("beyond burger's {:.4f})", "controllers.profiles:BURGER", ("servo_limit",)),
    Figure("the box's {:.2f} m/s, reversed", "controllers.profiles:BURGER_MAX_LINEAR", ("",)),
    Figure("stop within , {:g} m;", PARAMETERS, (f"[{TOLERANCE}].default",)),
    Figure("longer\nthan {:g} s ends the drive", "controllers.field.excitation:RETURN_TIMEOUT", ("",)),
    Figure("following at {:g} m/s^2", "controllers.field.excitation:ENVELOPE", ("[1].wheel_acceleration",)),
    Figure("by {:g} s of rest", "controllers.field.excitation:SETTLE", ("",)),
    Figure("(down to {:g} s;", "controllers.field.excitation:MIN_RUN", ("",)),
    # recovered on the simulated robot: the truth is the drive test's hidden fields
    Figure("quanta = {:.5f} m/s", "controllers.profiles:BURGER_CLAMP", ("wheel_quantum*252.5",)),
    Figure("the cell holds\n{:g})", HIDDEN, ("wheel_limit",)),
    Figure("the robot's {:g} ms:", HIDDEN, ("command_latency*1e3",)),
    Figure("one wheel unit ({:.2f} mm/s)", "controllers.profiles:BURGER_CLAMP", ("wheel_quantum*1e3",)),
    # -- limits
    Figure("inside the {:.4f} m/s diamond", "controllers.profiles:BURGER", ("servo_limit",)),
    Figure("the {:g} ms motor loop", "controllers.profiles:BURGER", ("motor_period*1e3",)),
    Figure("its mean delay of {:g} ms", "controllers.profiles:BURGER", ("motor_period*500",)),
]

# numbers the page itself sets
STATED = {
    "3 ms / sqrt 12 = 0.87 ms": "a formula: the spread of the test's delays, uniform on 0 to 3 ms",
    "(252.5 quanta": "the centre of the quantum cell of the truth's 0.2 m/s (checked below)",
}

# figures no record or named constant holds (left out of the check, each with why; a number not
# here nor in FIGURES nor in STATED fails the test)
UNBACKED = {
    # benchmarks/identify_drive.py: its truth is set inside main() and its output is not kept as a record
    "latency 0.03 s,\nlimit 0.2 m/s, acceleration 0.8 m/s^2, scales 0.95 / 1.04": "identify_drive.py's truth, local",
    "| 18 s | command_latency | 0.03 | 0.029864 | 0.00027 | 0.00028 | 0.0012 | 8/8 |": "identify_drive.py, no record",
    "| 18 s | wheel_limit | 0.2 | 0.20002 | 0.00056 | 0.00052 | 0.00052 | 8/8 |": "identify_drive.py, no record",
    "| 18 s | wheel_acceleration | 0.8 | 0.80028 | 0.0026 | 0.0024 | 0.0025 | 8/8 |": "identify_drive.py, no record",
    "| 18 s | linear_scale | 0.95 | 0.94925 | 0.0027 | 0.0026 | 0.0023 | 7/8 |": "identify_drive.py, no record",
    "| 18 s | angular_scale | 1.04 | 1.0391 | 0.0021 | 0.0022 | 0.0021 | 8/8 |": "identify_drive.py, no record",
    "| 40 s | command_latency | 0.03 | 0.029991 | 0.00023 | 0.00022 | 0.0012 | 8/8 |": "identify_drive.py, no record",
    "| 40 s | wheel_limit | 0.2 | 0.19982 | 0 (one cell) | 0.00018 | 0.00028 | 8/8 |": "identify_drive.py, no record",
    "| 40 s | wheel_acceleration | 0.8 | 0.79985 | 0.0011 | 0.0010 | 0.0018 | 8/8 |": "identify_drive.py, no record",
    "| 40 s | linear_scale | 0.95 | 0.94983 | 0.00049 | 0.00049 | 0.00091 | 8/8 |": "identify_drive.py, no record",
    "| 40 s | angular_scale | 1.04 | 1.0399 | 0.00046 | 0.00044 | 0.00064 | 8/8 |": "identify_drive.py, no record",
    # tests/test_identify_bounds.py: the cases' inputs and pins are literals inside the tests
    "up to 0.6 m/s (16 s,": "the teleop levels of _fast_commands",
    "(at least the 0.6 m/s the robot did)": "the test's 0.6 - 0.005 bound, inline",
    "2.5 rad/s commanded": "the teleop levels of _fast_commands",
    "beyond a 0.2 m/s limit with a linear scale of\n0.95": "the truth of the trade test, local",
    "product 0.19": "pinned inline (pytest.approx(0.19))",
    # controllers/field/excitation.py: the holds are literals of _segments, the heading of homing()
    "in place at 0.5, 1.2, 2.0 rad/s": "literals of excitation._segments",
    "(0.227 m/s,": "derived: the box's turn rate times half the separation",
    "out and back at 0.1 and 0.16 m/s": "literals of excitation._segments",
    "| 0.05 m/s and 0.6 rad/s for 0.3 s from rest |": "literals of excitation._segments",
    "(0.12, 2.0), (0.12, -2.0), (-0.1, 2.4)": "literals of excitation._segments",
    "| 0.015, 0.025 m/s and 0.15 rad/s |": "literals of excitation._segments",
    "off by more than 0.3\nrad": "a literal of excitation.homing",
}


def test_every_figure_of_the_page_is_named():
    text = prose(PAGE.read_text())
    assert FIGURES, "no figure named"
    assert_every_figure_named(text, FIGURES, {**STATED, **UNBACKED})


def test_the_named_settings_are_the_ones_the_page_means():
    """The index of a tuple a figure reads, and the page's cell arithmetic."""
    from lyapopt_tb3.drive_loop import PARAMETERS as DECLARED
    from test_identify import HIDDEN as TRUTH

    from controllers.profiles import BURGER_CLAMP

    assert DECLARED[TOLERANCE].name == "tolerance"
    assert math.floor(TRUTH.wheel_limit / BURGER_CLAMP.wheel_quantum) + 0.5 == 252.5

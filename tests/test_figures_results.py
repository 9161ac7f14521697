"""docs/results.md, docs/commands.md and docs/robot.md: every decimal number of each page's prose
held by name, exactly (tests/records.py: Figure, prose, unnamed_figures).

A figure names the record field (benchmarks/records/*.json, written by the script of the same name
under benchmarks/) or the code setting (``module:NAME``) that it quotes. The generated tables of
docs/results.md are left out by ``prose``; tests/test_docblocks.py checks each of them to be its
record's rendering (the test below checks that each block of the page is one of those). A figure
a page computes from its source (a sample standard deviation over seeds, a quotient of two
settings) is in DERIVED, computed here from that source. STATED holds what a page sets itself
(an example's input) and the facts of another project's source code that our code does not hold,
each with its reason. A decimal number that no quote covers fails the test.
"""

from __future__ import annotations

import math
import re
import statistics
from pathlib import Path

import numpy as np
from records import Figure, assert_every_figure_named, prose, read_record

from controllers import driftless, profiles, servo
from studies import docblocks

ROOT = Path(__file__).resolve().parents[1]

REALISM = "benchmarks/records/realism_table.json"  # benchmarks/realism_table.py
STOPS = "benchmarks/records/stops.json"  # benchmarks/stops.py
REPRODUCE = "benchmarks/records/reproduce_paper.json"  # benchmarks/reproduce_paper.py
RETUNE = "benchmarks/records/firmware_retune.json"  # benchmarks/firmware_retune.py
WHEELS = "benchmarks/records/wheel_dynamics.json"  # benchmarks/wheel_dynamics.py

PROFILES = "controllers.profiles:"
BURGER = PROFILES + "BURGER"  # the default robot: the ROS 2 Burger (docs/robot.md, "The firmware path")
BURGER_ROS1 = PROFILES + "BURGER_ROS1"
IDEAL = PROFILES + "IDEAL"
TARGETS = "controllers.tune.report:TARGETS"  # tune's targets (the field's median 7.0 s)
PRESETS = "controllers.presets:PRESETS"
SETTINGS = "controllers.settings:Settings"  # the simulator's defaults (dataclass fields)
DRIFTLESS = "controllers.driftless:DEFAULTS"  # evaluate / simulate --system defaults
RING_RADIUS = "controllers.starts:RING_RADIUS"
# the tolerances of float32 against float64 (tests/test_simulator.py, its parametrize: mode, t_tol, rel_tol)
FLOAT32 = "test_simulator:test_float32_control_changes_metrics_within_the_stated_tolerance"
FLOAT32_CONTINUOUS = "pytestmark[0].args[1][1]"
# the worst t_conv from the unit sphere at the command line's defaults (tests/test_driftless.py)
SPHERE = "test_driftless:test_closed_loop_converges_from_the_sphere"


def _page(page: str) -> str:
    return (ROOT / page).read_text(encoding="utf-8")


def _index(source: str, key: str = "rows", **match) -> int:
    """The index of the one row of ``source``'s list ``key`` whose fields are ``match``."""
    rows = read_record(str(ROOT / source))[key]
    found = [i for i, r in enumerate(rows) if all(r[k] == v for k, v in match.items())]
    assert len(found) == 1, (source, match, found)
    return found[0]


def realism(imperfection: str, profile: str, mode: str) -> str:
    """The path of a row of the realism table (P3 under one imperfection on one base profile)."""
    return f"rows[{_index(REALISM, imperfection=imperfection, profile=profile, mode=mode)}]."


def stops(rule: str, wheels: str) -> str:
    return f"rows[{_index(STOPS, rule=rule, wheels=wheels)}]."


# ---- docs/results.md ------------------------------------------------------------------------

TRUNCATION_ROW = "truncate 0.01"  # the imperfections the page names by their row
WHEELS_ROW = "wheel acceleration 2 m/s^2"
LATENCY_ROWS = ("pose latency 10 ms", "command latency 10 ms", "poses at 20 Hz")

RESULTS = [
    # the intro: the ideal box
    Figure("is the box |u_1| <= {:g} m/s,\n|u_2| <= {:g} rad/s", IDEAL, ("max_linear", "max_angular")),
    # The published presets (the record's burger is the former model, burger-clamp)
    Figure("the driver's {:g} m/s step", REPRODUCE, ("plants.burger.profile.truncate",)),
    # Realism
    Figure("from the published start at {:g} ms, {:g} s", REALISM, ("dt*1e3", "T")),
    Figure(
        '"{}" and "{}" replace',
        REALISM,
        (
            realism(TRUNCATION_ROW, "ideal", "sampling") + "imperfection",
            realism(WHEELS_ROW, "ideal", "sampling") + "imperfection",
        ),
    ),
    Figure("P3's tolerance is {:g} cm and {:g} rad", PRESETS, ("P3.tol_position*100", "P3.tol_heading")),
    Figure(
        "the truncation on the box, {:.3f} s to {:.3f} s",
        REALISM,
        (
            realism("none", "ideal", "sampling") + "t_conv",
            realism(TRUNCATION_ROW, "ideal", "sampling") + "t_conv",
        ),
    ),
    Figure(
        "poses leave it {:.1f} to {:.1f} mm from the goal after {:g} s on every plant",
        REALISM,
        (
            realism("pose latency 10 ms", "burger", "continuous") + "final_error*1e3",
            realism("poses at 20 Hz", "ideal", "continuous") + "final_error*1e3",
            "T",
        ),
    ),
    Figure(
        "(their firmware path alone, {:.1f} and\n  {:.1f} mm)",
        REALISM,
        (
            realism("none", "burger", "continuous") + "final_error*1e3",
            realism("none", "burger-instant", "continuous") + "final_error*1e3",
        ),
    ),
    Figure(
        "(final error {:.1f} +- {:.1f} mm on the box)",
        REALISM,
        tuple(
            realism("pose noise 1 mm, 0.01 rad", "ideal", "sampling") + k
            for k in ("final_error*1e3", "final_error_sd*1e3")
        ),
    ),
    Figure(
        "(P3\n  sampling {:.3f} s against {:.3f} s)",
        REALISM,
        (
            realism("none", "burger", "sampling") + "t_conv",
            realism("none", "burger-instant", "sampling") + "t_conv",
        ),
    ),
    Figure(
        '"saturated" reads {:.3f} on both Burgers',
        REALISM,
        (realism("none", "burger", "sampling") + "saturated_fraction",),
    ),
    # The tuned controller: where the shipped file stops (stops.py)
    Figure("the tolerance is {:g} mm and\n{:g} rad", STOPS, ("tol_position*1e3", "tol_heading")),
    Figure("up to {:.2f} mm from the\ngoal", STOPS, (stops("immediate", "1 m/s^2") + "worst_stop_error_mm",)),
    Figure(
        "the median t_conv is {:.3f} +- {:.3f} s on the default wheels",
        STOPS,
        (
            stops("file's rule", "1 m/s^2") + "median_t_conv",
            stops("file's rule", "1 m/s^2") + "median_t_conv_sd",
        ),
    ),
    # Laws, each tuned: the driver's truncation of the default robot
    Figure("is cut to zero below {:g} m/s", BURGER, ("truncate",)),
    # What holds the shipped law back
    Figure("No V family reached a median of {:.1f} s from ring32", TARGETS, ("field.median",)),
    Figure("the servo's {:.2f} m/s", BURGER, ("servo_limit",)),
    Figure("a median of {:.1f} s on the Burger", TARGETS, ("field.median",)),
    # Single precision
    Figure(
        "continuous mode t_conv to {:g} s and path, effort and chattering to {:g} %",
        FLOAT32,
        (FLOAT32_CONTINUOUS + "[1]", FLOAT32_CONTINUOUS + "[2]*100"),
    ),
    # Closed-loop scoring of candidates: score --closed-loop's ring
    Figure("the circle of radius {:g} m:", RING_RADIUS, ("",)),
]
RESULTS_STATED: dict[str, str] = {}  # the page sets no decimal of its own
RESULTS_UNBACKED: dict[str, str] = {}  # every figure of the page is named


def test_every_figure_of_docs_results_is_named():
    assert RESULTS, "no figures: the check would be empty"
    rest = prose(_page("docs/results.md"))  # without the generated tables (each checked whole) and the code
    assert_every_figure_named(rest, RESULTS, RESULTS_STATED | RESULTS_UNBACKED)


def test_each_generated_block_of_docs_results_is_one_rendered_from_its_record():
    """prose() drops every generated block; each of the page's is one that tests/test_docblocks.py
    checks to be exactly its record's rendering (docblocks.BLOCKS)."""
    on_page = set(re.findall(r"<!-- ([\w:-]+):begin -->", _page("docs/results.md")))
    checked = {n for n, (p, _) in docblocks.BLOCKS.items() if p == "docs/results.md"}
    assert on_page and on_page == checked, sorted(on_page ^ checked)


def test_what_docs_results_reads_off_the_realism_table_is_the_whole_table():
    """The realism record is P3's; the range of final errors the page quotes for latency and the
    pose rate in continuous mode is the smallest and largest of those rows on every plant; every
    row on a Burger is saturated at every update; the farthest stop quoted is the farthest of all."""
    rec = read_record(str(ROOT / REALISM))
    assert rec["preset"] == "P3"
    errors = [
        r["final_error"]
        for r in rec["rows"]
        if r["imperfection"] in LATENCY_ROWS and r["mode"] == "continuous"
    ]
    assert len(errors) == 3 * len(LATENCY_ROWS) and all(r is not None for r in errors)
    least = rec["rows"][
        _index(REALISM, imperfection="pose latency 10 ms", profile="burger", mode="continuous")
    ]
    most = rec["rows"][_index(REALISM, imperfection="poses at 20 Hz", profile="ideal", mode="continuous")]
    assert (least["final_error"], most["final_error"]) == (min(errors), max(errors))
    burgers = [r["saturated_fraction"] for r in rec["rows"] if r["profile"] != "ideal"]
    assert burgers and all(f"{v:.3f}" == "1.000" for v in burgers)
    rows = read_record(str(ROOT / STOPS))["rows"]  # "up to 8.46 mm": the farthest stop of every row
    assert rows[_index(STOPS, rule="immediate", wheels="1 m/s^2")]["worst_stop_error_mm"] == max(
        r["worst_stop_error_mm"] for r in rows
    )


# ---- docs/commands.md -----------------------------------------------------------------------

KEPT = _index(RETUNE, "table", file="kept", robot="burger")  # the shipped file in the field on burger
OWN = _index(WHEELS, "closed_loop", plant="per-wheel 1 m/s^2", controller="the file's (burger)")

COMMANDS = [
    # score --closed-loop and simulate: the controller period's default, the ring
    Figure("[--dt-ctrl {:g}]", SETTINGS, ("dt_ctrl",)),
    Figure("the circle of radius {:g} m around the goal", RING_RADIUS, ("",)),
    Figure("(s, default {:g}; in sampling", SETTINGS, ("dt_ctrl",)),
    # evaluate examples/tuned.json from ring32: on its own profile, seed 0 (wheel_dynamics.py's
    # "no noise" run of the file on burger), and in the field over 4 seeds (firmware_retune.py's kept file)
    Figure(
        "on its own profile (burger) 32/32,\nmedian {:.3f} s, worst {:.3f} s",
        WHEELS,
        (f'closed_loop[{OWN}]["no noise"].median_t_conv', f'closed_loop[{OWN}]["no noise"].worst_t_conv'),
    ),
    Figure("farthest\nrest {:.2f} mm", RETUNE, (f"table[{KEPT}].farthest_rest_mm",)),
    # evaluate / simulate --system: the defaults (controllers.driftless.DEFAULTS)
    Figure(
        "[--gamma {:g}] [--eps {:g}] [--k1 {:g}] [--mode sampling|continuous]\n[--dt-ctrl {:g}] [--substeps {}] [--tol {:g}]",
        DRIFTLESS,
        ("gamma", "eps", "k1", "dt_ctrl", "substeps", "tol"),
    ),
    Figure("The gains default to gamma {:g}, eps {:g} s, k1 = k2 = {:g}", DRIFTLESS, ("gamma", "eps", "k1")),
    Figure(
        "\n{:g} ms, {} RK4 steps, and the tolerance |x| <= {:g} (Euclidean)",
        DRIFTLESS,
        ("dt_ctrl*1e3", "substeps", "tol"),
    ),
    Figure(
        "brockett 12/12, worst t_conv\n{:.3f} s; brockett3 24/24, worst {:.3f} s",
        SPHERE,
        ("pytestmark[0].args[1][0][1]", "pytestmark[0].args[1][1][1]"),
    ),
]


def _kept_seeds() -> list[dict]:
    return read_record(str(ROOT / RETUNE))["table"][KEPT]["seeds"]


def commands_derived() -> dict[str, str]:
    """evaluate prints, over two or more seeds, the mean +- sample standard deviation across seeds
    of the per-seed median and worst t_conv (docs/commands.md, "lyapopt evaluate")."""
    seeds = _kept_seeds()
    median = [s["median"] for s in seeds]
    worst = [s["worst"] for s in seeds]
    said = (
        f"median {statistics.mean(median):.3f} ± {statistics.stdev(median):.3f} s, "
        f"worst {statistics.mean(worst):.3f} ± {statistics.stdev(worst):.3f} s"
    )
    return {said: f"{RETUNE}: table[{KEPT}].seeds, mean and sample sd of the per-seed median and worst"}


COMMANDS_STATED: dict[str, str] = {}  # the page sets no decimal of its own outside its code
COMMANDS_UNBACKED: dict[str, str] = {}  # none left: the unbacked figures were reworded away


def test_every_figure_of_docs_commands_is_named():
    assert COMMANDS, "no figures: the check would be empty"
    rest = prose(_page("docs/commands.md"))
    covered = COMMANDS_STATED | commands_derived() | COMMANDS_UNBACKED
    assert_every_figure_named(rest, COMMANDS, covered)


def test_the_field_run_docs_commands_quotes_is_the_shipped_files_on_every_record():
    """32/32 on each seed; the per-seed means of firmware_retune.py's kept file are those of
    wheel_dynamics.py's field run of examples/tuned.json on burger (recorded after the last change
    of the file), so both records hold the same runs."""
    seeds = _kept_seeds()
    assert len(seeds) == 4 and all(s["converged"] == 32 for s in seeds)
    field = read_record(str(ROOT / WHEELS))["closed_loop"][OWN]["field"]
    assert field["seeds"] == 4 and field["converged"] == 32
    assert math.isclose(field["median_t_conv"], statistics.mean(s["median"] for s in seeds), abs_tol=1e-9)
    assert math.isclose(field["worst_t_conv"], statistics.mean(s["worst"] for s in seeds), abs_tol=1e-9)
    assert driftless.DEFAULTS["mode"] == "sampling"


# ---- docs/robot.md --------------------------------------------------------------------------

WHEEL_RADIUS = "controllers.physics.burger:WHEEL_RADIUS"  # the Burger's wheel (its URDF)
XL430 = "controllers.servo:XL430_11V1"  # the XL430-W250 at 11.1 V (its specifications)

ROBOT = [
    # TurtleBot3 Burger
    Figure("own tools use {:.2f} m/s and {:.2f} rad/s", BURGER, ("max_linear", "max_angular")),
    Figure("d = {:.3f} m; wheel radius", BURGER, ("separation",)),
    Figure("wheel radius {:.3f} m.", WHEEL_RADIUS, ("",)),
    Figure("caps ({:.4f} m/s and\n  {:.3f} rad/s)", BURGER, ("body_max_linear", "body_max_angular")),
    Figure(
        "next section ({:.4f} m/s per wheel: at most {:.4f} m/s straight ahead",
        BURGER,
        ("servo_limit", "servo_limit"),
    ),
    Figure(
        "(stall torque {:g} N m,\n  no-load speed 57 rev/min at {:g} V)", XL430, ("stall_torque", "voltage")
    ),
    Figure("{:.1f} (per wheel,\n  m/s^2)", BURGER, ("wheel_acceleration",)),
    Figure("{:.1f} on the body's v, rising only", PROFILES + "GAZEBO", ("linear_acceleration",)),
    # The firmware path
    Figure("steps of {:g} m/s and\n   {:g} rad/s", BURGER, ("truncate", "truncate")),
    Figure("/ 60 = {:.4f} m/s and", BURGER, ("body_max_linear",)),
    Figure("= {:.3f} rad/s (the same file", BURGER, ("body_max_angular",)),
    Figure("(d = {:.3f} m)", BURGER, ("separation",)),
    Figure("VELOCITY_CONSTANT_VALUE = {} goal-velocity units", PROFILES + "VELOCITY_CONSTANT", ("",)),
    Figure("for the {:.3f} m\n   wheel)", WHEEL_RADIUS, ("",)),
    Figure("the XM430's:\n   {:.4f} m/s)", BURGER, ("wheel_limit",)),
    Figure("one unit is {:.5f} m/s", BURGER, ("wheel_quantum",)),
    Figure("units by default ({:.4f} m/s;", BURGER, ("servo_limit",)),
    Figure("So {:.2f}\n   m/s straight ahead", BURGER, ("max_linear",)),
    Figure("(0, {:.2f}) does not turn the robot", BURGER, ("max_angular",)),
    # The ROS 1 firmware: the ROS 2 driver's truncation it lacks, the same body constraint
    Figure("(no {:g} truncation)", BURGER, ("truncate",)),
    Figure(
        "constrained to the same {:.4f} m/s and {:.3f} rad/s",
        BURGER_ROS1,
        ("body_max_linear", "body_max_angular"),
    ),
    Figure("size: ({:.2f}, {:.2f}) becomes 0", BURGER_ROS1, ("max_linear", "max_angular")),
]


def robot_derived() -> dict[str, str]:
    """The page's arithmetic on the code's settings: the turn on the spot at the servo's limit and
    the XL430's velocity unit (controllers.servo.VELOCITY_UNIT, rad/s) in rev/min."""
    b = profiles.BURGER
    spot = f"2 x {b.servo_limit:.4f} / {b.separation:.3f} = {2 * b.servo_limit / b.separation:.2f} rad/s"
    unit = f"({servo.VELOCITY_UNIT / servo.RPM:.3f} rpm each"
    return {
        spot: "2 servo_limit / separation (controllers.profiles.BURGER)",
        unit: "controllers.servo.VELOCITY_UNIT / RPM",
    }


ROBOT_STATED = {
    "(0.29 becomes 28)": "an example of the driver's cast in double arithmetic (checked below)",
    "= 0.033 x 2 pi x 61 / 60": "the ROS 2 firmware's wheel_radius (OpenCR turtlebot3_ros2, turtlebot3.cpp 329; "
    "controllers/profiles.py computes BURGER_FIRMWARE_LINEAR from it)",
    "turning_radius 0.080": "the ROS 2 firmware's turning_radius (turtlebot3.cpp 341-344)",
    "(0.2, 0.2) is refused by the right wheel only": "an example command (checked below)",
    "Python 3.11": "the Python version of the check, not a figure",
}
ROBOT_UNBACKED: dict[str, str] = {}  # every figure of the page is named


def test_every_figure_of_docs_robot_is_named():
    assert ROBOT, "no figures: the check would be empty"
    rest = prose(_page("docs/robot.md"))
    covered = ROBOT_STATED | robot_derived() | ROBOT_UNBACKED
    assert_every_figure_named(rest, ROBOT, covered)


def test_the_worked_examples_of_docs_robot_are_the_firmwares_arithmetic():
    """The driver's cast (0.29 becomes 28); on the ROS 2 firmware 0.22 m/s straight ahead is 266
    units after the body constraint, beyond the servo's 265, and (0.2, 0.2) gives the right wheel
    272 units, the left one fewer than 265; on the ROS 1 firmware (0.22, 2.84) becomes 0 and 265."""
    b, k = profiles.BURGER, np.float32(profiles.VELOCITY_CONSTANT)
    assert int(0.29 * 100) == 28
    assert 0.033 * 2 * math.pi * 61 / 60 == profiles.BURGER_FIRMWARE_LINEAR
    assert profiles.BURGER_FIRMWARE_ANGULAR == profiles.BURGER_FIRMWARE_LINEAR / 0.080

    def units(v: float, w: float, body=(b.body_max_linear, b.body_max_angular)) -> tuple[int, int]:
        v, w = np.float32(min(v, body[0])), np.float32(min(w, body[1]))
        half = np.float32(b.separation / 2)
        return int((v - w * half) * k), int((v + w * half) * k)

    assert units(b.max_linear, 0.0) == (266, 266) and profiles.SERVO_LIMIT_UNITS == 265
    left, right = units(0.2, 0.2)
    assert right == 272 and left <= 265
    left, right = units(b.max_linear, b.max_angular)
    assert left == 0 and min(right, profiles.WHEEL_LIMIT_UNITS) == 265
    assert profiles.BURGER_ROS1.truncate == 0.0

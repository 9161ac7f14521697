"""Every figure of docs/tune.md held by name: each decimal number of the page's prose is a field of
the record, V file or code setting that the quote around it names, exactly as printed
(tests/records.py: Figure, unnamed_figures). The three tables rendered from records (the shipped
file's retune, your robot, the wall time of a run) are checked whole and taken out first.

A figure the page computes from a record or from the code (eps = 2 pi / omega, a difference of two
medians, a mean over seeds, the rotate-drive-rotate reference) is in DERIVED: computed here from
its source, pure Python, and it must be on the page as printed. What no record or code holds (two
literals of the code, a timing) is in UNBACKED with its reason; a number outside every quote fails
the test. The history of earlier searches, whose files and reports were replaced, is in
docs/changelog.md, not on the page."""

from __future__ import annotations

import math
import statistics
import sys
from pathlib import Path

import pytest
from records import Figure, assert_every_figure_named, prose, read_record

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import firmware_retune  # noqa: E402
import your_robot  # noqa: E402

PAGE = "docs/tune.md"
RETUNE = "benchmarks/records/firmware_retune.json"  # benchmarks/firmware_retune.py
YOURS = "benchmarks/records/your_robot.json"  # benchmarks/your_robot.py
SHIPPED_REPORT = "examples/tuned.report.json"  # the shipped file's report
CLAMP = "examples/tuned_clamp.json"  # the default run's V file ("The default run")
CLAMP_REPORT = "examples/tuned_clamp.report.json"  # its report: the table of "The default run"
TARGETS = "controllers.tune.report:TARGETS"
DEFAULTS = "lyapopt.defaults"
SPACE = "controllers.tune.space:Space"  # the search space's bounds (dataclass defaults)
OPTIONS = "controllers.tune.search:TuneOptions"

FORMER_CLAMP = (
    7  # firmware_retune.json table row: the former file (examples/tuned_clamp.json) on burger-clamp
)
RETUNE_FORMER_CLAMP = f"table[{FORMER_CLAMP}]"


def _report_row(source: str, i: int) -> Figure:
    """Row ``i`` of a tune report as "The default run" prints it: config, model, robot, mode,
    converged/starts, median and worst t_conv, median and worst ratio ("inf" where the report has
    none)."""
    row = read_record(source)["rows"][i]
    quote = "| {} | {} | {} | {} | {}/{} |"
    fields = [f"rows[{i}].{k}" for k in ("config", "model", "robot", "mode", "converged", "starts")]
    for key in ("median_t_conv", "worst_t_conv", "median_ratio", "worst_ratio"):
        if row[key] is None:
            quote += " inf |"
        else:
            quote += " {:.3f} |"
            fields.append(f"rows[{i}].{key}")
    return Figure(quote, source, tuple(fields))


FIGURES = [
    # -- The shipped file on the ROS 2 Burger --------------------------------------------------
    Figure("a stop margin of {:g} mm", RETUNE, ("kept_margin*1e3",)),
    Figure(
        "of {:g}, {:g}, {:g}, {:g} mm that converges", RETUNE, tuple(f"margins[{i}]*1e3" for i in range(4))
    ),
    Figure("its heading at rest just outside {:g} rad", CLAMP, ("controller.tol_heading",)),
    Figure(
        "converges from {}\nof {} (examples/tuned.report.json)",
        SHIPPED_REPORT,
        ("rows[0].converged", "rows[0].starts"),
    ),
    # -- Tune for your robot -------------------------------------------------------------------
    Figure("(commands {:g} ms", YOURS, ("hidden.command_latency*1e3",)),
    Figure(
        "wheels at {:g} m/s^2, scales {:g} and {:g}",
        YOURS,
        ("hidden.wheel_acceleration", "hidden.linear_scale", "hidden.angular_scale"),
    ),
    Figure("the farthest {:.2f} mm from the goal", YOURS, ("evaluate.shipped.pooled.farthest_rest*1e3",)),
    Figure("a worst case\nof {:.1f} s", YOURS, ("evaluate.cvar.pooled.worst_t_conv",)),
    # -- The default run -----------------------------------------------------------------------
    Figure(
        "{:g} s ({} generations, {} runs)", CLAMP, ("search.budget_s", "search.generations", "search.runs")
    ),
    Figure(
        "a heading margin of {:g} rad, the pose estimate with gain {:g} and the amplitude\nsoftened by {:g}",
        CLAMP,
        ("controller.heading_margin", "controller.estimator_gain", "controller.softening"),
    ),
    Figure("under kappa_max = {:g}", CLAMP, ("constraint.kappa_max",)),
    Figure(
        "burger with {:g} ms command latency, {:g} mm pose noise and {:g} Hz poses",
        CLAMP,
        (
            "search.robots[0].command_latency*1e3",
            "search.robots[0].pose.noise*1e3",
            "search.robots[0].pose.rate_hz",
        ),
    ),
    *(_report_row(CLAMP_REPORT, i) for i in range(24)),
    Figure(
        "heading margin {:g}, estimator gain {:g}, softening {:g}, the stop\nrule",
        CLAMP,
        ("controller.heading_margin", "controller.estimator_gain", "controller.softening"),
    ),
    Figure(
        "V = x^T P x + {:.3f} (x2 cos x3 - x1 sin x3)^2 with P's eigenvalues\n{:g}, {:.3f}, {:.3f}, "
        "gamma = {:.3f}, k1 = {:.4f}, k2 = {:.2f}",
        CLAMP,
        (
            "params.c",
            "params.l3",
            "params.l1",
            "params.l2",
            "controller.gamma",
            "controller.k1",
            "controller.k2",
        ),
    ),
    Figure(
        "best objective {:.3f} s\n({}, T = {:g} s) after {} generations",
        CLAMP,
        ("search.best_objective", "search.statistic", "search.objective_horizon", "search.generations"),
    ),
    Figure(
        "(best by budget: 60 s: {:.3f}, 150 s,\n300 s and 600 s: {:.3f};",
        CLAMP_REPORT,
        ("best_objective_at_s.60", "best_objective_at_s.600"),
    ),
    Figure("field not met\n({:.1f} / {:.1f} s)", TARGETS, ("field.median", "field.worst")),
    Figure("J_X of this V is {:.3f}", CLAMP, ("J",)),
    Figure(
        "(c {:.2f} against 31 on instant wheels) and slow the oscillation (gamma {:.1f} against 69)",
        CLAMP,
        ("params.c", "controller.gamma"),
    ),
    Figure(
        "median\n{:.3f} +- {:.3f} s (the run that does not stops with its heading {:.3f} rad off",
        RETUNE,
        (
            f"{RETUNE_FORMER_CLAMP}.median_mean",
            f"{RETUNE_FORMER_CLAMP}.median_sd",
            f"{RETUNE_FORMER_CLAMP}.seeds[3].largest_rest_heading",
        ),
    ),
    Figure("just outside {:g});", CLAMP, ("controller.tol_heading",)),
    # -- The softened amplitude ----------------------------------------------------------------
    Figure("delta (default {:g})", f"{DEFAULTS}:TUNE_SOFTENING", ("",)),
    # -- Search space --------------------------------------------------------------------------
    Figure("gamma ({:g} to {:g};", SPACE, ("gamma[0]", "gamma[1]")),
    Figure("k1 ({:g} to {:g}, k2 = 4/k1)", SPACE, ("k1[0]", "k1[1]")),
    Figure("eps = 2 pi/omega ({:g} to {:g} s)", SPACE, ("eps[0]", "eps[1]")),
    Figure("(default {:g} ms, the robot node's period)", SPACE, ("dt_ctrl*1e3",)),
    Figure("in [1e-4, {:g}], setting", "controllers.tune.space:QUARTIC_FRACTION", ("[1]",)),
    # -- Objective -----------------------------------------------------------------------------
    Figure("circle of radius {:g} m", "controllers.starts:RING_RADIUS", ("",)),
    Figure(
        "to the P1 tolerance ({:g} mm, {:g} rad)",
        "controllers.presets:PRESETS",
        ("P1.tol_position*1e3", "P1.tol_heading"),
    ),
    Figure("(default {:g} rad;", f"{DEFAULTS}:TUNE_HEADING_MARGIN", ("",)),
    # -- Robust to the plant, realism samples --------------------------------------------------
    Figure("within {:g} % of the value", "controllers.tune.objective:PLANT_SPREADS", ("linear_scale*100",)),
    Figure(
        "(floors {:g} ms,\n{:g} ms, {:g} mm, {:g} rad, {:g} m/s;",
        "controllers.tune.objective:REALISM_FLOORS",
        ("pose_latency*1e3", "command_latency*1e3", "pose_noise*1e3", "pose_heading_noise", "dead_zone"),
    ),
    # -- Optimiser, outputs --------------------------------------------------------------------
    Figure("gamma {:g}, k1 {:g}, eps {:g} s with step {:g}", OPTIONS, ("gamma0", "k10", "eps0", "sigma")),
    Figure("period {:g} s, limits", SPACE, ("dt_ctrl",)),
    # -- Targets, the report -------------------------------------------------------------------
    Figure("median t_conv <= {:g} s and worst <= {:g} s;", TARGETS, ("ideal.median", "ideal.worst")),
    Figure("median <= {:.1f} s and worst <= {:.1f} s", TARGETS, ("field.median", "field.worst")),
    Figure(
        "gains ({:g}, {:g}, {:g}) of the robotics textbooks",
        "controllers.laws:AstolfiLaw",
        ("default_gains.k_rho", "default_gains.k_alpha", "default_gains.k_beta"),
    ),
]


def _reference(name: str) -> tuple[float, float]:
    """Median and worst rotate-drive-rotate reference over ring32 under a profile of
    controllers.profiles (controllers/reference.py: NumPy, no simulation)."""
    from controllers import profiles
    from controllers.reference import reference_times
    from controllers.starts import ring

    t = reference_times(ring(), getattr(profiles, name))["rotate_drive_rotate"]
    return float(statistics.median(t)), float(max(t))


def _yours_median(name: str) -> float:
    return read_record(YOURS)["evaluate"][name]["spread"]["median_t_conv"]["mean"]


def _eps(source: str) -> float:
    return 2 * math.pi / read_record(source)["controller"]["omega"]


def _target_ratios() -> tuple[float, ...]:
    from controllers.tune.report import TARGETS as T

    median, worst = _reference("BURGER")
    return T["field"]["median"] / median, T["field"]["worst"] / worst, median, worst


def _slower() -> tuple[float, float]:
    d = _yours_median("cvar") - _yours_median("shipped")
    return d, 100 * d / _yours_median("shipped")


def _latency_spread() -> tuple[float, float]:
    from controllers.tune.objective import PLANT_SPREADS

    return 1 - PLANT_SPREADS["command_latency"], 1 + PLANT_SPREADS["command_latency"]


# (quote, where it comes from, its values): figures the page computes from a record or the code
DERIVED = [
    (
        "a median {:.2f} s ({:.0f} %) slower than the shipped file's",
        f"{YOURS}: the cvar file's median over seeds less the shipped file's, and as a share of it",
        _slower,
    ),
    (
        "buy speed back, {:.2f} s and {:.2f} s faster at the median",
        f"{YOURS}: the shipped file's median over seeds less the mean and the cvar-then-mean files'",
        lambda: (
            _yours_median("shipped") - _yours_median("mean"),
            _yours_median("shipped") - _yours_median("cvar then mean"),
        ),
    ),
    (
        "(burger: median {:.2f} s, worst {:.2f} s; ideal:\n{:.2f} / {:.2f} s)",
        "controllers.reference.reference_times over ring32 under burger-clamp (the run's burger) and the ideal box",
        lambda: (*_reference("BURGER_CLAMP"), *_reference("IDEAL")),
    ),
    ("eps = {:.3f} s; best objective", f"{CLAMP}: 2 pi / controller.omega", lambda: (_eps(CLAMP),)),
    (
        "{:.1f} m/s^2 at the\nwheel limit and eps = 1 s",
        f"{CLAMP}: A omega at A = controller.robot.wheel_limit, omega = 2 pi / (1 s)",
        lambda: (read_record(CLAMP)["controller"]["robot"]["wheel_limit"] * 2 * math.pi,),
    ),
    (
        "20 Hz (the first table's last row): {:.2f} of 32 converge",
        f"{RETUNE}: the mean over seeds of {RETUNE_FORMER_CLAMP}.seeds[*].converged",
        lambda: (
            statistics.mean(s["converged"] for s in read_record(RETUNE)["table"][FORMER_CLAMP]["seeds"]),
        ),
    ),
    (
        "| {:g} to {:g} times the value",
        "controllers.tune.objective.PLANT_SPREADS['command_latency']: 1 -+ it",
        _latency_spread,
    ),
    (
        "(about\n{:.1f} and {:.1f} times the ring32 reference under burger, whose wheels follow at 1 m/s^2: {:.2f} / {:.2f}\ns)",
        "TARGETS['field'] over the median and worst reference_times over ring32 under burger",
        _target_ratios,
    ),
]

# what no record or code holds: each quote with why (the test still fails on a number outside them);
# the history of earlier searches, whose files and reports were replaced, is in docs/changelog.md
LITERAL = "a literal in the code (controllers/tune/), no named setting to name it by"
SHARDING = "benchmarks/tune.py --quick keeps no record"

UNBACKED = {
    # Realism samples, optimiser
    "a rate in [0.5, 2] times it": LITERAL,
    "(less than 0.1% in 50 generations)": LITERAL,
    # Sharding
    "about 1.7 times as many runs per second": SHARDING,
}


@pytest.fixture(autouse=True)
def _at_the_root(monkeypatch):
    monkeypatch.chdir(ROOT)  # the records' paths are the repository's


def _rest() -> str:
    """The page's prose without the three tables rendered from records (each checked whole)."""
    from studies import headline

    text = Path(PAGE).read_text()
    rendered = (
        firmware_retune.render(read_record(RETUNE)),
        your_robot.render(read_record(YOURS)),
        headline.render_tune_wall(),
    )
    for block in rendered:
        assert block in text, block.splitlines()[0]
        text = text.replace(block, "")
    return prose(text)


def _covered() -> dict[str, str]:
    derived = {quote.format(*values()): why for quote, why, values in DERIVED}
    return derived | UNBACKED


def test_the_lists_are_not_empty():
    assert len(FIGURES) > 60 and len(DERIVED) > 5


def test_the_rows_named_by_index_are_the_ones_meant():
    retune = read_record(RETUNE)["table"][FORMER_CLAMP]
    assert (retune["file"], retune["robot"]) == ("former", "burger-clamp")
    assert read_record(RETUNE)["former"] == CLAMP
    assert read_record(SHIPPED_REPORT)["rows"][0]["config"] == "tuned"
    assert read_record(SHIPPED_REPORT)["rows"][0]["model"] == "ideal"


def test_every_decimal_of_the_page_is_named():
    rest = _rest()
    assert_every_figure_named(rest, FIGURES, _covered())

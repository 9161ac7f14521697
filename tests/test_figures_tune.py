"""Every figure of docs/tune.md held by name: each decimal number of the page's prose is a field of
the record, V file or code setting that the quote around it names, exactly as printed
(tests/records.py: Figure, unnamed_figures). The three tables rendered from records (the shipped
file's retune, your robot, the wall time of a run) are checked whole and taken out first.

A figure the page computes from a record or from the code (eps = 2 pi / omega, a difference of two
medians, a mean over seeds, the rotate-drive-rotate reference) is in DERIVED: computed here from
its source, pure Python, and it must be on the page as printed. What no record or code holds (the
history of earlier searches, whose files and reports were replaced) is in UNBACKED with its
reason; a number outside every quote fails the test."""

from __future__ import annotations

import math
import statistics
import sys
from pathlib import Path

import pytest
from records import Figure, prose, read_record, unnamed_figures

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import firmware_retune  # noqa: E402
import your_robot  # noqa: E402

PAGE = "docs/tune.md"
RETUNE = "benchmarks/records/firmware_retune.json"  # benchmarks/firmware_retune.py
YOURS = "benchmarks/records/your_robot.json"  # benchmarks/your_robot.py
AFTER = "benchmarks/records/tconv_after_one_controller.json"  # benchmarks/tconv_record.py, per start
SHIPPED_REPORT = "examples/tuned.report.json"  # the shipped file's report
CLAMP = "examples/tuned_clamp.json"  # the default run's V file ("The default run")
CLAMP_REPORT = "examples/tuned_clamp.report.json"  # its report: the table of "The default run"
QUADRATIC = "examples/tuned_quadratic.json"  # the quadratic previous default
QUADRATIC_REPORT = "examples/tuned_quadratic.report.json"
TARGETS = "controllers.tune.report:TARGETS"
DEFAULTS = "lyapopt.defaults"
SPACE = "controllers.tune.space:Space"  # the search space's bounds (dataclass defaults)
OPTIONS = "controllers.tune.search:TuneOptions"

FORMER_CLAMP = (
    7  # firmware_retune.json table row: the former file (examples/tuned_clamp.json) on burger-clamp
)
RETUNE_FORMER_CLAMP = f"table[{FORMER_CLAMP}]"
INSTANT_FILE = "examples/tuned.json"  # the key of the instant-Burger file of then in AFTER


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
    # -- On the instant Burger: what each part bought (the quadratic previous default's objective) --
    Figure(
        "(the previous default, ) | {:.3f} |", QUADRATIC, ("search.best_objective",)
    ),  # its inline code is out
    Figure("(the quadratic default above, {} generations)", QUADRATIC, ("search.generations",)),
    # -- The heading margin --------------------------------------------------------------------
    Figure("| **{:g} (the default)** |", f"{DEFAULTS}:TUNE_HEADING_MARGIN", ("",)),
    # -- The softened amplitude ----------------------------------------------------------------
    Figure("delta (default {:g})", f"{DEFAULTS}:TUNE_SOFTENING", ("",)),
    # -- Where the tuned law spends its time ---------------------------------------------------
    Figure("against {:.3f}; field", QUADRATIC, ("search.best_objective",)),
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
    # -- The statistic against the budget: the quadratic previous default's own history -----------
    Figure(
        "heading margin {:g}, estimator gain {:g}, softening {:g}; {} generations) | {:.3f} | {:.3f} | {:.3f} | {:.3f} |",
        QUADRATIC_REPORT,
        (
            "tuned.heading_margin",
            "tuned.estimator_gain",
            "tuned.softening",
            "search.generations",
            *(f"best_objective_at_s.{s}" for s in (60, 150, 300, 600)),
        ),
    ),
    Figure(
        "(previous default: gamma {:.1f}, k1 {:.3f},\nk2 {:.1f}, eps",
        QUADRATIC,
        ("controller.gamma", "controller.k1", "controller.k2"),
    ),
    # -- Targets, the report -------------------------------------------------------------------
    Figure("median t_conv <= {:g} s and worst <= {:g} s;", TARGETS, ("ideal.median", "ideal.worst")),
    Figure("median <= {:.1f} s and worst <= {:.1f} s", TARGETS, ("field.median", "field.worst")),
    Figure(
        "gains ({:g}, {:g}, {:g}) of the robotics textbooks",
        "controllers.laws:AstolfiLaw",
        ("default_gains.k_rho", "default_gains.k_alpha", "default_gains.k_beta"),
    ),
]


def _median_worst(key: str) -> tuple[float, float]:
    """Median and worst t_conv over ring32 of one case of AFTER (``file|robot|seedN``)."""
    t = read_record(AFTER)[key]["t_conv"]
    return statistics.median(t), max(t)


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


def _turn_rate(source: str) -> float:
    robot = read_record(source)["controller"]["robot"]
    return 2 * robot["wheel_limit"] / robot["separation"]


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
        "burger-instant {:.3f} / {:.3f} s,\nfield {:.3f} / {:.3f} s (8 seeds",
        f"{AFTER}: median and max of {INSTANT_FILE}|burger|seed0 and |burger+field|seed0 (burger was instant then)",
        lambda: (
            *_median_worst(f"{INSTANT_FILE}|burger|seed0"),
            *_median_worst(f"{INSTANT_FILE}|burger+field|seed0"),
        ),
    ),
    (
        "ideal {:.3f} / {:.3f} s. The file before it",
        f"{AFTER}: median and max of {INSTANT_FILE}|ideal|seed0",
        lambda: _median_worst(f"{INSTANT_FILE}|ideal|seed0"),
    ),
    (
        "are not met ({:.3f} / {:.3f} s, seed 0)",
        f"{AFTER}: median and max of {INSTANT_FILE}|burger+field|seed0",
        lambda: _median_worst(f"{INSTANT_FILE}|burger+field|seed0"),
    ),
    (
        "(median {:.2f} s) drives forward or in reverse",
        "controllers.reference.reference_times over ring32 under burger-instant (the instant Burger)",
        lambda: _reference("BURGER_INSTANT")[:1],
    ),
    (
        "on the spot at the wheel limit ({:.2f} rad/s",
        f"{QUADRATIC}: 2 wheel_limit / separation of its profile",
        lambda: (_turn_rate(QUADRATIC),),
    ),
    (
        "eps {:.2f} s; before the softening",
        f"{QUADRATIC}: 2 pi / controller.omega",
        lambda: (_eps(QUADRATIC),),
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

# numbers the page itself sets
STATED = {
    "From (0.5, 0.5, pi/2)": "an example start, to describe the shape of that law's path",
}

# what no record or code holds: each quote with why (the test still fails on a number outside them)
INSTANT = (
    "history: the instant-Burger searches before the wheel dynamics and the stop rule; their V files "
    "and reports were replaced (git history only), no record keeps them"
)
QUADRATIC_THEN = (
    "history: the quadratic previous default and its variants as measured then (before the stop rule); "
    "its report now holds re-simulated rows, not these"
)
STOP_THEN = "history: the three searches that brought in the stop rule (instant Burger); no record kept"
HEADING_THEN = "history: the heading-margin searches (before the pose estimate); no record kept"
ESTIMATOR_THEN = (
    "history: the estimator and the softening at the gains of then (docs/math.md's tables); no record kept"
)
SPENDS = "the quadratic previous default's time course to the goal, measured once; no record kept"
BUDGET_THEN = (
    "history: the histories of the 600 s runs of then; only the quadratic default's report is kept (named)"
)
UNSEEN = "benchmarks/unseen_starts.py keeps no record (and these are the instant-Burger files of then)"
GRADIENT = "benchmarks/gradient_vs_cma.py keeps no record"
SHARDING = "benchmarks/tune.py --quick keeps no record"
LITERAL = "a literal in the code (controllers/tune/), no named setting to name it by"

UNBACKED = {
    # On the instant Burger
    "V = x^T P x + 31.06 (x2 cos x3 - x1 sin x3)^2,\ngamma = 68.79, k1 = 0.5734, eps = 1.944 s, objective 6.957 s;": INSTANT,
    "(8 seeds: 6.237 +- 0.067 s)": INSTANT,
    "(gamma 94.3 of at most 100, lateral fraction 0.89 of at most 1)": INSTANT,
    "that law turns to about 0.65 rad": INSTANT,
    "turns the last 0.65 rad at the goal": INSTANT,
    "| 6.087 / 7.188 | 6.115 / 7.844 | 6.119 / 7.437 |": QUADRATIC_THEN,
    "| 6.941 | 6.021 / 7.134 | 6.074 / 7.908 | 6.073 / 7.868 |": INSTANT,
    "| 6.736 | 5.637 / 7.096 | 6.069 / 9.882 | 6.098 / 9.591 |": INSTANT,
    "| 6.878 | 5.653 / 7.154 | 6.049 / 7.386 | 6.123 / 7.813 |": INSTANT,
    "| 6.468 | 5.789 / 7.858 | 6.037 / 7.048 | 5.994 / 7.908 |": INSTANT,
    "| **6.351** | **5.716 / 6.282** | **5.980 / 7.042** | **5.978 / 7.085** |": INSTANT,
    "c = 14 gives a field median of 7.47 s and c = 20 6.72 s, against 6.04 s at its\nown c = 29.8)": INSTANT,
    "(some starts 6.8 s or 9.1 s depending on the noise)": INSTANT,
    "c = 3.5, inside its bound of about 15": INSTANT,
    "(9 / 11 s; under 6.0 / 7.5 s it misses both)": "history: the field targets of then (the code's are TARGETS, named)",
    "burger 6.087 / 7.188 s,\nfield 6.115 / 7.844 s (three seeds 6.119 / 7.437 s); before the softening (283 generations): burger\n"
    "6.063 / 7.048 s, field 6.052 / 9.430 s (three seeds 6.057 / 8.994 s); before the estimator (418\n"
    "generations): burger 6.232 / 7.440 s, field 6.825 / 8.050 s.": QUADRATIC_THEN,
    "burger median 9.339 s, worst 11.018 s;\nfield 10.150 / 11.350 s; ideal 7.056 / 10.332 s.": INSTANT,
    "field median 6.85 against 10.15 s.": INSTANT,
    "64 starts uniform within 0.1 to\n1 m of the goal, any heading, seed 1): ideal 64/64, median 4.410 s, worst 6.052 s (ratio 1.10 /\n"
    "1.84); burger 64/64, 5.672 / 7.720 s (ratio 1.35 / 2.49); field 64/64, 6.039 / 8.180 s (ratio\n"
    "1.46 / 2.59); over three noise seeds the field median is 6.062 s, worst 8.320 s, ratio 1.444.\n"
    "The quadratic previous default: field 6.124 / 8.816 s (ratio 1.55; three seeds 6.154 / 9.117 s,\n"
    "1.540); before the softening: field 6.104 / 9.910 s (ratio 1.53 / 2.17); before the estimator:\n"
    "burger 5.909 / 8.572 s, field 6.425 / 10.700 s (ratio 1.58).": UNSEEN,
    # The stop rule
    "| 2.5 mm | 380 | 22.35, 0.179, 0.292 | 7.517 (7.895 evaluated again) | 100 % / 3.83 mm | 100 % / 3.74 mm "
    "| 6.990 / 12.300 |": STOP_THEN,
    "| 2 mm | 274 | 90.07, 0.541, 1.570 | 6.744 | 99.6 % / 5.99 mm | 99.6 % / 6.36 mm | 6.087 / 9.039 |": STOP_THEN,
    "| 2.5 mm | 234 | 68.79, 0.573, 1.944 | 6.957 | 100 % / 4.21 mm | 100 % / 4.21 mm | 6.237 / 9.562 |": STOP_THEN,
    "under the rule with margin 2.5 mm, evaluate to 7.414 on the": STOP_THEN,
    "Margin 2 mm bought 0.15 s": STOP_THEN,
    "field targets (6.0 /\n7.5 s, set on the stop decision)": "history: the field targets of then (the code's are TARGETS, named)",
    # The heading margin, the pose estimate, the softened amplitude
    "| 305 | 7.569 | 6.676 / 7.566 | 6.850 / 8.750 | 1.647 |": HEADING_THEN,
    "| 348 | 7.374 | 6.762 / 7.858 | 6.925 / 8.000 | - |": HEADING_THEN,
    "| 418 | **7.308** | **6.232 / 7.440** | 6.825 / 8.050 | **1.580** |": HEADING_THEN,
    "field worst 12.7 s": HEADING_THEN,
    "ring32 median / worst 6.775 / 8.350 s without\nit, 6.609 / 7.934 s with gain 1, 6.522 / 7.975 s when": ESTIMATOR_THEN,
    "delta 0.01 took the field\nworst case from 8.994 to 7.895 s": ESTIMATOR_THEN,
    "reached 7.437 s": ESTIMATOR_THEN,
    # Where the tuned law spends its time
    "within 5 cm of the goal\nat 4.57 / 4.67, within 2 cm at 4.91 / 4.93, within 1 cm at 5.63 / 5.67, at the tolerance at\n"
    "6.09 / 6.12. On reaching 2 cm the heading is still 2.11 / 2.12 rad from its goal (median; worst\n"
    "3.11 / 3.13 rad), so the last 2 cm take 0.94 / 0.97 s (worst 2.05 / 2.17 s)": SPENDS,
    "rad/s: 0.80 s for 2.11 rad)": SPENDS,
    "its last turn is 0.785 rad at the median (0.30 s) and 2.36 rad at most (0.90 s;": SPENDS,
    "roughly 1.2 s after": SPENDS,
    "about 0.6 s longer": SPENDS,
    "with c = 0.3 (the position": SPENDS,
    "took the field worst case from 7.844 to 7.346 s and the median from 6.115 to 6.255 s": SPENDS,
    "drives c to\n0.005 and ends at objective 6.947": SPENDS,
    "field 6.225 / 8.010 s)": SPENDS,
    # Realism samples, optimiser
    "a rate in [0.5, 2] times it": LITERAL,
    "(less than 0.1% in 50 generations)": LITERAL,
    # The statistic against the budget
    "493 generations) | 7.179 | 6.401 | 6.357 | 6.351 |": BUDGET_THEN,
    "(296 generations) | 8.589 | 7.217 | 6.902 | 6.891 |": BUDGET_THEN,
    "(357 generations, early stop on; field 6.448 / 8.116 s: dropped) | 8.383 | 7.144 | 7.043 | 7.043 |": BUDGET_THEN,
    "(242 generations; burger 5.778 / 7.362 s, field 6.092 / 7.922 s: dropped) | 9.144 | 7.880 | 7.043 | 7.043 |": BUDGET_THEN,
    "411 generations; burger 6.078 / 7.292 s, field 6.283 / 7.920 s: dropped) | 8.211 | 7.127 | 6.993 | 6.978 |": BUDGET_THEN,
    "(283 generations) | 8.532 | 7.709 | 7.139 | 7.020 |": BUDGET_THEN,
    "418 generations) | 10.287 | 8.062 | 7.372 | 7.308 |": BUDGET_THEN,
    "305 generations) | 9.717 | 7.746 | 7.588 | 7.569 |": BUDGET_THEN,
    "348 generations) | 9.016 | 7.445 | 7.374 | 7.374 |": BUDGET_THEN,
    "(363 generations) | 12.970 | 11.533 | 11.445 | 10.943 |": BUDGET_THEN,
    "398 generations) | 8.619 | 7.763 | 7.763 | 7.763 |": BUDGET_THEN,
    "gamma 94.3, k1 0.549, k2 7.28, eps 1.46 s with c = 34.4": INSTANT,
    "before the softening gamma 19.7, k1 0.109, k2 36.6, eps 0.41 s; before the estimator gamma 27.5, k1 0.134, "
    "k2 29.9, eps 0.27 s; unwound: gamma 15.7, k1 0.146, k2 27.4, eps 0.39 s)": QUADRATIC_THEN,
    "cost the lateral default 0.26 s of median and 0.80 s of worst case over\n"
    "three noise seeds (5.978 / 7.085 s against 5.716 / 6.282 s); the quadratic previous default 0.03 s\n"
    "and 0.25 s (6.119 / 7.437 s against 6.087 / 7.188 s; before the softening 0.0 s and 1.95 s;\n"
    "before the estimator 0.59 s and 0.61 s; unwound: 0.17 s and 1.2 s)": BUDGET_THEN,
    # Gradient descent, sharding
    "CMA-ES 7.046 s (49 generations, 784 configurations) against gradient\n"
    "10.386 s (139 steps; the surrogate rose from 0.349 to 0.787 m: at learning rate 0.05 Adam": GRADIENT,
    "**CMA-ES 7.798 s** (31 generations, 496 configurations) against **gradient 8.252 s**\n"
    "(69 steps, surrogate 0.3181 -> 0.3164 m); before the estimator and the softening, CMA-ES 8.753 s\n"
    "(41 generations) against gradient 15.384 s (105 steps, surrogate 0.354 -> 0.369 m)": GRADIENT,
    "(objective 7.40 s there), 60 s of descent at learning rate 0.003": GRADIENT,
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
    return STATED | derived | UNBACKED


def test_the_lists_are_not_empty():
    assert len(FIGURES) > 60 and len(DERIVED) > 10


def test_the_rows_named_by_index_are_the_ones_meant():
    retune = read_record(RETUNE)["table"][FORMER_CLAMP]
    assert (retune["file"], retune["robot"]) == ("former", "burger-clamp")
    assert read_record(RETUNE)["former"] == CLAMP
    assert read_record(SHIPPED_REPORT)["rows"][0]["config"] == "tuned"
    assert read_record(SHIPPED_REPORT)["rows"][0]["model"] == "ideal"


def test_every_decimal_of_the_page_is_named():
    assert unnamed_figures(_rest(), FIGURES, _covered()) == []


def test_a_new_number_is_caught():
    rest = _rest()
    line = rest.count("\n") + 2
    assert unnamed_figures(rest + "\nt_conv 12345.678 s\n", FIGURES, _covered()) == [
        f"line {line}: 12345.678"
    ]

"""docs/math.md: every decimal number of the page's prose held by name, exactly.

Each figure names where it comes from: a benchmark's committed record (benchmarks/records/, or the
shipped V file) and its field, or the code setting it quotes (``module:NAME``: the published table
of lyapopt/reference.py, the presets, the Burger's limits, the stop rule's defaults, the peers'
gains, the driftless law's defaults). A figure the page computes from a record or the code (a
difference of two runs, the rotate-drive-rotate reference, a time constant of the defaults) is in
DERIVED, computed here in pure Python. The inputs the page itself sets (a test's start) are
STATED with the reason; what no record or code holds is in UNBACKED with the reason. A decimal
number outside every quote fails the test. The page has no table generated from a record (none
between ``<!-- name:begin -->`` markers), so none is taken out first.
"""

from __future__ import annotations

import math
from pathlib import Path

from records import Figure, assert_every_figure_named, prose, read_record

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "math.md"

PAPER = "benchmarks/records/reproduce_paper.json"  # benchmarks/reproduce_paper.py
REALISM = "benchmarks/records/realism_table.json"  # benchmarks/realism_table.py: P3 under each imperfection
STOPS = "benchmarks/records/stops.json"  # benchmarks/stops.py: the shipped file's stops in the field
LAG = "benchmarks/records/lag_stop.json"  # benchmarks/lag_stop.py: the shipped file under a wheel lag
TUNED = "benchmarks/records/flow_time_vs_tuned.json"  # benchmarks/flow_time_vs_tuned.py: rows[0] the tuned V
JSTUDY = "benchmarks/records/j_study_full.json"  # benchmarks/j_study.py: J_X of every candidate
SHIPPED = "examples/tuned.json"  # the shipped V file

PROFILES = "controllers.profiles:"
PRESETS = "controllers.presets:PRESETS"
STOP_DEFAULTS = "lyapopt.stoprule:StopRule"  # its field defaults: _field_defaults
DRIFTLESS = "controllers.driftless:DEFAULTS"  # the command line's defaults for another system
TABLE = "lyapopt.reference:PUBLISHED_TABLE"

V_4 = 8  # j_study_full.json's per_candidate index of the published V_4 (checked below)


def _stop(field: str) -> str:
    return f'_field_defaults["{field}"]'


def _table_row(i: int, note: str = "") -> Figure:
    """Row i of the published table as the page prints it: c1, c2, c3, the paper's four decimals,
    the converged value to ten."""
    fields = tuple(f"[{i}].{k}" for k in ("c1", "c2", "c3", "published", "converged"))
    return Figure("| {:g} | {:g} | {:g} | {:.4f} | {:.10f}" + note + " |", TABLE, fields)


def _preset_row(name: str, v: str) -> Figure:
    """Row of the presets table: alpha, k1, k2, gamma, omega (2 pi), the two tolerances."""
    fields = tuple(f"{name}.{k}" for k in ("alpha", "k1", "k2", "gamma", "tol_position", "tol_heading"))
    return Figure(
        f"| {name} | {v} | {{:g}} | {{:g}} | {{:g}} | {{:g}} | 2 pi | {{:g}} | {{:g}} |", PRESETS, fields
    )


def _stops_row(i: int, rule: str) -> Figure:
    """Row i of stops.json as the page's table prints it (the rule in words: checked below)."""
    keys = (
        "wheels",
        "stops_inside*100",
        "worst_stop_error_mm",
        "p99_stop_error_mm",
        "median_t_conv",
        "median_t_conv_sd",
        "median_t_stop",
    )
    quote = f"| {{}} | {rule} | {{:.1f}} % | {{:.2f}} mm | {{:.2f}} mm | {{:.3f}} +- {{:.3f}} | {{:.3f}} |"
    return Figure(quote, STOPS, tuple(f"rows[{i}].{k}" for k in keys))


FIGURES: list[Figure] = [
    # -- section 2: the closed loop, the Burger's limits --------------------------------------
    Figure("the published experiment updated about every {:g} ms", PAPER, ("settings.dt_ctrl*1e3",)),
    Figure("({:.2f} m/s and {:.2f} rad/s for the Burger", PROFILES + "BURGER", ("max_linear", "max_angular")),
    Figure("the wheel separation ({:.3f} m for the Burger)", PROFILES + "BURGER_SEPARATION", ("",)),
    Figure("wheel limit\n  of {:.4f} m/s", PROFILES + "BURGER_WHEEL_LIMIT", ("",)),
    Figure("m/s a forward command of {:.2f} m/s is already outside", PROFILES + "BURGER_MAX_LINEAR", ("",)),
    # time scaling against clipping: P3 in the realism table (none added; ideal and burger, continuous)
    Figure("continuous mode at {:g} ms, on the ideal box", REALISM, ("dt*1e3",)),
    Figure("against\n{:.1f} s with clipping", REALISM, ("rows[1].t_conv",)),
    Figure(
        "clipped, it has not converged after {:g} s\n({:.0f} mm from the goal",
        REALISM,
        ("T", "rows[3].final_error*1e3"),
    ),
    Figure("default {:g}) chooses gains for the margin", "lyapopt.defaults:TUNE_HEADING_MARGIN", ("",)),
    # -- Stopping ------------------------------------------------------------------------------
    Figure("at the goal at full speed ({:.2f} m/s)", PROFILES + "BURGER_WHEEL_LIMIT", ("",)),
    Figure(
        "(default {:g} mm and {:g} rad)", STOP_DEFAULTS, (_stop("margin") + "*1e3", _stop("heading_margin"))
    ),
    Figure("a floor v_0 (default {:g} m/s)", STOP_DEFAULTS, (_stop("floor"),)),
    Figure("(a {:g} s first-order lag has", LAG, ("rows[2].lag",)),
    Figure("of its run-on left after {:g} s)", SHIPPED, ("controller.stop.settle",)),
    Figure("The shipped file has S = {:g} s", SHIPPED, ("controller.stop.settle",)),
    _stops_row(0, "the file's"),
    _stops_row(1, "the file's"),
    _stops_row(2, "stop at once"),
    _stops_row(3, "stop at once"),
    Figure(
        "(a median stop decision of {:.3f} s\nagainst {:.3f} s with instant wheels)",
        STOPS,
        ("rows[0].median_t_stop", "rows[2].median_t_stop"),
    ),
    Figure(
        "is {:.3f} +- {:.3f} s with instant wheels and {:.3f} +- {:.3f} s at 1 m/s^2 under the rule",
        STOPS,
        (
            "rows[0].worst_t_conv",
            "rows[0].worst_t_conv_sd",
            "rows[1].worst_t_conv",
            "rows[1].worst_t_conv_sd",
        ),
    ),
    # -- section 3: the published table --------------------------------------------------------
    _table_row(0, " (1/3 exactly)"),
    *(_table_row(i) for i in range(1, 7)),
    Figure("(2, 1, 1) instead of {:.4f}.", TABLE, ("[1].published",)),
    # -- section 4: the regularity penalty, what the search finds ------------------------------
    Figure("log({:g} kappa_max)", "lyapopt.optimize.search:PENALTY_MARGIN", ("",)),
    Figure("(the margin {:g} makes the", "lyapopt.optimize.search:PENALTY_MARGIN", ("",)),
    Figure("against {:.4f} for the published V_4", JSTUDY, (f"per_candidate.J[{V_4}]",)),
    # -- section 5: the published experiment ---------------------------------------------------
    Figure("Start x0 = ({:g}, {:g}, {:g})", "controllers.presets:PUBLISHED_START", ("[0]", "[1]", "[2]")),
    Figure("(eps = 1 s), gamma = {:g}.", "controllers.presets:PUBLISHED_GAMMA", ("",)),
    Figure(
        "Input bounds |u_1| <= {:.2f} m/s, |u_2| <= {:.2f} rad/s",
        PROFILES + "BURGER",
        ("max_linear", "max_angular"),
    ),
    Figure(
        "The run stops when |x3| <= {:g} rad and sqrt(x1^2 + x2^2) <= {:g} m (P1, P2) or {:g} m (P3, P4).",
        PRESETS,
        ("P1.tol_heading", "P1.tol_position", "P3.tol_position"),
    ),
    Figure("controller period\n  of about {:g} ms.", PAPER, ("settings.dt_ctrl*1e3",)),
    _preset_row("P1", "V_1 = x1^2 + x2^2 + x3^2"),
    Figure(
        "| P2 | V_1 | {:g} | 1/sqrt(2) | 4 sqrt(2) | {:g} | 2 pi | {:g} | {:g} |",
        PRESETS,
        ("P2.alpha", "P2.gamma", "P2.tol_position", "P2.tol_heading"),
    ),
    _preset_row("P3", "V_4"),
    _preset_row("P4", "V_10"),
    Figure("d = {:.3f} m, and one wheel-speed limit", PROFILES + "BURGER_SEPARATION", ("",)),
    Figure(
        "median of about {:.1f} s from the ring32 starts on the same box",
        TUNED,
        ("rows[0].ideal.median_t_conv",),
    ),
    # -- section 6: the peers' gains -----------------------------------------------------------
    Figure(
        "(for example k_rho = {:g}, k_alpha = {:g}, k_beta = {:g})",
        "controllers.laws:AstolfiLaw",
        ("default_gains.k_rho", "default_gains.k_alpha", "default_gains.k_beta"),
    ),
    Figure(
        "k_phi {:g}, k_delta {:g},\n  beta {:g}, lam {:g}, slowdown_radius {:g} m, v_min {:g}, v_max {:g} m/s, "
        "w_max {:g} rad/s, rotate_gain {:g},\n  w_min_rotate {:g} rad/s",
        "controllers.laws:NAV2_GRACEFUL_DEFAULTS",
        (
            "k_phi",
            "k_delta",
            "beta",
            "lam",
            "slowdown_radius",
            "v_min",
            "v_max",
            "w_max",
            "rotate_gain",
            "w_min_rotate",
        ),
    ),
    Figure(
        "here at rotate_radius {:g} mm", "controllers.laws:NAV2_GRACEFUL_DEFAULTS", ("rotate_radius*1e3",)
    ),
    Figure("less its {:g} mm margin", STOP_DEFAULTS, (_stop("margin") + "*1e3",)),
    # -- section 7: the driftless law's defaults -----------------------------------------------
    Figure("omega = 2 pi / {:g}, k2 = 2", DRIFTLESS, ("eps",)),  # the test's gains: the defaults
    Figure("eps = {:g} s: the state swings", DRIFTLESS, ("eps",)),
    Figure("not at all); tol = {:g}.", DRIFTLESS, ("tol",)),
    Figure("sphere, tolerance {:g}, horizon 5 s", DRIFTLESS, ("tol",)),
]


def _p3_sooner() -> tuple[float, float, float]:
    """P3 continuous on the ideal box at 0.5 ms less at 0.1 ms (reproduce_paper.json), and the
    two controller periods in ms."""
    plants = read_record(str(ROOT / PAPER))["plants"]
    coarse, fine = plants["ideal"], plants["ideal, 0.1 ms"]
    sooner = coarse["measures"]["P3/continuous"]["t_conv"] - fine["measures"]["P3/continuous"]["t_conv"]
    return sooner, 1e3 * fine["dt_ctrl"], 1e3 * coarse["dt_ctrl"]


def _reference_from_x0() -> tuple[float]:
    """Rotate-drive-rotate from the published start at the box's limits (controllers/reference.py,
    NumPy; the ideal profile's velocity limits, speeds reached at once)."""
    import numpy as np

    from controllers.presets import PUBLISHED_START
    from controllers.profiles import IDEAL
    from controllers.reference import nominal_limits, rotate_drive_rotate

    return (float(rotate_drive_rotate(np.array([PUBLISHED_START]), *nominal_limits(IDEAL))["time"][0]),)


def _poses_averaged() -> tuple[float, float, float]:
    """The field's pose rate, the shipped settle time S and the noise's divisor sqrt(rate S)."""
    from controllers.tune.objective import FIELD_POSE_RATE_HZ

    settle = read_record(str(ROOT / SHIPPED))["controller"]["stop"]["settle"]
    return FIELD_POSE_RATE_HZ, settle, math.sqrt(FIELD_POSE_RATE_HZ * settle)


def _defaults() -> dict:
    from controllers.driftless import DEFAULTS

    return DEFAULTS


def _swing() -> tuple[float, float, float]:
    """k sqrt(|a| / omega) at the defaults (k = k1 = k2, |a| = 2 gamma |x| for V = |x|^2,
    omega = 2 pi / eps) at |x| = 1 and at |x| = tol."""
    d = _defaults()
    omega = 2 * math.pi / d["eps"]
    at = [d["k1"] * math.sqrt(2 * d["gamma"] * r / omega) for r in (1.0, d["tol"])]
    return at[0], at[1], d["tol"]


# (quote, where it comes from, its values): figures the page computes from a record or the code
DERIVED = [
    (
        "converges {:.1f} s sooner at a {:g} ms period than at {:g} ms",
        f"{PAPER}: plants.ideal less plants['ideal, 0.1 ms'], measures['P3/continuous'].t_conv; their dt_ctrl",
        _p3_sooner,
    ),
    (
        "takes about {:.1f} s from x0",
        "controllers.reference.rotate_drive_rotate from PUBLISHED_START, IDEAL's limits",
        _reference_from_x0,
    ),
    (
        "at {:g} Hz and\n  S = {:g} s ten poses: sigma / {:.1f})",
        f"controllers.tune.objective.FIELD_POSE_RATE_HZ, {SHIPPED}: controller.stop.settle, sqrt of their product",
        _poses_averaged,
    ),
    (
        "time constant 1 / (2 gamma) = {:g} s",
        f"{DRIFTLESS}: 1 / (2 gamma)",
        lambda: (1 / (2 * _defaults()["gamma"]),),
    ),
    (
        "about {:.2f} at |x| = 1 and {:.2f} at |x| = {:g}",
        f"{DRIFTLESS}: k1 sqrt(2 gamma |x| eps / 2 pi)",
        _swing,
    ),
]

# numbers the page itself sets
TEST_INPUT = "an input of the measurement in tests/test_driftless.py (its start, gains, horizon), set there"
STATED = {
    "x0 = (0.3, -0.5, 0.4),\ntwo omega, k1 = 2 and 0.5)": TEST_INPUT,
    "a = (-0.6, 1, -0.4))": "the a of that start: -gamma F^-1 grad V at x0 = (0.3, -0.5, 0.4), V = |x|^2, gamma = 1",
    "the closed loop over 0.3 s at dt_ctrl 5 ms": TEST_INPUT,
}

# what no record or code holds: each quote with why (a number outside every quote still fails)
ONCE = "measured once (lyapopt score / optimize-V / a script); no record or test keeps the digits"
README = "benchmarks/README.md quotes it; benchmarks/optimize.py keeps no record"
PINNED = "pinned by a literal assertion of tests/test_driftless.py (no name to import)"
LITERAL = "a literal in the code (controllers/plant.py: series=... <= 0.01), no named setting"
NAV2 = "nav2's goal checker default (xy_goal_tolerance), which lyapopt does not hold"
MEASURED_TABLE = (
    "the worst times are pinned by literals of tests/test_driftless.py; the medians and the unicycle's row were "
    "measured once; no record"
)
TIME_SCALE = "no record holds a time-scaled P3 run (realism_table.json and reproduce_paper.json clip)"

UNBACKED = {
    # section 1: J_X on the integrators
    "V = |x|^2 has J_X = 0.2374113 on Brockett (gauss:64) and\n0.443570 on brockett3 (gauss:12 0.4435702, "
    "sobol:2097152 0.4435704 +- 7e-7)": ONCE,
    "(J = 0.0057597, gauss:64)": ONCE,
    "(J = 0.006467 +- 3e-5, gauss:8)": ONCE,
    # section 2
    "|u_2| h / 2 <= 0.01)": LITERAL,
    "35.3 s with time scaling": TIME_SCALE,
    # section 3
    "gives 0.3070 for": ONCE,
    # section 4
    "J = 0.029196 against": README,
    " (degree 2)\n0.010756,  0.028307 (benchmarks/README.md)": README,
    # section 6
    "tolerance (0.25 m by\n  default)": NAV2,
    # section 7
    "a_12 = 0.01 averages to a\nsideways speed 0.0197)": ONCE,
    "|R| = 0.191 at": PINNED,
    "(0.25 ms changed brockett's median t_conv by 0.5 ms": ONCE,
    "| brockett | 12 | 12 | 1.346 | 1.390 | 1.4e-5 |\n"
    "| brockett3 | 24 | 24 | 1.296 | 1.463 | 1.4e-5 |\n"
    "| unicycle (this module, ideal plant) | 12 | 12 | 1.349 | 1.480 | (4e-20 at 20 s) |": MEASURED_TABLE,
    "(median 1.759 s, worst 2.962 s), brockett3 12/24, the unicycle 4/12 (10/12 at\ndt_ctrl 0.1 ms)": ONCE,
}


def _text() -> str:
    return prose(PAGE.read_text())


def _covered() -> dict[str, str]:
    derived = {quote.format(*values()): why for quote, why, values in DERIVED}
    return STATED | derived | UNBACKED


def test_the_lists_are_not_empty():
    assert len(FIGURES) > 40 and len(DERIVED) >= 5


def test_the_named_fields_mean_what_the_page_says():
    """The fields picked by position are the rows the page's words name."""
    rows = read_record(str(ROOT / STOPS))["rows"]
    assert [r["rule"] for r in rows] == ["file's rule", "file's rule", "immediate", "immediate"]
    assert [r["wheels"] for r in rows] == ["instant", "1 m/s^2", "instant", "1 m/s^2"]
    assert rows[2]["worst_t_conv"] is None and rows[3]["worst_t_conv"] is None  # "it is inf"
    realism = read_record(str(ROOT / REALISM))["rows"]
    assert [(r["imperfection"], r["profile"], r["mode"]) for r in realism[1:4:2]] == [
        ("none", "ideal", "continuous"),
        ("none", "burger", "continuous"),
    ]
    assert realism[3]["converged"] == 0 and realism[3]["t_conv"] is None  # "it has not converged"
    assert read_record(str(ROOT / LAG))["rows"][2]["lag"] == 0.1
    assert read_record(str(ROOT / JSTUDY))["per_candidate"]["name"][V_4] == "V_4"
    assert read_record(str(ROOT / TUNED))["rows"][0]["V"] == "tuned (examples/tuned.json)"
    from controllers.presets import PRESETS as P

    assert (P["P2"].k1, P["P2"].k2) == (1 / math.sqrt(2), 4 * math.sqrt(2))
    assert _defaults()["k1"] == 2.0  # k1 = k2 = 2: the swing's k


def test_every_decimal_of_the_page_is_named():
    text = _text()
    assert_every_figure_named(text, FIGURES, _covered())

"""Every figure of docs/flow-time.md held by name: each decimal number of the page's prose is a field
of the record (or the file) that the quote around it names, exactly as printed (tests/records.py:
Figure, unnamed_figures). The study's tables, rendered from its two records, are checked whole and
taken out first; everything else is named here."""

from __future__ import annotations

import importlib.util
import os
import sys

from records import Figure, assert_every_figure_named, prose, read_record

PAGE = "docs/flow-time.md"
SEED0 = "benchmarks/records/flow_time_study.json"  # benchmarks/flow_time_study.py (seed 0)
SEED1 = "benchmarks/records/flow_time_study_seed1.json"  # benchmarks/flow_time_study.py --seed 1
VS = "benchmarks/records/flow_time_vs_tuned.json"  # benchmarks/flow_time_vs_tuned.py
TUNED = "examples/tuned.json"  # the tuned V file: its constraint block holds max V/|x|^2

TUNED_CELL, OWN_S, OWN_C, FIXED_S, FIXED_C = (
    "tuned/burger/continuous", "own/ideal/sampling", "own/ideal/continuous", "fixed/ideal/sampling",
    "fixed/ideal/continuous",
)  # fmt: skip
SETTINGS = (TUNED_CELL, OWN_S, OWN_C, FIXED_S, FIXED_C)

# the rows of flow_time_vs_tuned.json, by the name its script gives them (checked below)
ROWS = {
    "tuned (examples/tuned.json)": 0,
    "optimize-V quadratic, K": 1,
    "optimize-V lateral, K": 2,
    "optimize-V quadratic, T_flow": 3,
    "optimize-V quadratic, J": 4,
}
TUNED_V, QUAD_K, LAT_K, QUAD_T, QUAD_J = (f"rows[{i}]" for i in ROWS.values())


def r(cell: str, predictor: str, metric: str) -> str:
    """Spearman's rho of ``predictor`` with ``metric`` in ``cell`` (flow_time_study.correlations)."""
    return f"cells.{cell}.{predictor}.{metric}.r"


def rci(cell: str, predictor: str, metric: str) -> tuple[str, str, str]:
    """rho and its 95 % bootstrap interval."""
    c = f"cells.{cell}.{predictor}.{metric}"
    return (f"{c}.r", f"{c}.ci95[0]", f"{c}.ci95[1]")


def closed_loop_row(label: str, row: str, search: bool) -> Figure:
    """A converging row of the "Closed loop at tune's gains" table, from its label to the search
    column (the tuned V's search is tune's, not in the record); ``closed_loop`` per plant."""
    b, f, i = f"{row}.burger", f"{row}.burger+field", f"{row}.ideal"
    quote = (
        f"{label} | {{:.3f}} | {{:.3f}} | {{:.2f}} | {{:.0f}}/{{}}, {{:.3f}} / {{:.3f}} s | {{:.2f}} / {{:.2f}} mm "
        "| {:.0f}/{}, {:.2f} +- {:.2f} / {:.2f} +- {:.2f} s | {:.2f} +- {:.2f} / {:.2f} +- {:.2f} mm "
        "| {:.0f}/{}, {:.3f} / {:.3f} s |" + (" {:.1f} s |" if search else "")
    )
    fields = (
        f"{row}.J", f"{row}.T_flow_mean", f"{row}.K",
        f"{b}.converged", f"{b}.starts", f"{b}.median_t_conv", f"{b}.worst_t_conv", f"{b}.median_final_mm",
        f"{b}.max_final_mm",
        f"{f}.converged", f"{f}.starts", f"{f}.median_t_conv", f"{f}.median_t_conv_sd", f"{f}.worst_t_conv",
        f"{f}.worst_t_conv_sd", f"{f}.median_final_mm", f"{f}.median_final_mm_sd", f"{f}.max_final_mm",
        f"{f}.max_final_mm_sd",
        f"{i}.converged", f"{i}.starts", f"{i}.median_t_conv", f"{i}.worst_t_conv",
    ) + ((f"{row}.search_s",) if search else ())  # fmt: skip
    return Figure(quote, VS, fields)


FIGURES = [
    # -- the design: K picked on seed 0 (flow_time_study.json, the exploratory K cells)
    Figure(
        "(own/ideal/sampling: {:+.3f} against {:+.3f})",
        SEED0,
        (r(OWN_S, "K", "median_t_conv"), r(OWN_S, "T_flow", "median_t_conv")),
    ),
    # -- the runs' durations (each record's "seconds")
    Figure("candidates, {:.1f} s, record", SEED0, ("seconds",)),
    Figure("confirmation set, {:.1f} s", SEED1, ("seconds",)),
    # -- the verdicts table, cell by cell (seed 0 column, then seed 1)
    Figure(
        "| F1 T_flow ranks median_t_conv | tuned {:+.3f} [{:+.3f}, {:+.3f}], own sampling {:+.3f}, "
        "own continuous {:+.3f}, fixed sampling {:+.3f}, fixed continuous {:+.3f} |",
        SEED0,
        (
            *rci(TUNED_CELL, "T_flow", "median_t_conv"),
            *(r(s, "T_flow", "median_t_conv") for s in SETTINGS[1:]),
        ),
    ),
    Figure(
        "| tuned {:+.3f} [{:+.3f}, {:+.3f}], {:+.3f}, {:+.3f}, {:+.3f}, {:+.3f} | holds in sampling mode",
        SEED1,
        (
            *rci(TUNED_CELL, "T_flow", "median_t_conv"),
            *(r(s, "T_flow", "median_t_conv") for s in SETTINGS[1:]),
        ),
    ),
    Figure(
        "at own and fixed gains | d50: own {:+.3f} / {:+.3f}, fixed **{:+.3f}** / **{:+.3f}** |",
        SEED0,
        tuple(r(s, "T_flow", "d50") for s in SETTINGS[1:]),
    ),
    Figure(
        "| d50: own {:+.3f} / {:+.3f}, fixed **{:+.3f}** / {:+.3f} | **fails**",
        SEED1,
        tuple(r(s, "T_flow", "d50") for s in SETTINGS[1:]),
    ),
    Figure(
        "with no consistent sign | {:+.3f}, {:+.3f}, {:+.3f}, {:+.3f}, {:+.3f} |",
        SEED0,
        tuple(r(s, "J", "median_t_conv") for s in SETTINGS),
    ),
    Figure(
        "| {:+.3f}, {:+.3f}, {:+.3f}, {:+.3f}, {:+.3f} | does not hold as stated",
        SEED1,
        tuple(r(s, "J", "median_t_conv") for s in SETTINGS),
    ),
    Figure(
        "median_t_conv at the tuned gains | {:+.3f} [{:+.3f}, {:+.3f}] |",
        SEED0,
        rci(TUNED_CELL, "swing", "median_t_conv"),
    ),
    Figure("| {:+.3f} [{:+.3f}, {:+.3f}] | holds |", SEED1, rci(TUNED_CELL, "swing", "median_t_conv")),
    Figure(
        "fixed sampling) | {:+.3f}, {:+.3f}, {:+.3f}, {:+.3f} (exploratory) |",
        SEED0,
        tuple(r(s, "K", "median_t_conv") for s in SETTINGS[:4]),
    ),
    Figure(
        "| {:+.3f} [{:+.3f}, {:+.3f}], {:+.3f} [{:+.3f}, {:+.3f}], {:+.3f} [{:+.3f}, {:+.3f}], "
        "{:+.3f} [{:+.3f}, {:+.3f}] | **confirmed** in all four; also fixed continuous, {:+.3f} [{:+.3f}, {:+.3f}] |",
        SEED1,
        tuple(f for s in SETTINGS for f in rci(s, "K", "median_t_conv")),
    ),
    Figure(
        "d50 at the own gains | {:+.3f}, {:+.3f} (exploratory) |",
        SEED0,
        (r(OWN_S, "K", "d50"), r(OWN_C, "K", "d50")),
    ),
    Figure(
        "| {:+.3f} [{:+.3f}, {:+.3f}], {:+.3f} [{:+.3f}, {:+.3f}] | **confirmed** in both modes",
        SEED1,
        (*rci(OWN_S, "K", "d50"), *rci(OWN_C, "K", "d50")),
    ),
    # -- the paragraphs under the verdicts (ranges: their ends are checked to be the extremes below)
    Figure("(rho {:+.3f} on seed 0", SEED0, (r(TUNED_CELL, "J", "d50"),)),
    Figure("to {:+.3f} on seed 1), at the tuned gains too", SEED1, (r(FIXED_S, "J", "d50"),)),
    Figure("at the tuned gains too ({:+.3f} [{:+.3f}, {:+.3f}] and", SEED0, rci(TUNED_CELL, "J", "d50")),
    Figure("{:+.3f} [{:+.3f}, {:+.3f}]): tracking is what it measures", SEED1, rci(TUNED_CELL, "J", "d50")),
    Figure(
        "(sampling mode: {:+.3f} to {:+.3f})",
        SEED1,
        (r(FIXED_S, "T_flow", "median_t_conv"), r(OWN_S, "T_flow", "median_t_conv")),
    ),
    Figure("all ten cells ({:+.3f} on seed 0", SEED0, (r(FIXED_C, "K", "median_t_conv"),)),
    Figure("{:+.3f} on seed 1), d50 in seven of ten", SEED1, (r(OWN_S, "K", "median_t_conv"),)),
    Figure(
        "({:+.3f} and {:+.3f}: median_t_conv and d50)",
        SEED1,
        (r(TUNED_CELL, "K", "median_t_conv"), r(TUNED_CELL, "K", "d50")),
    ),
    Figure("(d50 of K {:+.3f} on seed 0", SEED0, (r(FIXED_S, "K", "d50"),)),
    Figure("and {:+.3f} on seed 1)", SEED1, (r(FIXED_S, "K", "d50"),)),
    Figure(
        "heading swing {:.1f} to {:.1f} rad over the candidates on seed 0",
        SEED0,
        ("per_candidate.swing_tuned[16]", "per_candidate.swing_tuned[105]"),
    ),
    # -- the closed loop at tune's gains (flow_time_vs_tuned.json)
    Figure("({:.1f} s, record ):", VS, ("seconds",)),  # prose() takes out the script's and the record's names
    closed_loop_row("lateral)", TUNED_V, search=False),
    closed_loop_row("| optimize-V quadratic, T_flow", QUAD_T, search=True),
    closed_loop_row("| optimize-V quadratic, K", QUAD_K, search=True),
    closed_loop_row("| optimize-V lateral, K", LAT_K, search=True),
    Figure(
        "| optimize-V quadratic, J (the default) | {:.4f} | {:.3f} | {:.2f} | **{:.0f}/{}**: stalls "
        "| {:.1f} / {:.1f} mm | **{:.0f}/{}** | {:.2f} +- {:.2f} / {:.2f} +- {:.2f} mm "
        "| {:.0f}/{}; {:.1f} mm left (median) | {:.1f} s |",
        VS,
        (
            f"{QUAD_J}.J",
            f"{QUAD_J}.T_flow_mean",
            f"{QUAD_J}.K",
            f"{QUAD_J}.burger.converged",
            f"{QUAD_J}.burger.starts",
            f"{QUAD_J}.burger.median_final_mm",
            f"{QUAD_J}.burger.max_final_mm",
            f"{QUAD_J}.burger+field.converged",
            f"{QUAD_J}.burger+field.starts",
            f"{QUAD_J}.burger+field.median_final_mm",
            f"{QUAD_J}.burger+field.median_final_mm_sd",
            f"{QUAD_J}.burger+field.max_final_mm",
            f"{QUAD_J}.burger+field.max_final_mm_sd",
            f"{QUAD_J}.ideal.converged",
            f"{QUAD_J}.ideal.starts",
            f"{QUAD_J}.ideal.median_final_mm",
            f"{QUAD_J}.search_s",
        ),
    ),
    Figure(
        "T_flow {:.3f} < {:.3f} < {:.3f} < {:.3f} < {:.2f} s against t_conv {:.3f} < {:.3f} < {:.3f} < {:.3f} s "
        "< stalled",
        VS,
        tuple(f"{row}.T_flow_mean" for row in (TUNED_V, QUAD_T, LAT_K, QUAD_K, QUAD_J))
        + tuple(f"{row}.burger.median_t_conv" for row in (TUNED_V, QUAD_T, LAT_K, QUAD_K)),
    ),
    Figure(
        "only the two K results (T_flow {:.3f} and {:.3f} s) swap places",
        VS,
        (f"{LAT_K}.T_flow_mean", f"{QUAD_K}.T_flow_mean"),
    ),
    Figure(
        "({:.3f} against {:.3f} s) and on",
        VS,
        (f"{QUAD_T}.burger.median_t_conv", f"{TUNED_V}.burger.median_t_conv"),
    ),
    Figure(
        "({:.2f} +- {:.2f} against {:.2f} +- {:.2f} s)",
        VS,
        (
            f"{QUAD_T}.burger+field.median_t_conv",
            f"{QUAD_T}.burger+field.median_t_conv_sd",
            f"{TUNED_V}.burger+field.median_t_conv",
            f"{TUNED_V}.burger+field.median_t_conv_sd",
        ),
    ),
    Figure("(J_X {:.3f} against {:.3f})", VS, (f"{QUAD_K}.J", f"{QUAD_T}.J")),
    Figure("converges from every start, in {:.1f} s median", VS, (f"{QUAD_K}.burger.median_t_conv",)),
    Figure("ends on a quadratic too (c = {:.4f})", VS, (f"{LAT_K}.params.c",)),
    Figure("2 of 32 converge, {:.1f} mm left at 60 s", VS, (f"{QUAD_J}.ideal.median_final_mm",)),
    Figure("({:.2f} s) says so", VS, (f"{QUAD_J}.T_flow_mean",)),
    Figure("max V/|x|^2 = {:.3f}, the", TUNED, ("constraint.upper",)),
    Figure("same as a {:.3f} times larger gamma", TUNED, ("constraint.upper",)),
    Figure(
        "largest final distance {:.2f} +- {:.2f} mm over the seeds",
        VS,
        (f"{QUAD_K}.burger+field.max_final_mm", f"{QUAD_K}.burger+field.max_final_mm_sd"),
    ),
    Figure("the tuned V stops {:.1f} mm out in median", VS, (f"{TUNED_V}.burger.median_final_mm",)),
    Figure(
        "(sampling mode, {:+.3f} to {:+.3f})",
        SEED1,
        (r(FIXED_S, "T_flow", "median_t_conv"), r(OWN_S, "T_flow", "median_t_conv")),
    ),
]

STATED: dict[str, str] = {}  # the page sets no decimal of its own

# Figures no record or code setting holds; each stays on the page, listed with why (the test still
# fails on any other unnamed number).
UNBACKED = {
    "within 0.3 % of that": "the search pass's agreement with the full pass: the bound is the inline "
    "rtol=3e-3 of tests/test_flowtime.py::test_the_search_pass_agrees_with_the_full_pass (and a comment "
    "at lyapopt/flowtime.py TRAIN_STEPS), not a named setting or a record",
}


def _study():
    """benchmarks/flow_time_study.py, for its render() (the tables of the page)."""
    path = os.path.join("benchmarks", "flow_time_study.py")
    spec = importlib.util.spec_from_file_location("flow_time_study", path)
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, "benchmarks")  # its j_study and _output
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove("benchmarks")
    return module


def test_every_figure_of_the_page_is_named():
    study = _study()
    text = prose(open(PAGE, encoding="utf-8").read())
    for record in (SEED0, SEED1):
        tables = study.render(read_record(record))
        assert tables in text, f"{PAGE} does not carry the tables rendered from {record}"
        text = text.replace(tables, "")
    assert FIGURES, "no figures named"
    assert_every_figure_named(text, FIGURES, STATED | UNBACKED)


def test_the_rows_are_the_named_ones():
    rows = read_record(VS)["rows"]
    assert [row["V"] for row in rows] == list(ROWS)
    assert rows[ROWS["optimize-V lateral, K"]]["family"] == "lateral"


def test_the_quoted_ranges_are_the_records_extremes():
    """A range or extreme the page quotes names one field: that field is the extreme, as printed."""
    s0, s1 = read_record(SEED0), read_record(SEED1)

    def rhos(predictor, metric, cells=SETTINGS):
        return [d["cells"][c][predictor][metric]["r"] for d in (s0, s1) for c in cells]

    j_d50 = rhos("J", "d50")
    assert format(min(j_d50), "+.3f") == format(s0["cells"][TUNED_CELL]["J"]["d50"]["r"], "+.3f")
    assert format(max(j_d50), "+.3f") == format(s1["cells"][FIXED_S]["J"]["d50"]["r"], "+.3f")
    t_sampling = rhos("T_flow", "median_t_conv", (OWN_S, FIXED_S))
    assert format(min(t_sampling), "+.3f") == format(
        s1["cells"][FIXED_S]["T_flow"]["median_t_conv"]["r"], "+.3f"
    )
    assert format(max(t_sampling), "+.3f") == format(
        s1["cells"][OWN_S]["T_flow"]["median_t_conv"]["r"], "+.3f"
    )
    k_t = rhos("K", "median_t_conv")
    assert format(min(k_t), "+.3f") == format(s0["cells"][FIXED_C]["K"]["median_t_conv"]["r"], "+.3f")
    assert format(max(k_t), "+.3f") == format(s1["cells"][OWN_S]["K"]["median_t_conv"]["r"], "+.3f")
    swing = s0["per_candidate"]["swing_tuned"]
    assert (swing.index(min(swing)), swing.index(max(swing))) == (16, 105)
    # the farthest any converging run ends: the K quadratic's largest final distance under noise
    rows = read_record(VS)["rows"]
    farthest = max(
        (row[plant]["max_final_mm"], i, plant)
        for i, row in enumerate(rows)
        for plant in ("burger", "burger+field", "ideal")
        if row[plant]["converged"] == row[plant]["starts"]
    )
    assert farthest[1:] == (ROWS["optimize-V quadratic, K"], "burger+field")

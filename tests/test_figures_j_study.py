"""docs/j-study.md: every decimal number of the page's prose held by name, exactly.

Each figure names its record (benchmarks/records/j_study_quick.json for the quick run's sections,
j_study_full.json for "Results of the full run") or the setting of benchmarks/j_study.py it
quotes, and the field; the tables the script renders from each record (``render``) are checked
whole and left out. A decimal number that no figure and no stated definition covers fails the test.
"""

import importlib.util
import math
import os

import numpy as np
from records import Figure, assert_every_figure_named, prose, read_record

ROOT = os.path.join(os.path.dirname(__file__), os.pardir)
DOC = os.path.join(ROOT, "docs", "j-study.md")
QUICK = "benchmarks/records/j_study_quick.json"
FULL = "benchmarks/records/j_study_full.json"
CODE = "benchmarks.j_study"  # the settings the study ran with

_spec = importlib.util.spec_from_file_location("j_study", os.path.join(ROOT, "benchmarks", "j_study.py"))
study = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(study)

RC = "{:+.3f} [{:+.3f}, {:+.3f}]"  # rho [95 % interval], as the page and render() print them


def head(key: str) -> tuple[str, ...]:
    """A headline cell (all candidates, own gains, ideal): rho and its interval."""
    return (f"spearman.J.{key}", f"ci95.J.{key}[0]", f"ci95.J.{key}[1]")


def cell(setting: str, family: str, metric: str) -> tuple[str, ...]:
    """A cell of the record: rho of J_X with ``metric`` in ``setting`` (gains/profile/mode, or
    gains/profile/both for median_t_conv pooled over both modes) over ``family``."""
    p = f"cells.{setting}.{family}.{metric}"
    return (f"{p}.r", f"{p}.ci95[0]", f"{p}.ci95[1]")


def gamma_rho(family: str) -> tuple[str, ...]:
    """rho of J_X with the own gamma (post hoc) over ``family``."""
    p = f"post_hoc.J_vs_own_gamma.{family}"
    return (f"{p}.r", f"{p}.ci95[0]", f"{p}.ci95[1]")


def r_of(setting: str, family: str, metric: str) -> str:
    return f"cells.{setting}.{family}.{metric}.r"


def h7(metric: str, verdict: str) -> str:
    return f"verdicts.H7.{metric}.{verdict}"


# the eight settings in the order the page lists them: own before fixed, ideal before burger,
# sampling before continuous
SETTINGS = tuple(
    f"{g}/{p}/{m}" for g in ("own", "fixed") for p in ("ideal", "burger") for m in ("sampling", "continuous")
)
SETTINGS_CONVERGED = tuple(f"converged.{s}" for s in SETTINGS)


def _headline_row(src: str, label: str, metric: str) -> Figure:
    return Figure(
        f"| {label} | {RC} | {RC} |", src, head(f"{metric}_sampling") + head(f"{metric}_continuous")
    )


FIGURES = [
    # ---- Design: the settings of benchmarks/j_study.py
    Figure("one sample per {:g} ms block, t_k =\n{} k)", f"{CODE}:SAMPLE", ("*1e3", "")),
    Figure("T_init the initial stage ({:g} s,", f"{CODE}:T_INIT", ("",)),
    Figure("(tolerance {:g} mm / {} rad,", f"{CODE}:TOL", ("[0]*1e3", "[1]")),
    Figure("k1 = {}, k2", f"{CODE}:K1", ("",)),
    Figure("k2 = {:g} (k1 k2 = 4)", f"{CODE}:K2", ("",)),
    Figure(
        "|a_1| + k1 sqrt(omega |a_12|) <= {} m/s and |a_2| + k2 sqrt(omega |a_12|) <= {} rad/s",
        f"{CODE}:BOX",
        ("[0]", "[1]"),
    ),
    Figure("P1's gains for every candidate, gamma {},", f"{CODE}:FIXED_GAMMA", ("",)),
    Figure("k1 {}, k2", f"{CODE}:K1", ("",)),
    # ---- Results, the quick run
    Figure("## Results (, {} candidates, {} s wall", QUICK, ("candidates", "seconds")),
    Figure(
        "J_X ranges\nover {} to {} (largest error estimate {}); the own gamma over {} to {}.",
        QUICK,
        ("J_range[0]", "J_range[1]", "J_error_max", "own_gamma_range[0]", "own_gamma_range[1]"),
    ),
    _headline_row(QUICK, "H1, H2 | tracking (rms, matched time)", "tracking"),
    _headline_row(QUICK, "H3 | d50 (matched progress)", "d50"),
    _headline_row(QUICK, "H3 | d90", "d90"),
    _headline_row(QUICK, "H4 | path_ratio", "path_ratio"),
    _headline_row(QUICK, "H5 | excursion (initial stage)", "excursion"),
    Figure(f"| H5 | reversals (initial stage) | {RC} | n/a |", QUICK, head("reversals_sampling")),
    _headline_row(QUICK, "H6 | median_t_conv", "median_t_conv"),
    Figure(f"(pooled over both modes {RC})", QUICK, head("median_t_conv")),
    # the confounder
    Figure(f"rho(J_X, own gamma) = {RC}\nover all candidates", QUICK, gamma_rho("all")),
    Figure(f"every family but valpha, {RC}, has", QUICK, gamma_rho("valpha")),
    Figure("(gamma {} for all, so no such confounder)", f"{CODE}:FIXED_GAMMA", ("",)),
    Figure(
        f"median_t_conv has rho {RC} on ideal and {RC} on burger",
        QUICK,
        cell("fixed/ideal/both", "all", "median_t_conv") + cell("fixed/burger/both", "all", "median_t_conv"),
    ),
    Figure(
        f"within valpha it is {RC} on ideal (a larger",
        QUICK,
        cell("fixed/ideal/both", "valpha", "median_t_conv"),
    ),
    # the fixed gains
    Figure(
        "on the ideal profile, {:+.3f}\n[{:+.3f}, {:+.3f}] (sampling) and " + RC + " (continuous)",
        QUICK,
        cell("fixed/ideal/sampling", "all", "tracking") + cell("fixed/ideal/continuous", "all", "tracking"),
    ),
    Figure(
        "and d50 likewise ({:+.3f}\n[{:+.3f}, {:+.3f}], " + RC + ")",
        QUICK,
        cell("fixed/ideal/sampling", "all", "d50") + cell("fixed/ideal/continuous", "all", "d50"),
    ),
    Figure(f"relation remains ({RC})", QUICK, cell("fixed/burger/sampling", "all", "tracking")),
    Figure(
        "the continuous one vanishes ({:+.3f} [{:+.3f},\n{:+.3f}])",
        QUICK,
        cell("fixed/burger/continuous", "all", "tracking"),
    ),
    Figure(
        f"holds on burger in both modes ({RC}, " + "{:+.3f} [{:+.3f},\n{:+.3f}])",
        QUICK,
        cell("fixed/burger/sampling", "all", "path_ratio")
        + cell("fixed/burger/continuous", "all", "path_ratio"),
    ),
    # tracking_xy
    Figure(
        f"sampling mode {RC} (own\ngains, ideal), {RC} (own, burger), {RC} (fixed, ideal), "
        + "{:+.3f}\n[{:+.3f}, {:+.3f}] (fixed, burger)",
        QUICK,
        cell("own/ideal/sampling", "all", "tracking_xy")
        + cell("own/burger/sampling", "all", "tracking_xy")
        + cell("fixed/ideal/sampling", "all", "tracking_xy")
        + cell("fixed/burger/sampling", "all", "tracking_xy"),
    ),
    Figure(
        f"Continuous mode: {RC} and {RC} at the own gains",
        QUICK,
        cell("own/ideal/continuous", "all", "tracking_xy")
        + cell("own/burger/continuous", "all", "tracking_xy"),
    ),
    Figure(f"{RC} at the fixed gains on ideal", QUICK, cell("fixed/ideal/continuous", "all", "tracking_xy")),
    Figure(
        "(none: the {:+.3f} of  there is the\nheading's)",
        QUICK,
        (r_of("fixed/ideal/continuous", "all", "tracking"),),
    ),
    Figure(
        f"{RC} at the fixed gains on burger.", QUICK, cell("fixed/burger/continuous", "all", "tracking_xy")
    ),
    # H7 and convergence
    Figure(
        "tracking {} hold, {} inconclusive, {} contradicted; d50 {} hold, {} inconclusive; d90 {} / {} / {};\n"
        "path_ratio {} / {} / {}; excursion {} / {} / {}; reversals {} hold, {} n/a",
        QUICK,
        tuple(h7("tracking", v) for v in ("holds", "inconclusive", "contradicted"))
        + (h7("d50", "holds"), h7("d50", "inconclusive"))
        + tuple(
            h7(m, v)
            for m in ("d90", "path_ratio", "excursion")
            for v in ("holds", "inconclusive", "contradicted")
        )
        + (h7("reversals", "holds"), h7("reversals", "n/a")),
    ),
    Figure(
        "(all\ncandidates {:+.3f} [{:+.3f}, {:+.3f}])",
        QUICK,
        cell("own/burger/continuous", "all", "tracking"),
    ),
    Figure(
        "own gains {} (ideal, sampling), {} (ideal, continuous), {} and {}\n(burger); fixed gains {}, {}, {}, {}.",
        QUICK,
        SETTINGS_CONVERGED,
    ),
    Figure("the distance left at {:g} s", QUICK, ("horizon_s",)),
    Figure("Its wall time ({} s) is longer", QUICK, ("seconds",)),
    # ---- Results of the full run
    Figure(
        "## Results of the full run ({} candidates, {} starts, {} s)",
        FULL,
        ("candidates", "starts", "seconds"),
    ),
    Figure(
        "{} candidates ({} published, {} diag, {}\nquadratic, {} valpha, {} lateral, {} sos; seed {})",
        FULL,
        ("candidates",) + tuple(f"families.{f}" for f in study.FAMILIES) + ("seed",),
    ),
    Figure("t_conv horizon {:g} s, the same {:g} s tracking window", FULL, ("horizon_s", "window_s")),
    Figure("j_study_full.json`, {} s on the otherwise idle 2 cores", FULL, ("seconds",)),
    Figure(
        "J_X ranges over {} to {}; the own gamma\nover {} to {}.",
        FULL,
        ("J_range[0]", "J_range[1]", "own_gamma_range[0]", "own_gamma_range[1]"),
    ),
    Figure(
        "Converged runs of 5280 per setting: own\ngains {}, {}, {}, {}; fixed gains {}, {}, {}, {} (ideal sampling,",
        FULL,
        SETTINGS_CONVERGED,
    ),
    _headline_row(FULL, "H1, H2 | tracking (rms, matched time)", "tracking"),
    _headline_row(FULL, "H3 | d50 (matched progress)", "d50"),
    _headline_row(FULL, "H3 | d90", "d90"),
    _headline_row(FULL, "H4 | path_ratio", "path_ratio"),
    _headline_row(FULL, "H5 | excursion (initial stage)", "excursion"),
    _headline_row(FULL, "H6 | median_t_conv", "median_t_conv"),
    Figure(f"(pooled {RC})", FULL, head("median_t_conv")),
    Figure(
        "(d50 {:+.3f} to {:+.3f}, d90 {:+.3f} to {:+.3f})",
        FULL,
        (
            "spearman.J.d50_continuous",
            "spearman.J.d50_sampling",
            "spearman.J.d90_continuous",
            "spearman.J.d90_sampling",
        ),
    ),
    Figure(
        "at the own gains {:+.3f}, {:+.3f} (ideal) and {:+.3f}, {:+.3f} (burger), at the fixed\n"
        "gains {:+.3f}, {:+.3f} (ideal) and {:+.3f}, {:+.3f} (burger)",
        FULL,
        tuple(r_of(s, "all", "d50") for s in SETTINGS),
    ),
    Figure(
        f"({RC} sampling, " + "{:+.3f}\n[{:+.3f}, {:+.3f}] continuous)",
        FULL,
        cell("fixed/burger/sampling", "all", "tracking") + cell("fixed/burger/continuous", "all", "tracking"),
    ),
    Figure(
        "in continuous mode ({:+.3f} [{:+.3f},\n{:+.3f}])",
        FULL,
        cell("own/burger/continuous", "all", "tracking"),
    ),
    Figure("rho(J_X, own gamma) is {:+.3f} [{:+.3f},\n{:+.3f}] over all candidates", FULL, gamma_rho("all")),
    Figure("(quick: {:+.3f})", QUICK, ("post_hoc.J_vs_own_gamma.all.r",)),
    Figure(
        "per family {:+.3f} (diag), {:+.3f} (quadratic), {:+.3f}\n(lateral), {:+.3f} (sos), and {:+.3f} for valpha",
        FULL,
        tuple(f"post_hoc.J_vs_own_gamma.{f}.r" for f in ("diag", "quadratic", "lateral", "sos", "valpha")),
    ),
    Figure(
        f"({RC} ideal, {RC} burger);",
        FULL,
        cell("fixed/ideal/both", "all", "median_t_conv") + cell("fixed/burger/both", "all", "median_t_conv"),
    ),
    Figure(
        f"within valpha it is {RC} on ideal (the paper's",
        FULL,
        cell("fixed/ideal/both", "valpha", "median_t_conv"),
    ),
    Figure(
        "faster convergence ({:+.3f} [{:+.3f},\n{:+.3f}] ideal, " + RC + " burger)",
        FULL,
        cell("fixed/ideal/continuous", "all", "median_t_conv")
        + cell("fixed/burger/continuous", "all", "median_t_conv"),
    ),
    Figure(
        "with neither ({:+.3f} [{:+.3f},\n{:+.3f}], " + RC + ")",
        FULL,
        cell("fixed/ideal/sampling", "all", "median_t_conv")
        + cell("fixed/burger/sampling", "all", "median_t_conv"),
    ),
    Figure(
        "tracking {} hold, {} inconclusive, {} contradicted; d50 {} hold, {} inconclusive; d90 {} / {} / 0;"
        " path_ratio {} / {} / {}; excursion {} / {} / {}; reversals n/a in all {}",
        FULL,
        tuple(h7("tracking", v) for v in ("holds", "inconclusive", "contradicted"))
        + (h7("d50", "holds"), h7("d50", "inconclusive"), h7("d90", "holds"), h7("d90", "inconclusive"))
        + tuple(
            h7(m, v) for m in ("path_ratio", "excursion") for v in ("holds", "inconclusive", "contradicted")
        )
        + (h7("reversals", "n/a"),),
    ),
    Figure("d50 now holds in {} of 56 cells", FULL, (h7("d50", "holds"),)),
    Figure("against {} in the quick run", QUICK, (h7("d50", "holds"),)),
]

# Numbers the page itself sets: the pre-registered design's definitions, literals in
# benchmarks/j_study.py that no attribute names (the starts are checked against the code below).
STATED = {
    "for p in {0.5, 0.9}": "the progress levels that define d50 and d90 (literals of run_setting)",
    "c log-uniform in [0.1, 4]": "the lateral family's range of c (a literal of candidates())",
    "Q = blockdiag(P, 0) + 0.25 G G^T / 9 + 0.01 I": "the sos family's definition (literals of candidates())",
    "on the circle of radius 0.707 m": "the start ring of starts() (checked below)",
    "the full run adds headings +-0.75 rad": "the full run's extra headings of starts() (checked below)",
    "the 8 bearings at headings 0 and +-0.75 rad": "the same starts, in the full run's section",
}

# Figures no record or code holds, left in the page: none.
UNBACKED: dict[str, str] = {}


def _rest() -> str:
    """The page's prose without the tables render() writes from each record (checked exactly)."""
    rest = prose(open(DOC).read())
    for path in (QUICK, FULL):
        tables = study.render(read_record(path))
        assert tables in rest, f"the tables of {path} are not rendered in docs/j-study.md"
        rest = rest.replace(tables, "")
    return rest


def test_every_figure_is_named():
    assert FIGURES and len(FIGURES) > 50
    assert_every_figure_named(_rest(), FIGURES, {**STATED, **UNBACKED})


def test_the_stated_settings_are_the_codes():
    """The starts the design states are starts()'s; the fixed gains are P1's."""
    from controllers.presets import PRESETS

    quick, full = study.starts(False), study.starts(True)
    assert len(quick) == 8 and len(full) == 24
    np.testing.assert_allclose(np.hypot(full[:, 0], full[:, 1]), 0.707)
    np.testing.assert_allclose(sorted(set(np.round(full[:, 2], 12))), [-0.75, 0.0, 0.75])
    np.testing.assert_allclose(quick[:, 2], 0.0)
    p1 = PRESETS["P1"]
    assert (p1.gamma, p1.k1, p1.k2, p1.omega) == (study.FIXED_GAMMA, study.K1, study.K2, study.OMEGA)
    assert study.OMEGA == 2 * math.pi

"""benchmarks/j_vs_closed_loop.py: the rank-correlation helpers and the modified functionals."""

import importlib.util
import math
import os

import numpy as np
import pytest

from lyapopt.inputs import BoxInputs, DiffDrive

_PATH = os.path.join(os.path.dirname(__file__), os.pardir, "benchmarks", "j_vs_closed_loop.py")
_spec = importlib.util.spec_from_file_location("j_vs_closed_loop", _PATH)
study = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(study)


def test_ranks_inf_last_and_ties_averaged():
    r = study.ranks(np.array([3.0, np.inf, 1.0, np.inf, 3.0]))
    np.testing.assert_array_equal(r, [2.5, 4.5, 1.0, 4.5, 2.5])
    with pytest.raises(ValueError):
        study.ranks(np.array([1.0, np.nan]))


def test_spearman():
    # a non-converged candidate (inf) counts as the slowest
    assert study.spearman([0.1, 0.2, 0.3], [1.0, 5.0, np.inf]) == pytest.approx(1.0)
    assert study.spearman([0.1, 0.2, 0.3], [np.inf, 5.0, 1.0]) == pytest.approx(-1.0)
    # ties: ranks (1, 2.5, 2.5) against (1, 2, 3): rho = 0.866...
    assert study.spearman([1.0, 2.0, 3.0], [1.0, np.inf, np.inf]) == pytest.approx(math.sqrt(3) / 2)
    # all runs failed: nothing to rank
    assert study.spearman([1.0, 2.0, 3.0], [np.inf, np.inf, np.inf]) is None


def _diag(*c):
    return np.diag(np.array(c, dtype=float))[None]


def test_j_bounded_scaled_reduces_to_j_x():
    """With a bound no gradient reaches, J_U^gamma is J_X; V_1 gives exactly 1/3 (docs/math.md section 3)."""
    P = np.concatenate([_diag(1, 1, 1), _diag(2, 1, 1)])
    jx = study.j_x(P, n=16).value
    np.testing.assert_allclose(jx, [1 / 3, 0.3056330046], atol=1e-5)
    loose = study.j_bounded_scaled(P, 0.05, BoxInputs((1e3, 1e3)), n=16)
    np.testing.assert_allclose(loose.value, jx, atol=1e-9)
    wide = study.j_bounded_scaled(P, 0.05, DiffDrive(1e3, 0.16), n=16)
    np.testing.assert_allclose(wide.value, jx, atol=1e-9)


def test_j_bounded_scaled_saturates_towards_one():
    """gamma grad V far outside U: almost none of the flow can be followed, J_U^gamma -> 1."""
    huge = study.j_bounded_scaled(_diag(1, 1, 1), 1e4, DiffDrive(0.2, 0.16), n=8).value[0]
    assert 0.99 < huge <= 1.0
    # and it never lies below J_X (a smaller U can only increase the infimum)
    mid = study.j_bounded_scaled(_diag(1, 1, 1), 0.5, DiffDrive(0.2, 0.16), n=8).value[0]
    assert 1 / 3 - 1e-9 <= mid <= huge


def test_slowest_descent_closed_form():
    """T_slow = max of x^T P x / (4 x^T P^2 x) = 1 / (4 lambda_min): exactly 1 / (4 c) for P = c I,
    and within a few per cent (the nodes miss the eigenvector) for a diagonal P."""
    T = study.slowest_descent(np.concatenate([_diag(1, 1, 1), _diag(2, 2, 2), _diag(1.5, 0.5, 1.0)]), n=16)
    np.testing.assert_allclose(T[:2], [0.25, 0.125], rtol=1e-12)
    assert 0.5 * 0.95 < T[2] <= 0.5


def test_candidates_normalised():
    P, labels = study.sample_candidates(3, 3, 2, seed=1)
    assert len(P) == 8 and labels.count("valpha") == 2
    np.testing.assert_allclose(np.trace(P, axis1=1, axis2=2), 3.0)
    assert np.all(np.linalg.eigvalsh(P) > 0)
    np.testing.assert_allclose(P[3], np.eye(3))  # V_1 is the first quadratic


# ---------------------------------------------------------------- benchmarks/j_study.py (docs/j-study.md)

_PATH2 = os.path.join(os.path.dirname(__file__), os.pardir, "benchmarks", "j_study.py")
_spec2 = importlib.util.spec_from_file_location("j_study", _PATH2)
tracking_study = importlib.util.module_from_spec(_spec2)
_spec2.loader.exec_module(tracking_study)
ROOT = os.path.join(os.path.dirname(__file__), os.pardir)
RECORD = os.path.join(ROOT, "benchmarks", "records", "j_study_quick.json")
FULL_RECORD = os.path.join(ROOT, "benchmarks", "records", "j_study_full.json")
FULL_HEADER = "## Results of the full run"
DOC = os.path.join(ROOT, "docs", "j-study.md")


def test_study_candidates_and_published_j():
    params, fam, names = tracking_study.candidates(1, seed=0)
    counts = {f: fam.count(f) for f in tracking_study.FAMILIES}
    assert counts == {"published": 10, "diag": 25, "quadratic": 25, "valpha": 15, "lateral": 20, "sos": 20}
    assert names[7:10] == ["V_2", "V_4", "V_10"]
    assert np.all(np.linalg.eigvalsh(params["Q"][fam.index("sos")]) > 0)
    # the one V of the study reproduces the published table (docs/math.md section 3)
    first = {k: v[:7] for k, v in params.items()}
    np.testing.assert_allclose(
        tracking_study.j_x(first).value,
        [1 / 3, 0.3056330046, 0.3658334380, 0.4716108270, 0.2122939593, 0.2227561685, 0.4218726027],
        atol=1e-6,
    )


def test_own_gamma_fits_the_box():
    """V_1 from the ring at heading 0: |a_12| is largest at bearing 90 deg (|b_12| = 2 r), where
    u_2 = k2 sqrt(omega gamma 2 r) binds: gamma = (2.84 / k2)^2 / (omega 2 r)."""
    params, _, _ = tracking_study.candidates(1, seed=0)
    first = {k: v[:1] for k, v in params.items()}
    g = tracking_study.own_gamma(first, tracking_study.starts(False))
    np.testing.assert_allclose(g, (2.84 / 8.0) ** 2 / (2 * math.pi * 2 * 0.707), rtol=1e-9)


def _record(path=RECORD):
    from records import read_record

    return read_record(path)


def test_record_has_the_headline():
    doc = _record()
    assert doc["candidates"] >= 110
    for key in ("tracking_sampling", "tracking_continuous", "median_t_conv"):
        r, (lo, hi) = doc["spearman"]["J"][key], doc["ci95"]["J"][key]
        assert -1 <= lo <= r <= hi <= 1


def test_doc_numbers_come_from_the_record():
    """docs/j-study.md carries the tables the script renders from the committed record (each
    figure of its prose by name: tests/test_figures_j_study.py)."""
    doc, text = _record(), open(DOC).read()
    assert tracking_study.render(doc) in text
    results = text[text.index("## Results") : text.index(FULL_HEADER)]
    assert f"{doc['seconds']:.1f} s" in results
    assert f"{doc['candidates']} candidates" in results
    # the unsigned numbers of the prose: J's range, the own gamma's, the converged counts
    assert "J_X ranges\nover {} to {}".format(*doc["J_range"]) in results
    assert "own gamma over {} to {}".format(*doc["own_gamma_range"]) in results
    c = doc["converged"]
    assert (
        f"own gains {c['own/ideal/sampling']} (ideal, sampling), {c['own/ideal/continuous']} (ideal, continuous), "
        f"{c['own/burger/sampling']} and {c['own/burger/continuous']}\n(burger); fixed gains {c['fixed/ideal/sampling']}, "
        f"{c['fixed/ideal/continuous']}, {c['fixed/burger/sampling']}, {c['fixed/burger/continuous']}"
    ) in results
    h7 = doc["verdicts"]["H7"]["tracking"]
    assert f"tracking {h7['holds']} hold, {h7['inconclusive']} inconclusive, {h7['contradicted']} contradicted" in results


def test_the_full_run_section_comes_from_the_full_record():
    """The full run (220 candidates, 24 starts, 120 s) has its own section, its tables rendered
    from its record (its correlations, counts and ranges by name: tests/test_figures_j_study.py)."""
    doc, text = _record(FULL_RECORD), open(DOC).read()
    assert doc["candidates"] == 220 and doc["starts"] == 24 and doc["horizon_s"] == 120.0
    section = text[text.index(FULL_HEADER) :]
    assert tracking_study.render(doc) in section
    assert f"{doc['seconds']:.1f} s" in section and f"{doc['candidates']} candidates" in section
    assert "J_X ranges over {} to {}".format(*doc["J_range"]) in section
    assert "own gamma\nover {} to {}".format(*doc["own_gamma_range"]) in section
    c = doc["converged"]
    assert f"own\ngains {c['own/ideal/sampling']}, {c['own/ideal/continuous']}, {c['own/burger/sampling']}, {c['own/burger/continuous']}; fixed gains" in section
    h7 = doc["verdicts"]["H7"]
    assert f"tracking {h7['tracking']['holds']} hold, {h7['tracking']['inconclusive']} inconclusive" in section
    v = doc["verdicts"]
    assert v["H1"]["tracking_sampling"] == v["H2"]["tracking_continuous"] == "holds"
    assert v["H4"]["path_ratio_continuous"] == "contradicted"


"""`--system` on `lyapopt score` and `lyapopt optimize-V`: J_X of the Brockett integrator (n = 3) and
the three-input integrator brockett3 (n = 6) from the command line equals the Python API's, a
brute-force NumPy mean on the same grid and a Richardson-extrapolated NumPy reference; optimize-V
lowers J on both and writes a V file that records the system; bad flags are one line, exit 2."""

import json

import numpy as np
import pytest
from test_systems import brockett3_fields_by_hand, brockett_fields_by_hand, numpy_J

from lyapopt import vfile
from lyapopt.candidates import get_family
from lyapopt.domain import Box
from lyapopt.problem import Problem
from lyapopt.quadrature import parse_rule
from lyapopt.systems import SYSTEMS
from lyapopt_cli import main

FIELDS = {"brockett": brockett_fields_by_hand, "brockett3": brockett3_fields_by_hand}


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def api_J(system: str, rule: str, c_values: list[tuple[float, ...]]) -> np.ndarray:
    """J of the diagonal quadratics c on [-1, 1]^n through the Python API (Problem.score)."""
    sys_ = SYSTEMS[system]
    family = get_family("diag", n=sys_.n)
    params = {f"c{i + 1}": np.array([c[i] for c in c_values]) for i in range(sys_.n)}
    problem = Problem(system=sys_, domain=Box.cube(1.0, sys_.n), rule=parse_rule(rule))
    return problem.score(family, params, progress=False).value


def score_json(capsys, *argv) -> list[dict]:
    code, out, err = run(capsys, "score", "--format", "json", *argv)
    assert code == 0, err
    return json.loads(out)


@pytest.mark.parametrize("system,N", [("brockett", 20), ("brockett3", 6)])
def test_score_on_a_grid_is_the_python_api_and_the_numpy_brute_force(capsys, system, N):
    rows = score_json(capsys, "--system", system, "--param", "c1=1,2", "--param", "c2=0.5", "--rule", f"grid:{N}")
    n = SYSTEMS[system].n
    cs = [(1.0, 0.5) + (1.0,) * (n - 2), (2.0, 0.5) + (1.0,) * (n - 2)]
    assert [tuple(r["params"][f"c{i + 1}"] for i in range(n)) for r in rows] == cs
    J = np.array([r["J"] for r in rows])
    np.testing.assert_array_equal(J, api_J(system, f"grid:{N}", cs))
    np.testing.assert_allclose(J, [numpy_J(FIELDS[system], c, N) for c in cs], rtol=1e-12)


@pytest.mark.parametrize(
    "system,rule,default,coarse,fine,tol",
    [("brockett", "gauss:32", True, 40, 80, 1e-7), ("brockett3", "gauss:8", False, 4, 8, 5e-5)],
)
def test_score_J_converges_to_the_extrapolated_numpy_reference(capsys, system, rule, default, coarse, fine, tol):
    """V = |x|^2: the CLI's Gauss-Legendre J (brockett: the score default gauss:32; brockett3 given
    gauss:8) within ``tol`` and within its own error estimate of the Richardson extrapolation
    (4 J_fine - J_coarse) / 3 of NumPy's midpoint grids (their error is O(h^2))."""
    rows = score_json(capsys, "--system", system, *([] if default else ["--rule", rule]))
    n = SYSTEMS[system].n
    reference = (4 * numpy_J(FIELDS[system], (1.0,) * n, fine) - numpy_J(FIELDS[system], (1.0,) * n, coarse)) / 3
    assert rows[0]["J"] == float(api_J(system, rule, [(1.0,) * n])[0])
    assert abs(rows[0]["J"] - reference) <= min(tol, rows[0]["J_err"] + 1e-9), (rows[0], reference)


def test_score_default_rule_follows_the_dimension(capsys):
    """Without --rule, brockett3's 6 axes get gauss:6 (about the 32^3 nodes of the default gauss:32)."""
    rows = score_json(capsys, "--system", "brockett3", "--param", "c4=0.25")
    c = (1.0, 1.0, 1.0, 0.25, 1.0, 1.0)
    assert rows[0]["J"] == float(api_J("brockett3", "gauss:6", [c])[0])
    assert rows[0]["J"] == pytest.approx(0.4, abs=0.1)


def test_unicycle_is_the_default_and_unchanged(capsys):
    plain = run(capsys, "score", "--param", "c1=2", "--rule", "gauss:64", "--format", "json")
    named = run(capsys, "score", "--system", "unicycle", "--param", "c1=2", "--rule", "gauss:64", "--format", "json")
    assert plain == named and plain[0] == 0
    assert abs(json.loads(plain[1])[0]["J"] - 0.3056330046) < 1e-9  # the published table


@pytest.mark.parametrize(
    "system,family,rule,n_params",
    [("brockett", "diag", "gauss:16", 3), ("brockett3", "quadratic", "gauss:6", 21)],
)
def test_optimize_V_lowers_J_and_the_file_records_the_system(capsys, tmp_path, system, family, rule, n_params):
    """One start (the family's example, P = I) and 10 steps (one compiled chunk): the V found has
    less than half its start's J on the same rule, the file records the system, its domain and the
    family's dimension, and `score --V` re-scores it to the file's J."""
    out = tmp_path / "V.json"
    argv = ["optimize-V", "--system", system, "--family", family, "--steps", "10", "--restarts", "1"]
    code, text, err = run(capsys, *argv, "--rule", rule, "--out", str(out))
    assert code == 0, err
    n = SYSTEMS[system].n
    loaded = vfile.load(str(out))
    raw = loaded.raw
    assert (raw["system"], raw["family"], raw["rule"], len(raw["domain"])) == (system, family, rule, n)
    assert raw["family_options"] == ({} if n == 3 else {"n": n}) and len(raw["params"]) == n_params
    assert loaded.family.n == n and np.shape(raw["matrix"]) == (n, n)
    start = api_J(system, rule, [(1.0,) * n])[0]
    assert raw["J"] < 0.5 * start, (raw["J"], start)
    assert f"{family} example" in text and f"{start:.10g}" in text  # the start beside the result
    rescored = score_json(capsys, "--V", str(out))
    assert rescored[0]["J"] == pytest.approx(raw["J"], abs=1e-12)


@pytest.mark.parametrize(
    "argv,message",
    [
        (["score", "--system", "nope"], "--system: unknown system 'nope'; known: brockett, brockett3, car, unicycle"),
        (["optimize-V", "--system", "nope"], "--system: unknown system 'nope'; known: brockett, brockett3, car, unicycle"),
        (
            ["score", "--system", "brockett3", "--family", "valpha"],
            "--family valpha: a family of 3 states, and --system brockett3 has n = 6; allowed: diag, quadratic, sos, sosnet",
        ),
        (["optimize-V", "--system", "brockett3", "--family", "lateral"], "--family lateral: a family of 3 states"),
        (["score", "--system", "brockett3", "--U", "box:1,1"], "--U box:1,1: bounded input sets are for 2 inputs"),
        (["score", "--system", "brockett3", "--domain", "-1,1"], "--domain: expected 6 intervals LO,HI"),
        (["score", "--system", "brockett", "--closed-loop"], "--closed-loop: the closed loop (the robot's controller"),
        (
            ["optimize-V", "--system", "car", "--objective", "flow-time", "--gains", "examples/tuned.json"],
            "--objective flow-time: the flow time (the robot's gains and limits) exists only for --system unicycle",
        ),
        (["score", "--V", "examples/tuned.json", "--system", "brockett"], "--system: a V file states its own system"),
    ],
)
def test_bad_system_flags_are_one_line_exit_2(capsys, monkeypatch, tmp_path, argv, message):
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1]
    argv = [str(root / a) if a.startswith("examples/") else a for a in argv]
    monkeypatch.chdir(tmp_path)  # optimize-V's default --out V.json
    code, _, err = run(capsys, *argv)
    assert code == 2 and message in err and err.count("\n") == 1, err

"""optimize-V: every family decreases J under its constraint, files round-trip, and the
constraint is shown to be needed."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_process import interactive_cli

from lyapopt import vfile
from lyapopt.candidates import get_family
from lyapopt.domain import Box
from lyapopt.optimize import SearchOptions, optimize_V
from lyapopt.optimize.parameterisation import embed_quadratic
from lyapopt.optimize.regularity import check_points
from lyapopt.optimize.search import PENALTY_MARGIN
from lyapopt.problem import Problem
from lyapopt.quadrature import GaussLegendre
from lyapopt_cli import main

PROBLEM = Problem(rule=GaussLegendre(32))
KAPPA = 16.0


def independent_kappa(family, params):
    """kappa(V) measured afresh: eigenvalues for quadratics, else 40^3 random points plus the
    Hessian at the origin (not the check set the search used)."""
    prm = {k: jnp.asarray(v) for k, v in params.items()}
    if family.matrix is not None:
        eig = np.linalg.eigvalsh(np.asarray(family.matrix(prm)))
        return eig[-1] / eig[0]
    x = jax.random.uniform(jax.random.PRNGKey(7), (64000, 3), minval=-1.0, maxval=1.0)
    ratio = np.asarray(jax.vmap(lambda xi: family.V(prm, xi))(x) / jnp.sum(x * x, 1))
    hess = np.asarray(jax.hessian(family.V, argnums=1)(prm, jnp.zeros(3))) / 2
    eig = np.linalg.eigvalsh(hess)
    return max(ratio.max(), eig[-1]) / min(ratio.min(), eig[0])


def roundtrip(tmp_path, family, result):
    doc = vfile.build_document(
        family,
        result.params,
        PROBLEM,
        result.J,
        result.J_err,
        {"kappa_max": KAPPA, "kappa": result.kappa, "satisfied": result.satisfied},
        {"lyapopt_version": "test", "date": "2026-12-13", "seed": 0, "command": "test"},
    )
    path = tmp_path / f"{family.name}.json"
    vfile.write(str(path), doc)
    loaded = vfile.load(str(path))
    est = loaded.problem.score(loaded.family, {k: v[None] for k, v in loaded.params.items()}, progress=False)
    assert abs(float(est.value[0]) - result.J) <= 1e-12
    assert loaded.family is family
    return loaded


@pytest.fixture(scope="module")
def quadratic_result():
    return optimize_V(get_family("quadratic"), PROBLEM, SearchOptions(steps=300, starts=8), progress=False)


@pytest.fixture(scope="module")
def warm_start_matrix():
    """The best quadratic under the penalty's target bound, as the CLI warm-starts sos and sosnet."""
    opts = SearchOptions(kappa_max=PENALTY_MARGIN * KAPPA, steps=300, starts=8)
    r = optimize_V(get_family("quadratic"), PROBLEM, opts, progress=False)
    return np.asarray(r.family.matrix({k: jnp.asarray(v) for k, v in r.params.items()}))


def test_full_quadratic_meets_the_target_and_beats_V4(quadratic_result, tmp_path):
    r = quadratic_result
    assert r.J <= 0.031
    assert r.J < 0.0962 - 0.05  # V_4, the published candidate with the same eigenvalue ratio
    assert independent_kappa(r.family, r.params) <= KAPPA * (1 + 1e-9)
    assert (
        abs(
            np.linalg.eigvalsh(np.asarray(r.family.matrix({k: jnp.asarray(v) for k, v in r.params.items()})))[
                -1
            ]
            - 1
        )
        < 1e-9
    )
    assert r.J < r.initial_J - 0.2
    roundtrip(tmp_path, r.family, r)


@pytest.mark.parametrize("name", ["diag", "valpha"])
def test_simple_families_decrease_J_within_the_constraint(name, tmp_path):
    family = get_family(name)
    r = optimize_V(family, PROBLEM, SearchOptions(steps=200, starts=8), progress=False)
    assert r.J < r.initial_J - 0.01 or name == "valpha" and r.J < 0.0963
    assert independent_kappa(family, r.params) <= KAPPA * (1 + 1e-9)
    roundtrip(tmp_path, family, r)


def test_sos_improves_on_its_quadratic_warm_start_and_on_every_quadratic(
    quadratic_result, warm_start_matrix, tmp_path
):
    family = get_family("sos", degree=2)
    init = embed_quadratic(family, warm_start_matrix)
    warm_J = float(
        PROBLEM.score(family, {k: np.asarray(v)[None] for k, v in init.items()}, progress=False).value[0]
    )
    opts = SearchOptions(steps=150, starts=4, learning_rate=0.01, spread=0.1)
    r = optimize_V(family, PROBLEM, opts, progress=False, init=init)
    assert r.J < warm_J - 0.01
    assert r.J < quadratic_result.J - 0.01  # degree 4 beats every quadratic under the same bound
    assert r.satisfied
    assert independent_kappa(family, r.params) <= KAPPA * 1.02  # the dense check passed; fresh points agree
    assert abs(r.upper - 1.0) < 1e-9  # normalised
    roundtrip(tmp_path, family, r)


def test_sosnet_search_decreases_J_from_a_random_network(tmp_path):
    family = get_family("sosnet", width=8, depth=1)
    opts = SearchOptions(steps=200, starts=2, learning_rate=0.01, spread=0.1)
    r = optimize_V(family, PROBLEM, opts, progress=False)
    assert r.J < r.initial_J - 0.05
    assert r.satisfied
    assert independent_kappa(family, r.params) <= KAPPA * 1.02
    assert abs(r.upper - 1.0) < 1e-9
    roundtrip(tmp_path, family, r)


def test_the_kept_iterate_is_never_worse_than_the_warm_start(warm_start_matrix):
    family = get_family("sosnet", width=8, depth=1)
    init = embed_quadratic(family, warm_start_matrix)
    warm_J = float(
        PROBLEM.score(family, {k: np.asarray(v)[None] for k, v in init.items()}, progress=False).value[0]
    )
    opts = SearchOptions(steps=30, starts=2, learning_rate=0.01, spread=0.1)
    r = optimize_V(family, PROBLEM, opts, progress=False, init=init)
    assert r.J <= warm_J + 1e-6  # training and reporting rules differ slightly


@pytest.mark.parametrize("steps", [3, 13])
def test_the_search_runs_the_steps_asked_for(steps):
    r = optimize_V(get_family("diag"), PROBLEM, SearchOptions(steps=steps, starts=2, patience=10**6), progress=False)
    assert r.steps_run == steps
    assert sorted({row["step"] for row in r.history}) == list(range(steps))


def test_without_the_constraint_the_quadratic_search_degenerates():
    opts = SearchOptions(kappa_max=None, steps=400, starts=4, learning_rate=0.2, patience=10**6)
    r = optimize_V(get_family("quadratic"), PROBLEM, opts, progress=False)
    kappa_at = {row["step"]: row["kappa"] for row in r.history if row["start"] == r.best_start}
    assert r.kappa > 1000  # far beyond any sensible bound ...
    assert kappa_at[399] > kappa_at[199] > kappa_at[50]  # ... and still growing
    assert r.J < 1e-3


def test_embedding_reproduces_the_quadratic():
    P = np.array([[1.0, 0.2, 0.0], [0.2, 0.5, 0.1], [0.0, 0.1, 0.3]])
    x = np.random.default_rng(0).uniform(-1, 1, (50, 3))
    for family in (get_family("sos", degree=2), get_family("sosnet", width=8, depth=2)):
        prm = {k: jnp.asarray(v) for k, v in embed_quadratic(family, P).items()}
        v = np.asarray(jax.vmap(lambda xi, f=family, p=prm: f.V(p, xi))(jnp.asarray(x)))
        quad = np.einsum("ni,ij,nj->n", x, P, x)
        np.testing.assert_allclose(v, quad, rtol=0.03, atol=1e-3)


def test_check_points_cover_faces_and_corners_but_not_the_origin():
    pts = check_points(Box.cube(), 5)
    assert not np.any(np.all(pts == 0, axis=1))
    assert np.any(np.all(pts == 1.0, axis=1)) and np.any(np.all(pts == -1.0, axis=1))


def test_cli_optimize_writes_a_valid_file_and_compares_with_published(tmp_path, capsys):
    out = tmp_path / "V.json"
    plot = tmp_path / "h.png"
    code = main(["optimize-V", "--steps", "200", "--restarts", "4", "--out", str(out), "--plot", str(plot)])
    text = capsys.readouterr().out
    assert code == 0
    assert "V_4 (published)" in text and "quadratic (this search)" in text
    doc = json.loads(out.read_text())
    for key in (
        "schema",
        "family",
        "params",
        "matrix",
        "system",
        "domain",
        "U",
        "q",
        "constraint",
        "J",
        "J_err",
        "provenance",
    ):
        assert key in doc
    assert doc["constraint"]["kappa_max"] == 16 and doc["constraint"]["kappa"] <= 16
    assert doc["provenance"]["seed"] == 0 and doc["provenance"]["lyapopt_version"]
    assert plot.stat().st_size > 10_000
    assert (tmp_path / "V.history.csv").read_text().startswith("step,start,loss,J_train,kappa")
    code = main(["score", "--V", str(out), "--format", "json"])
    row = json.loads(capsys.readouterr().out)[0]
    assert code == 0 and abs(row["J"] - doc["J"]) <= 1e-12


@pytest.mark.parametrize(
    "argv,message",
    [
        (["optimize-V", "--kappa-max", "1"], "--kappa-max: must be > 1"),
        (["optimize-V", "--kappa-max", "inf"], "--kappa-max: 'inf' must be finite"),
        (["optimize-V", "--steps", "0"], "--steps must be an integer >= 1"),
        (["optimize-V", "--family", "cubic"], "invalid choice: 'cubic'"),
        (["optimize-V", "--family", "sos", "--degree", "9"], "degree must be an integer in 1..4"),
        (["optimize-V", "--train-rule", "mc:1024"], "must be a tensor rule"),
        (["optimize-V", "--out", "/nonexistent/V.json"], "does not exist"),
    ],
)
def test_optimize_bad_input_exit_2(argv, message, capsys):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1, err


def test_parameterisation_is_a_property_of_the_family_not_of_its_name():
    """A user family called "diag" is searched as what it is (log coordinates under a penalty),
    and the diagonal quadratic under another name keeps its eigenvalue box by construction."""
    import dataclasses

    from lyapopt.candidates import DIAG
    from lyapopt.candidates._family import ParamSpec, callable_family
    from lyapopt.optimize.parameterisation import parameterise

    impostor = callable_family(
        "diag", lambda p, x: p["a"] * (x @ x), (ParamSpec("a", positive=True),)
    )
    assert not parameterise(impostor, 16.0).by_construction
    renamed = dataclasses.replace(DIAG, name="my-diag")
    param = parameterise(renamed, 16.0)
    assert param.by_construction
    prm = param.to_params({"u": jnp.array([0.0, -10.0, -1.0])})
    lam = np.array([float(prm[k]) for k in ("c1", "c2", "c3")])
    assert lam.max() == pytest.approx(1.0) and lam.max() / lam.min() == pytest.approx(16.0, rel=1e-8)


def _stopped_run(tmp_path, argv: list[str], ready: str, sig: int):
    """optimize-V in its own process, ``sig`` sent once ``ready`` is on its stderr; its exit
    status and stderr."""
    import subprocess
    import time

    err_path = tmp_path / "stderr.txt"
    with open(err_path, "w") as err:
        cmd = interactive_cli("optimize-V", *argv)  # Ctrl-C reaches it however the suite started
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
        try:
            deadline = time.monotonic() + 180
            while time.monotonic() < deadline and proc.poll() is None and ready not in err_path.read_text():
                time.sleep(0.1)
            assert proc.poll() is None, err_path.read_text()[-2000:]
            proc.send_signal(sig)
            proc.wait(timeout=120)
        finally:
            proc.kill()
    return proc.returncode, err_path.read_text()


def test_a_stopped_search_writes_its_best_so_far(tmp_path):
    """SIGTERM once the sos search has run its first steps (its first progress line; the 600 steps
    take about 25 s): optimize-V writes the best iterate so far as a valid V file with its history
    and exits 128 + 15; the file's J is the reporting rule's J of that V."""
    import csv
    import signal

    sig = "SIGTERM"
    out = tmp_path / "V.json"
    argv = ["--family", "sos", "--out", str(out)]
    code, err = _stopped_run(tmp_path, argv, "optimize-V sos: step", getattr(signal, sig))
    assert code == 128 + getattr(signal, sig), err[-2000:]
    name = "Ctrl-C" if sig == "SIGINT" else sig
    assert f"interrupted ({name}) after " in err and "best so far" in err
    vf = vfile.load(str(out))
    search = vf.raw["search"]
    rows = list(csv.DictReader(open(tmp_path / "V.history.csv")))
    assert search["interrupted"] is True and 0 < search["steps_run"] < 1_000_000
    assert len(rows) == search["steps_run"] * search["starts"]
    problem = Problem(rule=GaussLegendre(64))
    J = float(problem.score(vf.family, {k: np.asarray(v)[None] for k, v in vf.params.items()}, progress=False).value[0])
    assert vf.raw["J"] == pytest.approx(J, rel=1e-9) and vf.raw["constraint"]["satisfied"]


def test_stopped_before_the_main_search_keeps_the_finished_warm_start(tmp_path):
    """sos starts from a quadratic search; Ctrl-C while the sos search compiles keeps that warm
    start (a valid quadratic V file beside OUT) and says so; OUT itself is not written."""
    import signal

    out = tmp_path / "V.json"
    argv = ["--family", "sos", "--out", str(out)]
    code, err = _stopped_run(tmp_path, argv, "warm start: quadratic J =", signal.SIGINT)
    assert code == 128 + signal.SIGINT, err[-2000:]
    assert "interrupted (Ctrl-C) before the sos search had a result" in err and "finished" in err
    warm = vfile.load(str(tmp_path / "V.warm-start.json"))
    assert warm.family.name == "quadratic" and warm.raw["search"]["interrupted"] is False
    assert not out.exists()


def test_a_users_callable_family_without_an_example_is_searched_from_ones():
    """optimize_V on a callable_family that has no example (a user's own V): scalar parameters
    start at 1 (start 0 is then |x|^2, whose J_X on the unit cube is 1/3 with U = R^2), the search
    lowers J; an array parameter without an example is refused by name."""
    import jax.numpy as jnp

    from lyapopt.candidates import ParamSpec, callable_family
    from lyapopt.errors import InputError
    from lyapopt.optimize import SearchOptions, optimize_V
    from lyapopt.problem import Problem

    fam = callable_family(
        "mine (test)", lambda p, x: p["a"] * x[0] ** 2 + x[1] ** 2 + p["b"] * x[2] ** 2,
        (ParamSpec("a", positive=True), ParamSpec("b", positive=True)),
    )  # fmt: skip
    r = optimize_V(fam, Problem(), SearchOptions(steps=5, starts=2))
    first = [h for h in r.history if h["step"] == 0 and h["start"] == 0][0]
    assert first["J_train"] == pytest.approx(1 / 3, rel=1e-9) and r.J < first["J_train"]
    arrays = callable_family("arr (test)", lambda p, x: jnp.sum(p["w"] * x**2), (ParamSpec("w", shape=(3,)),))
    with pytest.raises(InputError, match="no example value of parameter 'w'.*init="):
        optimize_V(arrays, Problem(), SearchOptions(steps=5, starts=1))


def test_the_search_chunk_compiles_once_for_every_chunk_of_the_same_length():
    """The carry a chunk returns has the types it was given (best_J not a weak type), so the
    second and later chunks of optimize_V reuse the first's compile (they compiled anew before)."""
    import numpy as np

    from lyapopt.candidates import get_family
    from lyapopt.optimize import SearchOptions
    from lyapopt.optimize import search as S
    from lyapopt.optimize.parameterisation import parameterise
    from lyapopt.problem import Problem

    opts = SearchOptions(steps=20, starts=2)
    param = parameterise(get_family("diag"), opts.kappa_max)
    chunk, carry = S._compiled(param, Problem(), opts, None, float(np.log(opts.kappa_max)))
    checks = S._CheckSets(Problem().domain, opts.check_per_axis, opts.check_random, opts.seed)
    for _ in range(2):
        carry, _ = chunk(carry, checks.draw(S.CHUNK))
    assert chunk._cache_size() == 1

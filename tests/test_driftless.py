"""controllers/driftless.py (docs/math.md section 7): the law is the unicycle's law of
controllers.laws for the unicycle; its one-period mean motion on the Brockett integrators is the
second-order average F(x) a_bar exactly (nilpotent systems), a_bar_k = (k1 k2 / 2) a_k = 2 a_k;
RK4 against the exact arc and a fine step; convergence from the sphere of starts on brockett,
brockett3 and a 6-state system built by make_system (brackets by autodiff); ``lyapopt evaluate
--system`` prints and writes the Python API's numbers, and refuses what does not apply."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from controllers import driftless as d
from controllers import laws
from lyapopt.oscillation import GradientGains
from lyapopt.systems import SYSTEMS, UNICYCLE, make_system
from lyapopt_cli import main

BROCKETT = SYSTEMS["brockett"]
BROCKETT3 = SYSTEMS["brockett3"]
# brockett3's fields through the general path: F(x) by jax.jacfwd, not its closed form
GENERAL6 = make_system("general6", BROCKETT3.fields, 6, brackets=((0, 1), (0, 2), (1, 2)))
GAINS = GradientGains(1.0, 2.0, 2.0, 2 * np.pi / 0.1)  # the command line's defaults
open_loop = jax.jit(d.open_loop, static_argnums=(0, 3, 4, 5))


@pytest.mark.parametrize("system", [UNICYCLE, make_system("unicycle-autodiff", UNICYCLE.fields, 3)])
@pytest.mark.parametrize("softening", [0.0, 0.01])
def test_the_unicycle_law_is_controllers_laws(system, softening):
    """One bracket, K = 1: u equals laws.oscillating_input(bracket_coefficients(...)) to 1e-12 on
    random states, gradients and times, with the closed-form F and with F by autodiff (measured:
    5.3e-15)."""
    rng = np.random.default_rng(3)
    gains = GradientGains(0.7, 0.5, 8.0, 2 * np.pi / 0.4, softening)
    worst = 0.0
    for _ in range(40):
        x, grad_v = jnp.asarray(rng.normal(size=3) * 2), jnp.asarray(rng.normal(size=3))
        t = float(rng.uniform(0, 10))
        u = d.oscillating_input(system, d.coefficients(system, grad_v, x, gains.gamma), t, gains)
        ref = laws.oscillating_input(laws.bracket_coefficients(grad_v, x, gains.gamma), t, gains)
        worst = max(worst, float(jnp.max(jnp.abs(u - ref))))
    assert worst < 1e-12
    assert d.frequency_multiples(1) == (1,) and d.frequency_multiples(3) == (1, 3, 5)


def _period_mean(system, a, x0, gains, steps: int = 4000) -> jax.Array:
    eps = 2 * np.pi / gains.omega
    return (open_loop(system, a, x0, gains, eps, steps) - x0) / eps


def test_averaged_bracket_motion_on_brockett():
    """a held over one period eps from phase 0. Bracket part alone (a_1 = a_2 = 0): the mean velocity
    is F(x0) a_bar to 1e-10, a_bar_3 = (k1 k2 / 2) a_3 = 2 a_3 (the bracket motion is twice a_3).
    Full a: mean - F a_bar = -k2 sqrt(|a_3| / omega) a_1 [f_1, f_2] to 1e-10 (Brockett is nilpotent:
    the expansion ends at second order), 0.191 at omega = 2 pi / 0.1 with k2 = 2, O(omega^-1/2)."""
    x0 = jnp.array([0.3, -0.5, 0.4])
    a = d.coefficients(BROCKETT, 2 * x0, x0, 1.0)  # V = |x|^2, gamma 1: a = (-0.6, 1.0, -0.4)
    f = BROCKETT.extended_matrix(x0)
    bracket = f[:, 2]  # [f_1, f_2] = (0, 0, 2)
    pure = a.at[:2].set(0.0)
    deviations = []
    for omega in (2 * np.pi / 0.1, 8 * np.pi / 0.1):
        for k1 in (2.0, 0.5):
            gains = GradientGains(1.0, k1, 4.0 / k1, omega)
            mean = _period_mean(BROCKETT, pure, x0, gains)
            assert float(jnp.max(jnp.abs(mean - f @ d.averaged_coefficients(BROCKETT, pure, gains)))) < 1e-10
            assert float(mean[2] / (f @ pure)[2]) == pytest.approx(2.0, abs=1e-9)
            mean = _period_mean(BROCKETT, a, x0, gains)
            predicted = -gains.k2 * np.sqrt(abs(float(a[2])) / omega) * float(a[0]) * bracket
            deviation = mean - f @ d.averaged_coefficients(BROCKETT, a, gains)
            assert float(jnp.max(jnp.abs(deviation - predicted))) < 1e-10
            deviations.append(float(jnp.linalg.norm(deviation)))
    assert deviations[0] == pytest.approx(0.19149, abs=1e-5)
    assert deviations[0] / deviations[2] == pytest.approx(2.0, rel=1e-9)  # omega x 4: halved


def test_three_brackets_at_distinct_frequencies_average_separately():
    """brockett3, the bracket parts of a alone, frequencies 1, 3, 5 x omega: the one-period mean is
    F a_bar to 1e-10 (no cross term between brackets), with F by its closed form and by autodiff."""
    x0 = jnp.array([0.3, -0.5, 0.4, 0.2, -0.1, 0.3])
    for system in (BROCKETT3, GENERAL6):
        a = d.coefficients(system, 2 * x0, x0, 1.0).at[:3].set(0.0)
        mean = _period_mean(system, a, x0, GAINS)
        expected = system.extended_matrix(x0) @ d.averaged_coefficients(system, a, GAINS)
        assert float(jnp.max(jnp.abs(mean - expected))) < 1e-10
        assert float(jnp.max(jnp.abs(expected[3:] - 2 * a[3:]))) < 1e-12  # the brackets are e4, e5, e6


def _arc(x, u, h):
    """The unicycle's exact step under constant u (docs/math.md section 2)."""
    chord = u[0] * h * np.sinc(u[1] * h / (2 * np.pi))
    return np.array([x[0] + chord * np.cos(x[2] + u[1] * h / 2), x[1] + chord * np.sin(x[2] + u[1] * h / 2), x[2] + u[1] * h])


def test_rk4_against_the_exact_arc_and_a_fine_step():
    """The unicycle's held-u step (one controller period 1 ms, |u_2| h up to about 0.2 rad): 4 RK4
    steps are within 1e-10 of the exact arc (measured 5.9e-12). The closed loop (dt_ctrl 5 ms,
    0.3 s) against 64 steps a period: 4 steps within 1e-10 (measured 6.5e-12), the error 16 times
    smaller for each halving of the step (fourth order)."""
    rng = np.random.default_rng(1)
    x, u = rng.normal(size=(100, 3)), rng.normal(size=(100, 2)) * np.array([20.0, 60.0])
    step = jax.jit(jax.vmap(lambda u, x: d.rk4_held(UNICYCLE, u, x, 1e-3 / 4, 4)))
    y = np.asarray(step(jnp.asarray(u), jnp.asarray(x)))
    assert max(float(np.max(np.abs(y[i] - _arc(x[i], u[i], 1e-3)))) for i in range(100)) < 1e-10
    V, params = d.diagonal_potential(np.ones(3))
    starts = d.sphere_starts(3)
    final = {
        s: d.simulate(d.Loop(UNICYCLE, GAINS, "sampling", 5e-3, s, 0.3), V, params, starts).final_state
        for s in (1, 2, 4, 64)
    }
    errors = [float(np.max(np.abs(final[s] - final[64]))) for s in (1, 2, 4)]
    assert errors[2] < 1e-10
    assert 12 < errors[0] / errors[1] < 20 and 12 < errors[1] / errors[2] < 20


@pytest.mark.parametrize(
    "system, worst",
    [(BROCKETT, 1.390), (BROCKETT3, 1.463)],
)
def test_closed_loop_converges_from_the_sphere(system, worst):
    """Sampling mode at the command line's defaults (gamma 1, k1 = k2 = 2, eps 0.1 s, dt_ctrl 1 ms, 4
    RK4 steps), V = |x|^2, the 4n starts of the unit sphere (seed 0), tolerance |x| <= 0.05, horizon 5
    s: every start converges, worst t_conv 1.390 s (brockett, 12 starts) and 1.463 s (brockett3, 24
    starts), and rests below 1e-4 (1.4e-5 on brockett at 5 s)."""
    V, params = d.diagonal_potential(np.ones(system.n))
    starts = d.sphere_starts(system.n)
    loop = d.Loop(system, GAINS, "sampling", 1e-3, 4, 5.0, 0.05)
    r = d.simulate(loop, V, params, starts)
    assert len(starts) == 4 * system.n and np.allclose(np.linalg.norm(starts, axis=1), 1.0)
    assert np.all(np.isfinite(r.t_conv)) and float(np.max(r.t_conv)) == pytest.approx(worst, abs=1e-9)
    assert float(np.max(r.final_norm)) < 1e-4 and float(np.min(r.t_conv)) > 0.5
    if system is BROCKETT3:  # the general path: F by autodiff, the same runs to rounding
        g = d.simulate(d.Loop(GENERAL6, GAINS, "sampling", 1e-3, 4, 5.0, 0.05), V, params, starts)
        assert np.array_equal(g.t_conv, r.t_conv) and np.allclose(g.final_state, r.final_state, atol=1e-12)


def test_t_conv_is_for_good_and_inf_when_outside_at_the_end():
    """A start inside the tolerance: t_conv 0; a horizon too short: inf; a loose tolerance: earlier."""
    V, params = d.diagonal_potential(np.ones(3))
    starts = np.array([[0.01, 0.0, 0.0], [1.0, 0.0, 0.0]])
    r = d.simulate(d.Loop(BROCKETT, GAINS, "sampling", 1e-3, 4, 0.2, 0.05), V, params, starts)
    assert r.t_conv[0] == 0.0 and r.t_conv[1] == np.inf
    tight = d.simulate(d.Loop(BROCKETT, GAINS, "sampling", 1e-3, 4, 5.0, 0.05), V, params, starts[1:])
    loose = d.simulate(d.Loop(BROCKETT, GAINS, "sampling", 1e-3, 4, 5.0, 0.5), V, params, starts[1:])
    assert 0 < loose.t_conv[0] < tight.t_conv[0] < 5.0


def test_bad_loops_are_refused():
    with pytest.raises(Exception, match="must divide eps"):
        d.Loop(BROCKETT, GAINS, "sampling", 3e-3)
    with pytest.raises(Exception, match="k1 \\* k2 must equal 4"):
        d.Loop(BROCKETT, GradientGains(1.0, 2.0, 3.0, 10.0))
    with pytest.raises(Exception, match="columns of F"):
        d.Loop(make_system("short", BROCKETT.fields, 3, brackets=()), GAINS)


def _cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_prints_and_writes_the_python_api_numbers(capsys, tmp_path):
    """evaluate --system brockett3 --V-diag: the JSON's runs are simulate's, start by start, exactly."""
    out = tmp_path / "b3.json"
    argv = ("evaluate", "--system", "brockett3", "--V-diag", "1,1,1,1,1,1", "--T", "3", "--starts", "sphere:14,0.8,5")
    code, text, err = _cli(capsys, *argv, "--out", str(out))
    assert code == 0 and err.startswith("evaluate: brockett3: 14/14 converged")
    assert "brockett3 on the ideal plant" in text and "14/14" in text
    doc = json.loads(out.read_text())
    assert doc["frequency_multiples"] == [1, 3, 5] and doc["gains"]["k2"] == 2.0 and doc["horizon"] == 3.0
    starts = d.sphere_starts(6, 14, 0.8, 5)
    V, params = d.diagonal_potential(np.ones(6))
    r = d.simulate(d.Loop(BROCKETT3, GAINS, "sampling", 1e-3, 4, 3.0, 0.05), V, params, starts)
    assert [row["x0"] for row in doc["runs"]] == starts.tolist()
    assert [row["t_conv"] for row in doc["runs"]] == r.t_conv.tolist()
    assert [row["final_norm"] for row in doc["runs"]] == r.final_norm.tolist()
    assert doc["summary"]["worst_t_conv"] == float(np.max(r.t_conv))


def _brockett_vfile(tmp_path) -> str:
    from lyapopt import vfile
    from lyapopt.candidates import DIAG
    from lyapopt.domain import Box
    from lyapopt.problem import Problem

    problem = Problem(system=BROCKETT, domain=Box.cube(1.0, 3))
    params = {"c1": 1.0, "c2": 2.0, "c3": 0.5}
    constraint = {"kappa_max": 16.0, "kappa": 4.0, "satisfied": True}
    doc = vfile.build_document(DIAG, params, problem, 0.1, 0.0, constraint, vfile.provenance(["test"]))
    path = tmp_path / "brockett.json"
    vfile.write(str(path), doc)
    return str(path)


def test_cli_runs_the_v_file_of_a_system(capsys, tmp_path):
    """A V file naming brockett: its V (diag 1, 2, 0.5), the system taken from the file; the numbers
    equal --V-diag 1,2,0.5's (the same quadratic) and the continuous mode runs too."""
    path = _brockett_vfile(tmp_path)
    code, text, _ = _cli(capsys, "evaluate", path, "--T", "4", "--format", "json")
    assert code == 0
    doc = json.loads(text)
    assert doc["system"] == "brockett" and doc["V"] == {"kind": "file", "family": "diag"}
    code, text, _ = _cli(capsys, "evaluate", "--system", "brockett", "--V-diag", "1,2,0.5", "--T", "4", "--format", "json")
    diag = json.loads(text)
    assert [r["t_conv"] for r in doc["runs"]] == [r["t_conv"] for r in diag["runs"]]
    assert np.allclose([r["final_norm"] for r in doc["runs"]], [r["final_norm"] for r in diag["runs"]], rtol=1e-9)
    assert doc["summary"]["converged"] == 12
    code, text, _ = _cli(capsys, "evaluate", path, "--mode", "continuous", "--T", "4", "--format", "json")
    assert code == 0 and json.loads(text)["mode"] == "continuous"


@pytest.mark.parametrize(
    "extra, prefix",
    [
        (("--robot", "burger"), "--robot: applies to the unicycle's robot"),
        (("--max-linear", "0.3"), "--max-linear: applies to the unicycle's robot"),
        (("--plant", "mujoco"), "--plant: applies to the unicycle's robot"),
        (("--field",), "--field: applies to the unicycle's robot"),
        (("--seeds", "2"), "--seeds: applies to the unicycle's robot"),
        (("--plot", "x.png"), "--plot: applies to the unicycle's robot"),
        (("--V-diag", "1,1"), "--V-diag: expected 3 numbers > 0"),
        (("--V-diag", "1,1,-1"), "--V-diag: expected 3 numbers > 0"),
        (("--dt-ctrl", "0.003"), "--dt-ctrl: sampling mode: the controller period"),
        (("--gamma", "0"), "--gamma: must be a finite number > 0"),
        (("--substeps", "x"), "--substeps: expected an integer"),
        (("--starts", "ring32"), "--starts: expected sphere"),
        (("--starts", "sphere:4"), "--starts: the sphere of starts needs 2n = 6"),
    ],
)
def test_cli_refusals_are_one_line_exit_2(capsys, extra, prefix):
    argv = ["evaluate", "--system", "brockett"] + (["--V-diag", "1,1,1"] if "--V-diag" not in extra else [])
    code, out, err = _cli(capsys, *argv, *extra)
    assert code == 2 and out == ""
    assert err.startswith(f"lyapopt: error: {prefix}") and err.count("\n") == 1, err


def test_cli_needs_a_v_and_a_matching_file(capsys, tmp_path):
    code, _, err = _cli(capsys, "evaluate", "--system", "brockett")
    assert code == 2 and err.startswith("lyapopt: error: --V-diag: system brockett needs V")
    code, _, err = _cli(capsys, "evaluate", _brockett_vfile(tmp_path), "--system", "brockett3")
    assert code == 2 and err.startswith("lyapopt: error: FILE: its V is for system brockett (n = 3), not brockett3")
    code, _, err = _cli(capsys, "evaluate", "--system", "nosuch", "--V-diag", "1")
    assert code == 2 and err.startswith("lyapopt: error: --system: unknown system 'nosuch'")


def test_a_users_own_system_registered_runs_j_optimize_v_and_the_closed_loop():
    """A system a user writes (the chained form f_1 = (1, 0, x2), f_2 = (0, 1, 0), whose bracket
    [f_1, f_2] = (0, 0, -1) with F invertible everywhere), registered by name: J_X from the Python
    API equals a brute-force NumPy mean over the same midpoint grid, optimize_V lowers it, and the
    closed loop of docs/math.md section 7 converges from every start of the unit sphere."""
    from lyapopt import Box, admissibility
    from lyapopt.candidates import get_family
    from lyapopt.optimize import SearchOptions, optimize_V
    from lyapopt.problem import Problem
    from lyapopt.quadrature import MidpointGrid
    from lyapopt.systems import get_system, register_system

    chained = make_system(
        "chained (test)",
        (lambda x: jnp.stack([jnp.ones_like(x[0]), jnp.zeros_like(x[0]), x[1]]),
         lambda x: jnp.stack([jnp.zeros_like(x[0]), jnp.ones_like(x[0]), jnp.zeros_like(x[0])])),
        3,
    )  # fmt: skip
    try:
        assert register_system(chained) is get_system("chained (test)")
        est = admissibility(lambda x: jnp.sum(x**2), chained, Box.cube(), rule=MidpointGrid(24))
        g = (np.arange(24) + 0.5) / 24 * 2 - 1
        x1, x2, x3 = np.meshgrid(g, g, g, indexing="ij")
        # J_X's integrand for U = R^2, q = 2 (docs/math.md section 3): (rho / |grad V|)^2, rho the
        # distance of grad V = 2x from the plane of f_1 = (1, 0, x2) and f_2 = (0, 1, 0), whose
        # unit normal is (-x2, 0, 1) / sqrt(1 + x2^2)
        rho = np.abs(-x2 * 2 * x1 + 2 * x3) / np.sqrt(1 + x2**2)
        rho2 = rho**2 / (4 * (x1**2 + x2**2 + x3**2))
        assert float(est.value) == pytest.approx(float(np.mean(rho2)), rel=1e-9)
        result = optimize_V(get_family("diag"), Problem(system=chained), SearchOptions(steps=20, starts=2))
        assert result.J < result.initial_J
        V, params = d.diagonal_potential(np.ones(3))
        r = d.simulate(d.Loop(chained, GAINS, "sampling", 1e-3, 4, 5.0, 0.05), V, params, d.sphere_starts(3))
        assert np.all(np.isfinite(r.t_conv)) and float(np.max(r.final_norm)) < 0.05
    finally:
        SYSTEMS.pop("chained (test)", None)


def test_simulate_system_prints_and_writes_simulate_t_conv(capsys, tmp_path):
    """simulate --system brockett3 from its default start (sphere_starts(6)[0] = e_1) and from two
    starts given: the printed and the JSON t_conv, final |x| and largest |u_i| are
    controllers.driftless.simulate's for the same starts and loop, exactly; --out refuses an
    existing file without --force."""
    out = tmp_path / "b3.json"
    base = ("simulate", "--system", "brockett3", "--V-diag", "1,1,1,1,1,1", "--T", "3")
    code, text, _ = _cli(capsys, *base, "--out", str(out))
    assert code == 0 and "brockett3 on the ideal plant" in text
    V, params = d.diagonal_potential(np.ones(6))
    r = d.simulate(d.Loop(BROCKETT3, GAINS, "sampling", 1e-3, 4, 3.0, 0.05), V, params, d.sphere_starts(6)[:1])
    doc = json.loads(out.read_text())
    assert doc["system"] == "brockett3" and doc["runs"][0]["x0"] == [1.0, 0, 0, 0, 0, 0]
    assert doc["runs"][0]["t_conv"] == float(r.t_conv[0]) and doc["runs"][0]["final_norm"] == float(r.final_norm[0])
    assert doc["runs"][0]["max_input"] == r.max_input[0].tolist()
    row = text.splitlines()[-1].split()
    assert float(row[2]) == float(r.t_conv[0]) and row[3] == f"{r.final_norm[0]:.4g}"
    code, _, err = _cli(capsys, *base, "--out", str(out))
    assert code == 2 and "--out:" in err and "--force" in err
    starts = np.array([[0, 0, 0, 1, 0, 0], [0.3, -0.2, 0.1, 0.5, -0.4, 0.2]])
    x0 = ";".join(",".join(f"{v:g}" for v in s) for s in starts)
    code, text, _ = _cli(capsys, *base, "--x0", x0, "--mode", "continuous", "--k1", "1", "--format", "json")
    loop = d.Loop(BROCKETT3, GradientGains(1.0, 1.0, 4.0, GAINS.omega), "continuous", 1e-3, 4, 3.0, 0.05)
    r = d.simulate(loop, V, params, starts)
    doc = json.loads(text)
    assert code == 0 and doc["mode"] == "continuous" and doc["gains"]["k2"] == 4.0
    t_conv = [np.inf if row["t_conv"] is None else row["t_conv"] for row in doc["runs"]]
    assert t_conv == r.t_conv.tolist() and [row["x0"] for row in doc["runs"]] == starts.tolist()


def test_simulate_system_plot_writes_a_png_of_simulates_path(capsys, tmp_path):
    """--plot writes the PNG; its logged path (every update's x and u) ends where simulate's does and
    reaches simulate's largest |u_i|, exactly, and its t_conv recomputed from the log is simulate's."""
    from lyapopt_cli._simulate_system import logged_paths

    plot = tmp_path / "b.png"
    code, _, err = _cli(capsys, "simulate", "--system", "brockett", "--V-diag", "1,2,0.5", "--x0", "0.2,-0.5,0.6",
                        "--T", "2", "--plot", str(plot))  # fmt: skip
    assert code == 0 and f"wrote {plot}" in err
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and plot.stat().st_size > 20_000
    V, params = d.diagonal_potential(np.array([1.0, 2.0, 0.5]))
    loop = d.Loop(BROCKETT, GAINS, "sampling", 1e-3, 4, 2.0, 0.05)
    starts = np.array([[0.2, -0.5, 0.6]])
    r = d.simulate(loop, V, params, starts)
    t, xs, us = logged_paths(loop, V, params, starts)
    assert t.shape == (loop.updates + 1,) and xs.shape == (1, loop.updates + 1, 3) and us.shape == (1, loop.updates, 2)
    assert np.array_equal(xs[:, -1], r.final_state) and np.array_equal(np.abs(us).max(axis=1), r.max_input)
    outside = np.nonzero(np.linalg.norm(xs[0, :-1], axis=1) > loop.tol)[0]
    assert np.isfinite(r.t_conv[0]) and (outside[-1] + 1.0) * loop.dt_ctrl == r.t_conv[0]


@pytest.mark.parametrize(
    "extra, prefix",
    [
        (("--robot", "burger"), "--robot: applies to the unicycle"),
        (("--max-linear", "0.3"), "--max-linear: applies to the unicycle"),
        (("--plant", "mujoco"), "--plant mujoco: applies to the unicycle"),
        (("--preset", "P2"), "--preset: applies to the unicycle"),
        (("--controller", "astolfi"), "--controller astolfi: applies to the unicycle"),
        (("--saturation", "clip"), "--saturation: applies to the unicycle"),
        (("--estimator-gain", "1"), "--estimator-gain: applies to the unicycle"),
        (("--heading-margin", "0.5"), "--heading-margin: applies to the unicycle"),
        (("--csv", "x.csv"), "--csv: applies to the unicycle"),
        (("--mode", "both"), "--mode both: applies to the unicycle"),
        (("--x0", "1,0"), "--x0: expected 3 numbers"),
        (("--dt-ctrl", "0.003"), "--dt-ctrl: sampling mode: the controller period"),
        (("--V", "nosuch.json"), "--V: "),
        (("--V", "x.json", "--V-diag", "1,1,1"), "--V-diag: --V gives V already"),
    ],
)
def test_simulate_system_refusals_are_one_line_exit_2(capsys, extra, prefix):
    v = ("--V-diag", "1,1,1") if "--V" not in extra else ()
    code, out, err = _cli(capsys, "simulate", "--system", "brockett", *v, *extra)
    assert code == 2 and out == ""
    assert err.startswith(f"lyapopt: error: {prefix}") and err.count("\n") == 1, err


def test_simulate_unicycle_refuses_the_options_of_another_system(capsys, tmp_path):
    """Without --system (or --system unicycle) simulate is the unicycle's; another system's options
    are refused by name, and a V file of another system under --system is refused as --V's."""
    for argv in (("--V-diag", "1,1,1"), ("--system", "unicycle", "--gamma", "2")):
        code, _, err = _cli(capsys, "simulate", *argv)
        assert code == 2 and err.startswith(f"lyapopt: error: {argv[-2]}: applies to another system"), err
    code, _, err = _cli(capsys, "simulate", "--system", "brockett3", "--V", _brockett_vfile(tmp_path))
    assert code == 2 and err.startswith("lyapopt: error: --V: its V is for system brockett (n = 3), not brockett3")

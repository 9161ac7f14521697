"""J_X[V]: the published table, invariances, bounds, error estimates, critical points, dtypes."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapopt import (
    Box,
    BoxInputs,
    DiffDrive,
    GaussLegendre,
    MidpointGrid,
    MonteCarlo,
    Sobol,
    Unbounded,
    admissibility,
    admissibility_batch,
)
from lyapopt.candidates import DIAG
from lyapopt.functional import tensor_mean
from lyapopt.reference import PUBLISHED_TABLE
from lyapopt.systems import BROCKETT, KINEMATIC_CAR, UNICYCLE

CUBE = Box.cube()
TABLE_PARAMS = {k: np.array([getattr(r, k) for r in PUBLISHED_TABLE]) for k in ("c1", "c2", "c3")}
CONVERGED = np.array([r.converged for r in PUBLISHED_TABLE])


def table(rule, **kw):
    return admissibility_batch(DIAG.V, TABLE_PARAMS, UNICYCLE, CUBE, rule=rule, **kw)


def test_published_table_to_four_decimals_with_small_error_estimates():
    est = table(GaussLegendre(128))
    np.testing.assert_array_equal(np.round(est.value, 4), [r.published for r in PUBLISHED_TABLE])
    np.testing.assert_allclose(est.value, CONVERGED, atol=2e-10)
    assert np.all(est.error < 1e-5)


def test_V1_is_exactly_one_third():
    est = admissibility(lambda x: x @ x, UNICYCLE, CUBE, rule=GaussLegendre(32))
    assert abs(float(est.value) - 1.0 / 3.0) < 1e-14


@pytest.mark.parametrize(
    "rule", [GaussLegendre(8), GaussLegendre(16), GaussLegendre(32), MidpointGrid(24), MidpointGrid(60)]
)
def test_tensor_error_estimate_bounds_the_true_error(rule):
    est = table(rule)
    true_error = np.abs(est.value - CONVERGED)
    assert np.all(true_error <= est.error + 1e-10), (true_error, est.error)


@pytest.mark.parametrize("rule", [MonteCarlo(2**15, seed=3), Sobol(2**14, seed=3)])
def test_random_rule_standard_error_is_honest(rule):
    est = table(rule)
    z = np.abs(est.value - CONVERGED) / est.error
    assert np.all(z < 4.5), z
    assert np.all(est.error > 0)


def test_sobol_beats_monte_carlo_at_equal_points():
    mc = table(MonteCarlo(2**14, seed=1))
    qmc = table(Sobol(2**14, seed=1))
    assert np.median(qmc.error) < 0.5 * np.median(mc.error)


def test_gauss_converges_fast_with_the_split_and_slowly_without():
    split = table(GaussLegendre(32)).value
    whole = table(GaussLegendre(32, split=False)).value
    assert np.max(np.abs(split - CONVERGED)) < 1e-7  # measured 5.8e-8
    assert np.max(np.abs(whole - CONVERGED)) > 1e-5  # measured 1.2e-4


@pytest.mark.parametrize("rule", [MidpointGrid(21), GaussLegendre(21, split=False)])
def test_no_nan_when_the_grid_hits_the_origin(rule):
    """The origin (grad V = 0) is a node: it is left out of the mean, so J is right, not NaN
    (admissibility raises FloatingPointError on a non-finite J, so there is nothing else to check)."""
    nodes = rule.primary(CUBE).nodes
    assert all(np.any(np.abs(n) < 1e-15) for n in nodes)  # the origin is a node
    est = table(rule)
    assert np.all(np.abs(est.value - CONVERGED) <= est.error + 1e-10)


def test_gradient_of_J_is_finite_when_a_node_is_a_critical_point():
    nodes = MidpointGrid(5).primary(CUBE)
    grad = jax.grad(lambda prm: tensor_mean(DIAG.V, prm, UNICYCLE, Unbounded(), 2.0, nodes))(
        {"c1": 2.0, "c2": 1.0, "c3": 1.0}
    )
    assert all(np.isfinite(float(v)) for v in grad.values())


positive = st.floats(0.05, 20.0)


@given(positive, positive, positive, st.floats(0.01, 100.0))
def test_J_is_in_unit_interval_and_scale_invariant(c1, c2, c3, scale):
    params = {
        "c1": np.array([c1, scale * c1]),
        "c2": np.array([c2, scale * c2]),
        "c3": np.array([c3, scale * c3]),
    }
    est = admissibility_batch(DIAG.V, params, UNICYCLE, CUBE, rule=GaussLegendre(8))
    assert np.all((0 <= est.value) & (est.value <= 1))
    np.testing.assert_allclose(est.value[0], est.value[1], rtol=1e-12, atol=1e-14)


@settings(max_examples=12, deadline=None)
@given(
    st.lists(st.tuples(positive, positive), min_size=8, max_size=8),
    st.floats(0.1, 2.0),
    st.floats(0.1, 3.0),
)
def test_bounded_U_never_gives_less_than_unbounded(cs, b1, b2):
    """Eight candidates per pair of input sets: 12 pairs, 96 candidates; the bounds are data, so
    the box and the diamond compile once each for all 12 (test below)."""
    c1, c2 = (np.array(c) for c in zip(*cs))
    params = {"c1": c1, "c2": c2, "c3": np.ones(8)}
    free = admissibility_batch(DIAG.V, params, UNICYCLE, CUBE, rule=GaussLegendre(8)).value
    for U in (BoxInputs((b1, b2)), DiffDrive(b1, 0.16)):
        bounded = admissibility_batch(DIAG.V, params, UNICYCLE, CUBE, rule=GaussLegendre(8), inputs=U).value
        assert np.all(bounded >= free - 1e-12)
        assert np.all(bounded <= 1 + 1e-12)


def test_bounded_U_breaks_scale_invariance():
    U = BoxInputs((0.22, 2.84))
    params = {"c1": np.array([1.0, 10.0]), "c2": np.array([1.0, 10.0]), "c3": np.array([1.0, 10.0])}
    est = admissibility_batch(DIAG.V, params, UNICYCLE, CUBE, rule=GaussLegendre(16), inputs=U)
    assert est.value[1] > est.value[0] + 0.05


def test_the_bounds_of_an_input_set_are_data_not_a_compile_each():
    """Four boxes and four diamonds: the programs the first box compiles (the rule and its error
    estimate's) serve the other seven, and each value is still its own set's (a larger box never
    gives more)."""
    from lyapopt.functional import _batch_tensor

    params = {"c1": np.array([1.0, 2.0]), "c2": np.array([1.0, 0.5]), "c3": np.ones(2)}

    def j(inputs):
        return admissibility_batch(DIAG.V, params, UNICYCLE, CUBE, rule=GaussLegendre(6), inputs=inputs).value

    boxes = [j(BoxInputs((0.1, 0.2)))]
    after_first = _batch_tensor._cache_size()
    boxes += [j(BoxInputs((b, 2 * b))) for b in (0.2, 0.4, 0.8)]
    for v in (0.1, 0.2, 0.4, 0.8):
        j(DiffDrive(v, 0.16))  # four vertices too: the same programs
    assert _batch_tensor._cache_size() == after_first
    assert np.all(np.diff(np.stack(boxes), axis=0) <= 1e-12)
    assert np.all(np.ptp(np.stack(boxes), axis=0) > 1e-3), "the bound must reach the program as data"


def test_batch_equals_one_at_a_time_and_does_not_recompile():
    from lyapopt.functional import _batch_tensor

    rule = GaussLegendre(16)
    batch = table(rule).value
    before = _batch_tensor._cache_size()
    single = [
        float(
            admissibility_batch(
                DIAG.V, {k: v[i : i + 1] for k, v in TABLE_PARAMS.items()}, UNICYCLE, CUBE, rule=rule
            ).value[0]
        )
        for i in range(len(CONVERGED))
    ]
    np.testing.assert_allclose(batch, single, rtol=0, atol=1e-15)
    after_first = _batch_tensor._cache_size()
    table(rule)
    assert _batch_tensor._cache_size() == after_first
    assert after_first - before <= 2  # one shape for the single-candidate calls, two rules


def test_q_other_than_two_matches_numpy():
    rule = GaussLegendre(16)
    prim = rule.primary(CUBE)
    x1, x2, x3 = np.meshgrid(*prim.nodes, indexing="ij")
    w = np.einsum("i,j,k->ijk", *prim.weights)
    p1, p2, p3 = 4 * x1, 2 * x2, 2 * x3
    ratio = np.abs(p1 * np.sin(x3) - p2 * np.cos(x3)) / np.sqrt(p1**2 + p2**2 + p3**2)
    got = admissibility(lambda x: 2 * x[0] ** 2 + x[1] ** 2 + x[2] ** 2, UNICYCLE, CUBE, rule=rule, q=1.0)
    assert abs(float(got.value) - float(np.sum(w * ratio))) < 1e-13


def test_float32_is_selectable_and_close_to_float64():
    est32 = table(GaussLegendre(32), dtype=jnp.float32)
    assert est32.value.dtype == np.float32
    np.testing.assert_allclose(est32.value, CONVERGED, atol=2e-5)


def numpy_brockett_J(c, rule, domain):
    prim = rule.primary(domain)
    x1, x2, x3 = np.meshgrid(*prim.nodes, indexing="ij")
    w = np.einsum("i,j,k->ijk", *prim.weights)
    p = np.stack([2 * c[0] * x1, 2 * c[1] * x2, 2 * c[2] * x3])
    normal = np.stack([x2, -x1, np.ones_like(x1)])
    rho2 = np.sum(p * normal, 0) ** 2 / np.sum(normal**2, 0)
    return float(np.sum(w * rho2 / np.sum(p**2, 0)))


def test_brockett_end_to_end_through_the_general_path():
    domain = Box((-1.0, -0.5, -2.0), (1.0, 1.5, 1.0))
    rule = GaussLegendre(16)
    c = np.array([[1.0, 1.0, 1.0], [3.0, 0.5, 2.0]])
    est = admissibility_batch(DIAG.V, {f"c{i + 1}": c[:, i] for i in range(3)}, BROCKETT, domain, rule=rule)
    expected = [numpy_brockett_J(ci, rule, domain) for ci in c]
    np.testing.assert_allclose(est.value, expected, rtol=0, atol=1e-13)


def test_kinematic_car_four_states_end_to_end():
    domain = Box((-1.0, -1.0, -1.0, -0.5), (1.0, 1.0, 1.0, 0.5))
    V = lambda x: x[0] ** 2 + 2 * x[1] ** 2 + x[2] ** 2 + 0.5 * x[3] ** 2
    rule = GaussLegendre(8)
    est = admissibility(V, KINEMATIC_CAR, domain, rule=rule)
    prim = rule.primary(domain)
    grids = np.meshgrid(*prim.nodes, indexing="ij")
    w = np.einsum("i,j,k,l->ijkl", *prim.weights)
    x = np.stack(grids, -1).reshape(-1, 4)
    p = x * np.array([2.0, 4.0, 2.0, 1.0])
    f1 = np.stack([np.cos(x[:, 2]), np.sin(x[:, 2]), np.tan(x[:, 3]), 0 * x[:, 0]], -1)
    f2 = np.tile([0.0, 0.0, 0.0, 1.0], (len(x), 1))
    vals = []
    for pi, a, b in zip(p, f1, f2):
        fm = np.stack([a, b], -1)
        r = pi - fm @ np.linalg.lstsq(fm, pi, rcond=None)[0]
        vals.append(r @ r / (pi @ pi))
    assert abs(float(est.value) - float(np.sum(w.ravel() * np.array(vals)))) < 1e-12


def test_nonfinite_V_is_an_error_not_a_nan():
    with pytest.raises(FloatingPointError, match="not finite"):
        admissibility(lambda x: jnp.log(x[0]) * x @ x, UNICYCLE, CUBE, rule=GaussLegendre(8))


def test_bad_q_and_mismatched_domain_are_rejected():
    with pytest.raises(ValueError, match="q must be"):
        admissibility(lambda x: x @ x, UNICYCLE, CUBE, q=0.0)
    with pytest.raises(ValueError, match="axes"):
        admissibility(lambda x: x @ x, UNICYCLE, Box.cube(1.0, 2))


def test_256_cubed_nodes_run_in_bounded_memory():
    code = (
        "import lyapopt\n"
        "lyapopt.configure()\n"
        "from lyapopt.systems import UNICYCLE\n"
        "e = lyapopt.admissibility(lambda x: 2*x[0]**2 + x[1]**2 + x[2]**2, UNICYCLE, lyapopt.Box.cube(),"
        " rule=lyapopt.GaussLegendre(256))\n"
        "assert abs(float(e.value) - 0.3056330046) < 1e-9, float(e.value)\n"
        # the process's own high-water mark: ru_maxrss also counts the parent's at the fork
        # (Linux keeps the larger), which a test process that has run others can make GBs
        "print(next(int(l.split()[1]) for l in open('/proc/self/status') if l.startswith('VmHWM:')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    peak_kib = int(out.stdout.strip().splitlines()[-1])
    assert peak_kib < 1024 * 1024, f"peak RSS {peak_kib / 1024:.0f} MiB"

"""Systems: brackets by autodiff, F(x), and rho in closed form versus the general projection; the
three-input integrator brockett3 against its hand-derived brackets; J on a grid against a
brute-force NumPy mean; the families that follow the dimension n."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from lyapopt.candidates import get_family
from lyapopt.domain import Box
from lyapopt.problem import Problem
from lyapopt.quadrature import MidpointGrid
from lyapopt.systems import BROCKETT, BROCKETT3, KINEMATIC_CAR, SYSTEMS, UNICYCLE, lie_bracket

finite = st.floats(-10, 10, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(lambda t: jnp.array(t))


@given(vec3)
def test_unicycle_bracket_matches_math_md(x):
    f1, f2 = UNICYCLE.fields
    b = lie_bracket(f1, f2)(x)
    np.testing.assert_allclose(b, [np.sin(x[2]), -np.cos(x[2]), 0.0], atol=1e-12)


@given(vec3)
def test_unicycle_closed_form_F_equals_autodiff_F(x):
    auto = jnp.stack([f(x) for f in UNICYCLE.fields] + [b(x) for b in UNICYCLE.bracket_fields()], -1)
    np.testing.assert_allclose(UNICYCLE.extended_matrix(x), auto, atol=1e-12)
    np.testing.assert_allclose(UNICYCLE.extended_matrix_inverse(x) @ auto, np.eye(3), atol=1e-12)


def test_bracket_convention_is_Dg_f_minus_Df_g():
    f = lambda x: jnp.array([x[1], 0.0])
    g = lambda x: jnp.array([0.0, x[0]])
    x = jnp.array([2.0, 3.0])
    # Dg f = (0, x2), Df g = (x1, 0)  ->  [f, g] = (-x1, x2)
    np.testing.assert_allclose(lie_bracket(f, g)(x), [-2.0, 3.0])


@given(vec3, vec3)
def test_lemma_agrees_with_general_projection(x, p):
    closed = UNICYCLE.rho(x, p)
    general = UNICYCLE.rho_projection(x, p)
    np.testing.assert_allclose(closed, general, rtol=1e-9, atol=1e-9)


@given(vec3, vec3)
def test_brockett_rho_is_the_normal_component(x, p):
    normal = np.array([x[1], -x[0], 1.0])  # f1 x f2
    expected = abs(np.dot(p, normal)) / np.linalg.norm(normal)
    np.testing.assert_allclose(BROCKETT.rho(x, p), expected, rtol=1e-9, atol=1e-9)


def test_brockett_bracket_is_the_constant_2e3():
    b = BROCKETT.bracket_fields()[0](jnp.array([0.3, -0.7, 1.1]))
    np.testing.assert_allclose(b, [0.0, 0.0, 2.0], atol=1e-12)


def test_kinematic_car_rho_is_the_normal_component_of_p():
    x = jnp.array([0.1, 0.2, 0.3, 0.4])
    p = jnp.array([1.0, -2.0, 0.5, 0.3])
    F = np.array([[np.cos(0.3), 0.0], [np.sin(0.3), 0.0], [np.tan(0.4), 0.0], [0.0, 1.0]])  # wheelbase 1
    np.testing.assert_allclose(KINEMATIC_CAR.input_matrix(x), F, atol=1e-15)
    u, *_ = np.linalg.lstsq(F, -np.asarray(p), rcond=None)
    assert float(KINEMATIC_CAR.rho(x, p)) == pytest.approx(np.linalg.norm(F @ u + np.asarray(p)), abs=1e-12)
    assert jax.jit(KINEMATIC_CAR.extended_matrix)(x).shape == (4, 3)


# --- the three-input nonholonomic integrator (docs/math.md section 1) and dimension-n families ---

vec6 = st.tuples(*([finite] * 6)).map(lambda t: jnp.array(t))


def brockett3_fields_by_hand(x):
    """f_1, f_2, f_3 as columns, written out from docs/math.md section 1 (NumPy, no JAX)."""
    x1, x2, x3 = x[..., 0], x[..., 1], x[..., 2]
    one, zero = np.ones_like(x1), np.zeros_like(x1)
    f1 = np.stack([one, zero, zero, -x2 / 2, -x3 / 2, zero], -1)
    f2 = np.stack([zero, one, zero, x1 / 2, zero, -x3 / 2], -1)
    f3 = np.stack([zero, zero, one, zero, x1 / 2, x2 / 2], -1)
    return np.stack([f1, f2, f3], -1)


def brockett_fields_by_hand(x):
    x1, x2 = x[..., 0], x[..., 1]
    one, zero = np.ones_like(x1), np.zeros_like(x1)
    return np.stack([np.stack([one, zero, -x2], -1), np.stack([zero, one, x1], -1)], -1)


def test_brockett3_is_registered_with_its_dimensions():
    assert SYSTEMS["brockett3"] is BROCKETT3
    assert (BROCKETT3.n, BROCKETT3.m, BROCKETT3.brackets) == (6, 3, ((0, 1), (0, 2), (1, 2)))
    assert BROCKETT3.state_names == ("x1", "x2", "x3", "x4", "x5", "x6")


@given(vec6)
def test_brockett3_fields_are_the_formulas(x):
    np.testing.assert_allclose(BROCKETT3.input_matrix(x), brockett3_fields_by_hand(np.asarray(x)), atol=1e-15)


@given(vec6)
def test_brockett3_autodiff_brackets_are_the_constants_e4_e5_e6(x):
    """By hand, [f, g] = Dg f - Df g: [f_1, f_2] = e4, [f_1, f_3] = e5, [f_2, f_3] = e6 at every x."""
    brackets = np.stack([np.asarray(b(x)) for b in BROCKETT3.bracket_fields()], -1)
    np.testing.assert_allclose(brackets, np.eye(6)[:, 3:], atol=1e-12)


@given(vec6)
def test_brockett3_closed_form_F_is_the_autodiff_F_with_unit_determinant(x):
    auto = jnp.stack([f(x) for f in BROCKETT3.fields] + [b(x) for b in BROCKETT3.bracket_fields()], -1)
    F = np.asarray(BROCKETT3.extended_matrix(x))
    np.testing.assert_allclose(F, auto, atol=1e-12)
    np.testing.assert_allclose(np.asarray(BROCKETT3.extended_matrix_inverse(x)) @ F, np.eye(6), atol=1e-9)
    assert np.linalg.det(F) == pytest.approx(1.0, abs=1e-9)  # lower block-triangular, identity blocks


@given(vec6, vec6)
def test_brockett3_closed_form_rho_agrees_with_the_projection(x, p):
    closed = float(BROCKETT3.rho(x, p))
    np.testing.assert_allclose(closed, float(BROCKETT3.rho_projection(x, p)), rtol=1e-9, atol=1e-9)
    F = brockett3_fields_by_hand(np.asarray(x))
    u, *_ = np.linalg.lstsq(F, -np.asarray(p), rcond=None)
    np.testing.assert_allclose(closed, np.linalg.norm(F @ u + np.asarray(p)), rtol=1e-9, atol=1e-9)


def test_brockett3_rho_is_zero_in_the_span_and_differentiable_there():
    x = jnp.array([0.3, -0.7, 1.1, 0.2, 0.0, -0.4])
    p = BROCKETT3.input_matrix(x) @ jnp.array([1.0, -2.0, 0.5])
    assert float(BROCKETT3.rho(x, p)) == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.isfinite(np.asarray(jax.grad(BROCKETT3.rho, argnums=1)(x, p))))
    e4 = jnp.eye(6)[3]  # the bracket [f_1, f_2] at x = 0 is normal to the span
    assert float(BROCKETT3.rho(jnp.zeros(6), e4)) == pytest.approx(1.0, rel=1e-12)


def numpy_J(fields, c, N: int, half_width: float = 1.0) -> float:
    """J_X of V = sum c_i x_i^2 on [-h, h]^n, U = R^m, q = 2, on the midpoint grid of N cells per
    axis, by brute force: at every node the least-squares u of F_m u = -grad V by NumPy's lstsq
    (normal equations), the residual's share of |grad V|^2, the plain mean (no node at the origin)."""
    c = np.asarray(c, dtype=float)
    axis = -half_width + 2 * half_width * (np.arange(N) + 0.5) / N
    x = np.stack(np.meshgrid(*[axis] * len(c), indexing="ij"), -1).reshape(-1, len(c))
    p = 2 * c * x
    F = fields(x)  # (points, n, m)
    gram = np.einsum("kni,knj->kij", F, F)
    u = np.linalg.solve(gram, -np.einsum("kni,kn->ki", F, p)[..., None])[..., 0]
    r = np.einsum("kni,ki->kn", F, u) + p
    return float(np.mean(np.sum(r * r, 1) / np.sum(p * p, 1)))


@pytest.mark.parametrize(
    "system,fields,c,N",
    [
        ("brockett", brockett_fields_by_hand, (1.0, 1.0, 1.0), 20),
        ("brockett", brockett_fields_by_hand, (2.0, 0.5, 0.25), 20),
        ("brockett3", brockett3_fields_by_hand, (1.0,) * 6, 6),
        ("brockett3", brockett3_fields_by_hand, (2.0, 1.0, 0.5, 1.0, 0.25, 3.0), 6),
    ],
)
def test_J_on_a_grid_is_the_brute_force_numpy_mean(system, fields, c, N):
    """The library's J (closed-form rho for brockett3, projection for brockett) on the midpoint grid
    is NumPy's brute-force mean over the same nodes, to rounding."""
    sys_ = SYSTEMS[system]
    fam = get_family("diag", n=sys_.n)
    params = {f"c{i + 1}": np.array([v]) for i, v in enumerate(c)}
    est = Problem(system=sys_, domain=Box.cube(1.0, sys_.n), rule=MidpointGrid(N)).score(fam, params, progress=False)
    assert float(est.value[0]) == pytest.approx(numpy_J(fields, c, N), rel=1e-12, abs=1e-14)


def test_diag_and_quadratic_follow_the_dimension():
    """n = 3 is the published family itself; on 6 states diag has c1..c6, the full quadratic l1..l6 and
    15 Cayley parameters with l its eigenvalues, and the V file records the option n."""
    from lyapopt.candidates import DIAG, QUADRATIC

    assert get_family("diag") is DIAG and get_family("diag", n=3) is DIAG
    assert get_family("quadratic", n=3) is QUADRATIC and DIAG.options == {} == QUADRATIC.options
    diag6, quad6 = get_family("diag", n=6), get_family("quadratic", n=6)
    assert diag6.param_names == tuple(f"c{i}" for i in range(1, 7)) and diag6.options == {"n": 6}
    assert len(quad6.param_names) == 6 + 15 and quad6.n == 6 and quad6.options == {"n": 6}
    rng = np.random.default_rng(3)
    params = {k: jnp.asarray(abs(rng.normal()) + 0.1 if k[0] == "l" else rng.normal()) for k in quad6.param_names}
    P = np.asarray(quad6.matrix(params))
    np.testing.assert_allclose(np.linalg.eigvalsh(P), sorted(float(params[f"l{i}"]) for i in range(1, 7)), rtol=1e-9)
    x = rng.normal(size=6)
    assert float(quad6.V(params, jnp.asarray(x))) == pytest.approx(x @ P @ x, rel=1e-12)
    zero = jnp.zeros(6)
    assert np.all(np.isfinite(np.asarray(jax.grad(lambda prm: quad6.V(prm, zero + 0.1))(params)["r1"])))
    assert get_family("sos", n=6).options == {"degree": 2, "n": 6} and get_family("sos").options == {"degree": 2}

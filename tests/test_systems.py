"""Systems: brackets by autodiff, F(x), and rho in closed form versus the general projection."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from lyapopt.systems import BROCKETT, KINEMATIC_CAR, UNICYCLE, lie_bracket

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

"""Contract tests over every registered family, and the full quadratic's parameterisation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from lyapopt.candidates import (
    FAMILIES,
    LATERAL,
    QUADRATIC,
    callable_family,
    get_family,
    register_family,
    rotation,
)

angle = st.floats(-4.0, 4.0)
eig = st.floats(0.01, 100.0)


def example(family):
    return {k: jnp.asarray(v) for k, v in family.example.items()}


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_family_is_positive_definite_and_smooth_at_the_origin(name):
    family = FAMILIES[name]
    params = example(family)
    xs = jax.random.normal(jax.random.PRNGKey(0), (200, family.n))
    v = jax.vmap(lambda x: family.V(params, x))(xs)
    assert np.all(np.asarray(v) > 0)
    zero = jnp.zeros(family.n)
    assert float(family.V(params, zero)) == 0.0
    assert np.all(np.isfinite(np.asarray(jax.grad(family.V, argnums=1)(params, zero))))
    grads = jax.grad(lambda p: family.V(p, xs[0]))(params)
    assert all(np.all(np.isfinite(np.asarray(g))) for g in jax.tree_util.tree_leaves(grads))


@pytest.mark.parametrize("name", [n for n in sorted(FAMILIES) if FAMILIES[n].matrix is not None])
def test_matrix_reproduces_V(name):
    family = FAMILIES[name]
    params = example(family)
    if family is QUADRATIC:
        params = dict(params, l1=jnp.asarray(3.0), r2=jnp.asarray(0.7), r3=jnp.asarray(-0.2))
    P = np.asarray(family.matrix(params))
    np.testing.assert_allclose(P, P.T, atol=1e-14)
    for x in np.random.default_rng(1).normal(size=(20, 3)):
        np.testing.assert_allclose(float(family.V(params, jnp.asarray(x))), x @ P @ x, rtol=1e-12)


@given(st.tuples(angle, angle, angle))
def test_rotation_is_orthogonal_with_unit_determinant(r):
    R = np.asarray(rotation(jnp.array(r)))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(R) - 1.0) < 1e-12


@given(eig, eig, eig, angle, angle, angle)
def test_full_quadratic_eigenvalues_are_its_l_parameters(l1, l2, l3, r1, r2, r3):
    params = dict(l1=l1, l2=l2, l3=l3, r1=r1, r2=r2, r3=r3)
    P = np.asarray(QUADRATIC.matrix({k: jnp.asarray(v) for k, v in params.items()}))
    np.testing.assert_allclose(np.linalg.eigvalsh(P), sorted([l1, l2, l3]), rtol=1e-9)


@given(eig, eig, eig, angle, angle, angle, st.floats(0.001, 100.0), st.tuples(angle, angle, angle))
def test_lateral_adds_c_times_the_squared_offset_across_the_heading(l1, l2, l3, r1, r2, r3, c, x):
    """V = x^T P x + c (x2 cos x3 - x1 sin x3)^2 by hand, between x^T P x and x^T P x + c (x1^2 + x2^2)."""
    quad = {k: jnp.asarray(v) for k, v in dict(l1=l1, l2=l2, l3=l3, r1=r1, r2=r2, r3=r3).items()}
    x = np.asarray(x)
    base = float(QUADRATIC.V(quad, jnp.asarray(x)))
    v = float(LATERAL.V(quad | {"c": jnp.asarray(c)}, jnp.asarray(x)))
    offset = x[1] * np.cos(x[2]) - x[0] * np.sin(x[2])
    assert v == pytest.approx(base + c * offset**2, rel=1e-12, abs=1e-12)
    assert base - 1e-12 <= v <= base + c * (x[0] ** 2 + x[1] ** 2) * (1 + 1e-12) + 1e-12


def test_lateral_gradient_turns_the_unicycle_towards_the_line_through_the_goal():
    """At x = (0, 0.5, 0.3) the line through the goal is the x2 axis: the gradient of c e^2 by hand.
    Its heading component, -2 c e (x1 cos x3 + x2 sin x3), is negative: alone it would turn the
    heading up towards +pi/2 (backwards along that line, nearer than -pi/2); with the example's
    P = I and c = 2 the x3^2 term still wins here (the total dV/dx3 is +0.32)."""
    params = {k: jnp.asarray(v) for k, v in (dict(LATERAL.example) | {"c": 2.0}).items()}
    x = jnp.array([0.0, 0.5, 0.3])
    g = np.asarray(jax.grad(LATERAL.V, argnums=1)(params, x)) - np.asarray(jax.grad(QUADRATIC.V, argnums=1)(params, x))
    e = 0.5 * np.cos(0.3)
    np.testing.assert_allclose(g, 2 * 2.0 * e * np.array([-np.sin(0.3), np.cos(0.3), -0.5 * np.sin(0.3)]), rtol=1e-12)
    assert g[2] < 0


def test_rotation_gradient_is_finite_at_zero():
    g = jax.jacfwd(rotation)(jnp.zeros(3))
    assert np.all(np.isfinite(np.asarray(g)))
    np.testing.assert_allclose(g[:, :, 0], [[0, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)


@pytest.mark.parametrize(
    "family,params,message",
    [
        ("diag", {"c1": 1, "c2": -1, "c3": 1}, "c2 = -1 is not allowed; it must be a finite number > 0"),
        ("diag", {"c1": 1, "c2": 1}, "missing parameter 'c3'"),
        ("diag", {"c1": 1, "c2": 1, "c3": 1, "c4": 1}, "unknown parameter 'c4'"),
        ("valpha", {"alpha": 0.0}, "alpha = 0 is not allowed"),
        ("quadratic", {"l1": 1, "l2": 1, "l3": 1, "r1": float("nan"), "r2": 0, "r3": 0}, "r1 = nan"),
    ],
)
def test_validation_names_the_field(family, params, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        get_family(family).validate(params)


def test_user_callable_family_registers_and_rejects_duplicates():
    fam = callable_family("test-user-quartic", lambda p, x: p["a"] * (x @ x) ** 2 + x @ x)
    register_family(fam)
    assert get_family("test-user-quartic") is fam
    with pytest.raises(ValueError, match="already registered"):
        register_family(fam)
    with pytest.raises(ValueError, match="unknown family 'nope'; known:"):
        get_family("nope")

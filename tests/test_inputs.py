"""Bounded input sets: the exact polygon infimum against brute force."""

import jax.numpy as jnp
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from lyapopt.inputs import BoxInputs, DiffDrive, Unbounded, polygon_residual, residual
from lyapopt.systems import BROCKETT, UNICYCLE

finite = st.floats(-3, 3, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
bound = st.floats(0.05, 3.0)


def brute_force(a, p, vertices, n=401):
    """min over a dense sample of the polygon (its boundary and a fine interior grid)."""
    lo, hi = vertices.min(0), vertices.max(0)
    g1, g2 = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
    u = np.stack([g1.ravel(), g2.ravel()], -1)
    edges = np.roll(vertices, -1, 0) - vertices
    rel = u[:, None, :] - vertices[None]
    inside = np.all(edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0] >= -1e-12, axis=1)
    t = np.linspace(0, 1, 2001)[:, None, None]
    boundary = (vertices[None] + t * edges[None]).reshape(-1, 2)
    cand = np.concatenate([u[inside], boundary])
    h = (hi - lo) / (n - 1)
    resolution = np.linalg.norm(a, 2) * np.hypot(*h)  # brute force is within this of the minimum
    return np.min(np.linalg.norm(cand @ a.T + p, axis=1)), resolution


@given(vec3, vec3, bound, bound)
def test_box_infimum_is_exact(x, p, b1, b2):
    U = BoxInputs((b1, b2))
    a = np.asarray(UNICYCLE.input_matrix(jnp.asarray(x)))
    exact = float(polygon_residual(jnp.asarray(a), jnp.asarray(p), jnp.asarray(U.vertices())))
    brute, resolution = brute_force(a, p, U.vertices())
    assert exact <= brute + 1e-12
    assert brute - exact <= resolution


@given(vec3, vec3, bound)
def test_diamond_infimum_is_exact_on_the_brockett_integrator(x, p, v):
    U = DiffDrive(v, 0.16)
    a = np.asarray(BROCKETT.input_matrix(jnp.asarray(x)))
    exact = float(residual(BROCKETT, U, jnp.asarray(x), jnp.asarray(p)))
    brute, resolution = brute_force(a, p, U.vertices())
    assert exact <= brute + 1e-12
    assert brute - exact <= resolution


@given(vec3, vec3, bound, bound)
def test_bounded_never_below_unbounded_and_never_above_norm_p(x, p, b1, b2):
    x, p = jnp.asarray(x), jnp.asarray(p)
    free = float(residual(UNICYCLE, Unbounded(), x, p))
    for U in (BoxInputs((b1, b2)), DiffDrive(b1, b2)):
        r = float(residual(UNICYCLE, U, x, p))
        assert free - 1e-9 <= r <= float(jnp.linalg.norm(p)) + 1e-9


def test_large_bounds_recover_the_unbounded_infimum():
    x, p = jnp.array([0.2, -0.4, 0.9]), jnp.array([0.3, 0.1, -0.2])
    np.testing.assert_allclose(
        residual(UNICYCLE, BoxInputs((1e3, 1e3)), x, p), residual(UNICYCLE, Unbounded(), x, p), atol=1e-12
    )


def test_invalid_bounds_name_the_field():
    import pytest

    with pytest.raises(ValueError, match="B2 must be a finite number > 0"):
        BoxInputs((1.0, 0.0))
    with pytest.raises(ValueError, match="wheel separation"):
        DiffDrive(0.22, -1.0)

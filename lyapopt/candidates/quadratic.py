"""Quadratic candidate families V(x) = x^T P x with P positive definite by construction."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._family import Family, Params, ParamSpec


def _quadratic_form(p: jax.Array, x: jax.Array) -> jax.Array:
    return x @ (p @ x)


def diagonal_matrix(params: Params) -> jax.Array:
    """P = diag(c1, c2, c3)."""
    return jnp.diag(jnp.stack([params["c1"], params["c2"], params["c3"]]))


def diagonal_V(params: Params, x: jax.Array) -> jax.Array:
    """V = c1 x1^2 + c2 x2^2 + c3 x3^2, c_i > 0 (the published table, docs/math.md section 3)."""
    return params["c1"] * x[0] ** 2 + params["c2"] * x[1] ** 2 + params["c3"] * x[2] ** 2


def valpha_matrix(params: Params) -> jax.Array:
    """P = diag(alpha, 1 / alpha, alpha)."""
    a = params["alpha"]
    return jnp.diag(jnp.stack([a, 1.0 / a, a]))


def valpha_V(params: Params, x: jax.Array) -> jax.Array:
    """V_alpha = alpha (x1^2 + x3^2) + x2^2 / alpha, alpha > 0 (docs/math.md section 3)."""
    a = params["alpha"]
    return a * (x[0] ** 2 + x[2] ** 2) + x[1] ** 2 / a


def rotation(r: jax.Array) -> jax.Array:
    """Rotation matrix exp(skew(r)) of the rotation vector r (Rodrigues' formula), smooth at r = 0."""
    sq = r @ r
    theta = jnp.sqrt(jnp.where(sq > 0, sq, 1.0)) * (sq > 0)
    k = jnp.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    a = jnp.sinc(theta / jnp.pi)  # sin(theta) / theta
    b = 0.5 * jnp.sinc(theta / (2 * jnp.pi)) ** 2  # (1 - cos(theta)) / theta^2
    return jnp.eye(3) + a * k + b * (k @ k)


def full_matrix(params: Params) -> jax.Array:
    """P = R diag(l1, l2, l3) R^T with R = rotation(r1, r2, r3): PD for every l_i > 0.

    The eigenvalue ratio max l / min l is the Hessian's condition number, so a bound kappa on it
    is a box on log l.
    """
    lam = jnp.stack([params["l1"], params["l2"], params["l3"]])
    rot = rotation(jnp.stack([params["r1"], params["r2"], params["r3"]]))
    return (rot * lam) @ rot.T


def full_V(params: Params, x: jax.Array) -> jax.Array:
    """V = x^T P x with P = R diag(l) R^T (see :func:`full_matrix`)."""
    return _quadratic_form(full_matrix(params), x)


def lateral_offset(x: jax.Array) -> jax.Array:
    """x2 cos x3 - x1 sin x3: the goal's offset across the heading (the unicycle's body frame)."""
    return x[1] * jnp.cos(x[2]) - x[0] * jnp.sin(x[2])


def lateral_V(params: Params, x: jax.Array) -> jax.Array:
    """V = x^T P x + c (x2 cos x3 - x1 sin x3)^2, P as in :func:`full_matrix`, c > 0 (docs/math.md
    section 4, "Candidate families"): the squared offset across the heading makes the gradient turn
    the unicycle towards the line through the goal, forwards or backwards, wherever it is far from
    the goal; near the goal it adds about c x2^2, and its dependence on the heading is of third order.
    x^T P x <= V <= x^T P x + c (x1^2 + x2^2), so V is positive definite for every c >= 0."""
    return full_V(params, x) + params["c"] * lateral_offset(x) ** 2


def _scale_keys(*keys: str):
    def scale(params: Params, c) -> Params:
        return {k: (v * c if k in keys else v) for k, v in params.items()}

    return scale


DIAG = Family(
    "diag",
    diagonal_V,
    tuple(ParamSpec(f"c{i}", positive=True, description=f"weight of x{i}^2") for i in (1, 2, 3)),
    description="diagonal quadratic c1 x1^2 + c2 x2^2 + c3 x3^2",
    matrix=diagonal_matrix,
    example={"c1": 1.0, "c2": 1.0, "c3": 1.0},
    scale=_scale_keys("c1", "c2", "c3"),
    eigenvalues=("c1", "c2", "c3"),
)

VALPHA = Family(
    "valpha",
    valpha_V,
    (ParamSpec("alpha", positive=True, description="alpha in V_alpha"),),
    description="V_alpha = alpha (x1^2 + x3^2) + x2^2 / alpha",
    matrix=valpha_matrix,
    example={"alpha": 4.0},
    ratio_root="alpha",  # eigenvalues alpha and 1 / alpha: ratio alpha^2
)

QUADRATIC = Family(
    "quadratic",
    full_V,
    tuple(ParamSpec(f"l{i}", positive=True, description=f"eigenvalue {i}") for i in (1, 2, 3))
    + tuple(ParamSpec(f"r{i}", description=f"rotation vector component {i} (rad)") for i in (1, 2, 3)),
    description="full positive-definite quadratic x^T R diag(l) R^T x",
    matrix=full_matrix,
    example={"l1": 1.0, "l2": 1.0, "l3": 1.0, "r1": 0.0, "r2": 0.0, "r3": 0.0},
    scale=_scale_keys("l1", "l2", "l3"),
    eigenvalues=("l1", "l2", "l3"),
)

LATERAL = Family(
    "lateral",
    lateral_V,
    QUADRATIC.specs
    + (ParamSpec("c", positive=True, description="weight of the squared lateral offset (x2 cos x3 - x1 sin x3)^2"),),
    description="full quadratic plus c times the squared lateral offset, x^T P x + c (x2 cos x3 - x1 sin x3)^2",
    example=dict(QUADRATIC.example) | {"c": 1.0},
    scale=_scale_keys("l1", "l2", "l3", "c"),
)

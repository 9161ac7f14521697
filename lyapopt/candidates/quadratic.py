"""Quadratic candidate families V(x) = x^T P x with P positive definite by construction."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ._family import Family, Params, ParamSpec, check_dimension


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


def cayley(a: jax.Array) -> jax.Array:
    """R = (I - A)^-1 (I + A) for a skew-symmetric A: a rotation (det 1), smooth in A, R(0) = I."""
    eye = jnp.eye(a.shape[0], dtype=a.dtype)
    return jnp.linalg.solve(eye - a, eye + a)


def _skew(params: Params, n: int) -> jax.Array:
    """The skew-symmetric A with A_ij = r_k (i < j, k counting the upper triangle row by row)."""
    rows, cols = np.triu_indices(n, 1)
    r = jnp.stack([params[f"r{k + 1}"] for k in range(len(rows))])
    upper = jnp.zeros((n, n), r.dtype).at[rows, cols].set(r)
    return upper - upper.T


@functools.lru_cache(maxsize=None)
def diag_family(n: int = 3) -> Family:
    """The diagonal quadratic c1 x1^2 + ... + cn xn^2 on n states; n = 3 is :data:`DIAG` itself."""
    n = check_dimension("diag", n, 2)
    if n == 3:
        return DIAG
    keys = tuple(f"c{i + 1}" for i in range(n))

    def matrix(params: Params) -> jax.Array:
        return jnp.diag(jnp.stack([params[k] for k in keys]))

    def V(params: Params, x: jax.Array) -> jax.Array:
        return sum(params[k] * x[i] ** 2 for i, k in enumerate(keys))

    return Family(
        "diag",
        V,
        tuple(ParamSpec(k, positive=True, description=f"weight of x{i + 1}^2") for i, k in enumerate(keys)),
        n,
        f"diagonal quadratic c1 x1^2 + ... + c{n} x{n}^2",
        matrix=matrix,
        example={k: 1.0 for k in keys},
        options={"n": n},
        scale=_scale_keys(*keys),
        eigenvalues=keys,
    )


@functools.lru_cache(maxsize=None)
def quadratic_family(n: int = 3) -> Family:
    """The full positive-definite quadratic x^T R diag(l) R^T x on n states: l1..ln its eigenvalues,
    R the Cayley rotation (I - A)^-1 (I + A) of the skew A of r1..r_(n(n-1)/2); n = 3 is
    :data:`QUADRATIC` itself (R by Rodrigues' formula of the rotation vector)."""
    n = check_dimension("quadratic", n, 2)
    if n == 3:
        return QUADRATIC
    lams = tuple(f"l{i + 1}" for i in range(n))
    rots = tuple(f"r{k + 1}" for k in range(n * (n - 1) // 2))

    def matrix(params: Params) -> jax.Array:
        lam = jnp.stack([params[k] for k in lams])
        rot = cayley(_skew(params, n))
        return (rot * lam) @ rot.T

    def V(params: Params, x: jax.Array) -> jax.Array:
        return _quadratic_form(matrix(params), x)

    return Family(
        "quadratic",
        V,
        tuple(ParamSpec(k, positive=True, description=f"eigenvalue {k[1:]}") for k in lams)
        + tuple(ParamSpec(k, description=f"Cayley parameter {k[1:]} of the rotation") for k in rots),
        n,
        f"full positive-definite quadratic x^T R diag(l) R^T x on {n} states (R a Cayley rotation)",
        matrix=matrix,
        example={k: 1.0 for k in lams} | {k: 0.0 for k in rots},
        options={"n": n},
        scale=_scale_keys(*lams),
        eigenvalues=lams,
    )

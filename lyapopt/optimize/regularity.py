"""The regularity constraint that makes the search well posed (docs/math.md section 4).

For every family the constraint is a bound on the *condition* of V relative to ||x||^2 on X:

    kappa(V) = max_X V(x) / ||x||^2  /  min_X V(x) / ||x||^2  <=  kappa_max,

which, after the normalisation max_X V / ||x||^2 = 1, is mu ||x||^2 <= V(x) <= ||x||^2 on X with
mu = 1 / kappa_max. For a quadratic V = x^T P x whose domain contains a ball around the origin it
is exactly the eigenvalue ratio of P (V / ||x||^2 is the Rayleigh quotient), computed from P; for
the other families it is measured on a check set of points of X.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._config import require_x64
from ..candidates import Family, Params
from ..domain import Box


def check_points(
    domain: Box, per_axis: int, shell: int = 256, radius: float = 1e-3, seed: int = 0
) -> np.ndarray:
    """A check set: a uniform grid with the box's faces and corners (the origin left out), plus
    ``shell`` points at distance ``radius`` from the origin in random directions."""
    axes = [np.linspace(lo, hi, per_axis) for lo, hi in zip(domain.lo, domain.hi)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, domain.n)
    grid = grid[np.linalg.norm(grid, axis=1) > 1e-12]
    dirs = np.random.default_rng(seed).normal(size=(shell, domain.n))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    near = radius * dirs
    lo, hi = np.asarray(domain.lo), np.asarray(domain.hi)
    near = near[np.all((near >= lo) & (near <= hi), axis=1)]
    return np.concatenate([grid, near])


class Condition(NamedTuple):
    """min and max of V(x) / ||x||^2 (over X or a check set) and their ratio kappa."""

    lower: jax.Array
    upper: jax.Array

    @property
    def kappa(self) -> jax.Array:
        return self.upper / self.lower


def condition_on_points(family: Family, params: Params, points: jax.Array) -> Condition:
    """V(x) / ||x||^2 over the given points and, exactly, its limits at the origin (differentiable).

    As x -> 0, V(x) / ||x||^2 tends to the Rayleigh quotient of H / 2, H the Hessian of V at 0,
    so its eigenvalues bound the ratio near the origin, where a finite set of points cannot.
    """
    v = jax.vmap(lambda x: family.V(params, x))(points)
    ratio = v / jnp.sum(points * points, axis=1)
    hess = jax.hessian(family.V, argnums=1)(params, jnp.zeros(points.shape[1], points.dtype))
    eig = jnp.linalg.eigvalsh(0.5 * (hess + hess.T) / 2)
    return Condition(jnp.minimum(jnp.min(ratio), eig[0]), jnp.maximum(jnp.max(ratio), eig[-1]))


def condition(family: Family, params: Params, points: jax.Array) -> Condition:
    """Exact eigenvalue bounds for quadratic families, else the check set's min and max."""
    if family.matrix is not None:
        eig = jnp.linalg.eigvalsh(family.matrix(params))
        return Condition(eig[0], eig[-1])
    return condition_on_points(family, params, points)


# one compile per family and grid instead of op-by-op dispatch (5 s for the V file of tune)
_condition_compiled = jax.jit(condition, static_argnums=0)


def normalise(family: Family, params: Params, cond: Condition) -> Params:
    """Params of V / upper, so that max V / ||x||^2 = 1 (families without ``scale`` unchanged)."""
    if family.scale is None:
        return params
    return family.scale(params, 1.0 / cond.upper)


def constraint_method(family: Family, per_axis: int, n: int) -> str:
    """How :func:`condition` measures kappa on the dense check set, in words (for the V file)."""
    if family.matrix is not None:
        return "eigenvalue ratio of P (exact)"
    return f"V/||x||^2 on a {per_axis}^{n} grid of X, 2048 points at |x| = 1e-3 and the Hessian at 0"


def measured_constraint(
    family: Family, params: Params, domain: Box, kappa_max: float | None = None, per_axis: int = 41
) -> dict:
    """The V file's ``constraint`` object for given parameters, as measured (docs/math.md section 4):
    exact eigenvalues of P for quadratic families, else V/||x||^2 on a ``per_axis`` grid of X,
    2048 points at |x| = 1e-3 and the Hessian at 0. Without ``kappa_max`` the bound is the
    measured kappa itself (no bound was imposed)."""
    require_x64("measured_constraint")
    dense = jnp.asarray(check_points(domain, per_axis, shell=2048))
    cond = _condition_compiled(family, {k: jnp.asarray(v) for k, v in params.items()}, dense)
    kappa = float(cond.kappa)
    method = constraint_method(family, per_axis, domain.n)
    limit = kappa if kappa_max is None else float(kappa_max)
    return {
        "kappa_max": limit,
        "mu": 1.0 / limit,
        "kappa": kappa,
        "lower": float(cond.lower),
        "upper": float(cond.upper),
        "method": method if kappa_max is not None else f"{method}; measured, no bound imposed",
        "satisfied": bool(kappa <= limit * (1 + 1e-9)),
    }

"""Unconstrained search coordinates theta for each family, and the map theta -> params.

Quadratic families satisfy the eigenvalue bound *by construction*: their log-eigenvalues u live in
the box [-log kappa_max, 0] (kept there by projection after every step, and clipped in the map
theta -> params), shifted so that the largest is 0: the normalisation max eigenvalue = 1 that
removes J's scale invariance. A sigmoid map was tried first and abandoned: its vanishing gradient
near the bound kept eigenvalues stuck on it (diag: J 0.0363 instead of 0.0292). Every other family is
searched in log coordinates for its positive parameters and plain ones for the rest, with the
constraint enforced by a penalty (see :mod:`lyapopt.optimize.search`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from ..candidates import Family, Params
from ..errors import InputError

Theta = dict[str, Any]


@dataclass(frozen=True, eq=False)
class Parameterisation:
    """theta <-> params for one family.

    ``by_construction``: the constraint needs no penalty; ``project`` (optional) maps theta back
    onto its feasible box after each optimiser step (projected gradient).
    """

    family: Family
    to_params: Callable[[Theta], Params]
    from_params: Callable[[Params], Theta]
    by_construction: bool
    project: Callable[[Theta], Theta] | None = None


def _box_log_eigs(u: jax.Array, log_kappa: float) -> jax.Array:
    """Log-eigenvalues in [-log kappa, 0], the largest shifted to 0 (max eigenvalue 1)."""
    u = jnp.clip(u, -log_kappa, 0.0)
    return u - jnp.max(u)


def parameterise(family: Family, kappa_max: float | None) -> Parameterisation:
    """The search coordinates for ``family``; ``kappa_max`` None: no constraint (ill-posed)."""
    if kappa_max is not None and family.eigenvalues:
        log_kappa = math.log(kappa_max) * (1 - 1e-10)  # the bound holds despite eigvalsh rounding
        keys = family.eigenvalues
        rest = tuple(k for k in family.param_names if k not in keys)

        def to_params(theta: Theta) -> Params:
            lam = jnp.exp(_box_log_eigs(theta["u"], log_kappa))
            return {**{k: lam[i] for i, k in enumerate(keys)}, **{k: theta[k] for k in rest}}

        def from_params(params: Params) -> Theta:
            u = np.log(np.array([float(params[k]) for k in keys]))
            u = np.clip(u - u.max(), -log_kappa, 0.0)
            return {"u": jnp.asarray(u), **{k: jnp.asarray(params[k], dtype=float) for k in rest}}

        def project(theta: Theta) -> Theta:
            return dict(theta, u=_box_log_eigs(theta["u"], log_kappa))

        return Parameterisation(family, to_params, from_params, True, project)
    if kappa_max is not None and family.ratio_root is not None:
        root = family.ratio_root
        half_log = 0.5 * math.log(kappa_max) * (1 - 1e-10)  # ratio root^2 <= kappa_max

        def to_params(theta: Theta) -> Params:
            return {root: jnp.exp(jnp.clip(theta["u"], -half_log, half_log))}

        def from_params(params: Params) -> Theta:
            return {"u": jnp.asarray(np.clip(np.log(float(params[root])), -half_log, half_log))}

        def project(theta: Theta) -> Theta:
            return {"u": jnp.clip(theta["u"], -half_log, half_log)}

        return Parameterisation(family, to_params, from_params, True, project)

    positive = {s.name for s in family.specs if s.positive}

    def to_params(theta: Theta) -> Params:
        return {k: (jnp.exp(v) if k in positive else v) for k, v in theta.items()}

    def from_params(params: Params) -> Theta:
        return {k: jnp.asarray(np.log(v) if k in positive else v, dtype=float) for k, v in params.items()}

    return Parameterisation(family, to_params, from_params, False)


def initial_thetas(
    param: Parameterisation, starts: int, key: jax.Array, spread: float = 0.5, init: Params | None = None
) -> Theta:
    """``starts`` starting points (leading axis): ``init`` (default: the family's example, a scalar
    it lacks at 1), then
    random perturbations of it, of relative size ``spread`` (absolute where a leaf is zero)."""
    init = _start_of(param.family) if init is None else init
    base = param.from_params({k: np.asarray(v, dtype=float) for k, v in init.items()})
    leaves, tree = jax.tree_util.tree_flatten(base)
    keys = jax.random.split(key, len(leaves))
    out = []
    for leaf, k in zip(leaves, keys):
        rms = float(np.sqrt(np.mean(np.square(leaf))))
        scale = spread * (rms if rms > 0 else 1.0)  # relative to the leaf's own size
        noise = scale * jax.random.normal(k, (starts, *jnp.shape(leaf)))
        noise = noise.at[0].set(0.0)  # start 0 is the example itself
        out.append(jnp.asarray(leaf)[None] + noise)
    return jax.tree_util.tree_unflatten(tree, out)


def _start_of(family: Family) -> Params:
    """The search's first start without ``init``: the family's example, a scalar parameter it
    lacks at 1 (a user's ``callable_family`` has no example); an array parameter it lacks is an
    error naming it."""
    start = dict(family.example)
    for spec in family.specs:
        if spec.name in start:
            continue
        if spec.shape:
            raise InputError(
                f"family {family.name}: no example value of parameter {spec.name!r} (shape {spec.shape}): "
                "give optimize_V init={name: value, ...} for each parameter"
            )
        start[spec.name] = 1.0
    return start


def embed_quadratic(family: Family, P: np.ndarray) -> Params:
    """Params of ``family`` whose V is (close to) x^T P x: the family's ``from_quadratic``, the
    warm start of the richer families from the quadratic search."""
    if family.from_quadratic is None:
        raise InputError(f"family {family.name}: no quadratic warm start")
    return family.from_quadratic(np.asarray(P, dtype=float))

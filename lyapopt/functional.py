"""The admissibility functional J_X[V] (docs/math.md section 3).

    J_X[V] = (1 / mu(X)) * Integral_X  inf_{u in U} ||F_m(x) u + grad V(x)||^q / ||grad V(x)||^q dx

Points where grad V vanishes (critical points, measure zero for the families we use) are left out
of the mean and the remaining weights renormalised, so they neither produce NaN nor bias J.

Layout of the computation: tensor rules walk the last state axis with ``lax.map`` and ``vmap`` the
plane of the other axes with the last coordinate *unbatched*, so everything that depends on the
last coordinate alone (for the unicycle: sin and cos of the heading) is computed once per slice.
Scattered rules walk fixed-size chunks. Memory is bounded by the chunk size, not by the rule.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._config import require_x64
from .domain import Box
from .errors import InputError
from .inputs import InputSet, Polygon, Unbounded, as_data, check_inputs, residual
from .quadrature import POINTS_PER_STEP as POINTS_PER_STEP
from .quadrature import GaussLegendre, PointNodes, Rule, TensorNodes, check_memory
from .systems import ControlAffineSystem

ParamV = Callable[[Any, jax.Array], jax.Array]  # V(params, x) -> scalar, x of shape (n,)


class Estimate(NamedTuple):
    """A quadrature result: ``value`` and ``error`` (same shape), and the rule's point count."""

    value: np.ndarray
    error: np.ndarray
    n_points: int


@dataclass(frozen=True)
class _WithoutParams:
    """Adapts V(x) to the V(params, x) signature; hashes by the wrapped function."""

    fn: Callable[[jax.Array], jax.Array]

    def __call__(self, params: Any, x: jax.Array) -> jax.Array:
        return self.fn(x)


def integrand(
    V: ParamV, system: ControlAffineSystem, inputs: InputSet, q: float
) -> Callable[[Any, jax.Array], tuple[jax.Array, jax.Array]]:
    """The pointwise ratio (inf_u ||F_m u + p|| / ||p||)^q with p = grad V(x), and its validity.

    Returns g(params, x) -> (value, valid); value is 0 where grad V(x) = 0 (valid False there).
    """
    grad_v = jax.grad(V, argnums=1)

    def g(params: Any, x: jax.Array) -> tuple[jax.Array, jax.Array]:
        p = grad_v(params, x)
        pn2 = p @ p
        valid = ~(pn2 <= jnp.finfo(p.dtype).tiny)  # a NaN gradient stays valid, so NaN propagates
        r = residual(system, inputs, x, p)
        ratio2 = jnp.minimum(r * r / jnp.where(valid, pn2, 1.0), 1.0)
        value = ratio2 if q == 2.0 else ratio2 ** (0.5 * q)
        return jnp.where(valid, value, 0.0), valid

    return g


def _tensor_sums(g, params, nodes: tuple[jax.Array, ...], weights: tuple[jax.Array, ...]):
    """(sum w g, sum w) per candidate over a tensor grid, shape (C, 2).

    ``params`` carries a leading candidate axis. The loop runs over slices of the last axis; the
    candidates are batched inside each slice (measured ~3x faster on CPU than batching the
    candidates around the loop, and the step's memory stays bounded by POINTS_PER_STEP).
    """
    *plane_nodes, last_nodes = nodes
    *plane_w, last_w = weights
    if plane_nodes:
        grids = jnp.meshgrid(*plane_nodes, indexing="ij")
        plane = jnp.stack([m.ravel() for m in grids], axis=-1)
        pw = functools.reduce(jnp.multiply, jnp.meshgrid(*plane_w, indexing="ij")).ravel()
    else:
        plane = jnp.zeros((1, 0), last_nodes.dtype)
        pw = jnp.ones((1,), last_nodes.dtype)
    count = jax.tree_util.tree_leaves(params)[0].shape[0]

    def one_slice(xl: jax.Array) -> jax.Array:
        def one_candidate(prm):
            return jax.vmap(lambda xp: g(prm, jnp.concatenate([xp, xl[None]])))(plane)

        val, valid = jax.vmap(one_candidate)(params)  # (C, P) each
        # matrix-vector products reduce faster on CPU than fused multiply-sum (measured ~20%)
        return jnp.stack([val @ pw, valid.astype(pw.dtype) @ pw], axis=-1)

    batch = max(1, min(last_nodes.shape[0], POINTS_PER_STEP // (plane.shape[0] * count)))
    sums = jax.lax.map(one_slice, last_nodes, batch_size=batch)  # (L, C, 2)
    return jnp.einsum("l,lcs->cs", last_w, sums)


def _point_sums(g, params, points: jax.Array, weights: jax.Array):
    """Per candidate and group (sum w g, sum w, sum w g^2), shape (C, G, 3).

    points (G, N, n) and weights (G, N); ``params`` carries a leading candidate axis, batched
    inside each chunk of points as in :func:`_tensor_sums`.
    """
    groups, per, n = points.shape
    count = jax.tree_util.tree_leaves(params)[0].shape[0]
    chunk = max(1, min(per, POINTS_PER_STEP // count))
    k = -(-per // chunk)
    pad = k * chunk - per
    pts = jnp.pad(points, ((0, 0), (0, pad), (0, 0)), mode="edge").reshape(groups, k, chunk, n)
    wts = jnp.pad(weights, ((0, 0), (0, pad))).reshape(groups, k, chunk)

    def one_chunk(args):
        x, w = args
        val, valid = jax.vmap(lambda prm: jax.vmap(lambda xi: g(prm, xi))(x))(params)  # (C, chunk)
        wv = valid * w
        return jnp.stack([(wv * val).sum(-1), wv.sum(-1), (wv * val * val).sum(-1)], axis=-1)

    def one_group(args):
        return jnp.sum(jax.lax.map(one_chunk, args), axis=0)  # (C, 3)

    return jnp.moveaxis(jax.lax.map(one_group, (pts, wts)), 0, 1)


def tensor_mean(V: ParamV, params: Any, system, inputs, q, nodes: TensorNodes) -> jax.Array:
    """Differentiable J under a tensor rule (for the optimiser): mean of the integrand."""
    g = integrand(V, system, inputs, q)
    dtype = jnp.result_type(float)
    batched = jax.tree_util.tree_map(lambda a: jnp.asarray(a)[None], params)
    s = _tensor_sums(g, batched, _as_jnp(nodes.nodes, dtype), _as_jnp(nodes.weights, dtype))
    return s[0, 0] / s[0, 1]


# ``inputs`` is data (lyapopt.inputs.as_data): a bounded set's vertices are not compiled in
@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _batch_tensor(V, system, q, inputs: Unbounded | Polygon, params, nodes, weights):
    s = _tensor_sums(integrand(V, system, inputs, q), params, nodes, weights)
    return s[:, 0] / s[:, 1]


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _batch_points(V, system, q, inputs: Unbounded | Polygon, params, points, weights):
    return _point_sums(integrand(V, system, inputs, q), params, points, weights)


def _as_jnp(arrays: Iterable[np.ndarray], dtype) -> tuple[jax.Array, ...]:
    return tuple(jnp.asarray(a, dtype) for a in arrays)


def _check_finite(values: np.ndarray, what: str) -> None:
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise FloatingPointError(
            f"{what} is not finite for candidate(s) {bad[:10].tolist()}"
            f"{' ...' if bad.size > 10 else ''}: check that V is finite and differentiable on X"
        )


def _evaluate_chunk(V, params, system, domain, rule, inputs, q, dtype):
    """Value and error for one chunk of candidates (leading axis of every leaf of params), as
    the rule estimates them (lyapopt.quadrature)."""
    params = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), params)
    inputs = as_data(inputs, dtype)

    def group_sums(pn: PointNodes) -> np.ndarray:  # (C, G, 3)
        points, weights = jnp.asarray(pn.points, dtype), jnp.asarray(pn.weights, dtype)
        return np.asarray(_batch_points(V, system, q, inputs, params, points, weights))

    def mean(nodes: TensorNodes) -> np.ndarray:  # (C,)
        return np.asarray(
            _batch_tensor(V, system, q, inputs, params, _as_jnp(nodes.nodes, dtype), _as_jnp(nodes.weights, dtype))
        )

    return rule.value_and_error(domain, mean, group_sums)


def rule_size(rule: Rule, domain: Box) -> int:
    """Number of integrand evaluations of the primary rule."""
    return rule.size(domain.n)


def admissibility_batch(
    V: ParamV,
    params: Any,
    system: ControlAffineSystem,
    domain: Box,
    *,
    rule: Rule = GaussLegendre(64),
    inputs: InputSet = Unbounded(),
    q: float = 2.0,
    dtype: Any = None,
    chunk_candidates: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> Estimate:
    """J_X[V(params_c, .)] for a batch of candidates c sharing one V (docs/math.md section 3).

    Args:
        V: V(params, x) -> scalar for one candidate and one state x of shape (n,).
        params: a pytree whose leaves have a leading candidate axis of equal length C.
        system, domain, rule, inputs, q: the problem; q > 0.
        dtype: float64 (default; needs jax_enable_x64, see :func:`lyapopt.configure`, else
            :class:`lyapopt.errors.ConfigurationError`) or float32.
        chunk_candidates: candidates per compiled call (default: sized to the rule).
        progress: called with the number of candidates finished after each chunk.

    Returns:
        Estimate with value and error of shape (C,).
    """
    if not (q > 0 and math.isfinite(q)):
        raise InputError(f"q must be a finite number > 0, got {q}")
    if domain.n != system.n:
        raise InputError(f"domain has {domain.n} axes but system {system.name} has n = {system.n}")
    check_inputs(system, inputs)
    dtype = jnp.dtype(dtype if dtype is not None else np.float64)
    if dtype == np.float64:
        require_x64("admissibility")
    leaves = jax.tree_util.tree_leaves(params)
    count = int(np.shape(leaves[0])[0]) if leaves else 1
    if not leaves:
        params = jnp.zeros((1,), dtype)
    size = rule_size(rule, domain)
    if chunk_candidates is None:
        chunk_candidates = rule.chunk(domain)
    chunk = min(count, chunk_candidates)
    check_memory(rule, domain.n, chunk)  # before any allocation: the nodes and one chunk's steps
    values, errors = [], []
    for start in range(0, count, chunk):
        stop = min(start + chunk, count)
        idx = np.arange(start, start + chunk).clip(max=count - 1)  # pad the last chunk: one compile
        part = jax.tree_util.tree_map(lambda a, idx=idx: np.asarray(a)[idx], params)
        v, e = _evaluate_chunk(V, part, system, domain, rule, inputs, float(q), dtype)
        values.append(v[: stop - start])
        errors.append(e[: stop - start])
        if progress is not None:
            progress(stop - start)
    value, error = np.concatenate(values), np.concatenate(errors)
    _check_finite(value, "J")
    _check_finite(error, "the error estimate of J")
    return Estimate(value, error, size)


def admissibility(
    V: Callable[[jax.Array], jax.Array],
    system: ControlAffineSystem,
    domain: Box,
    *,
    rule: Rule = GaussLegendre(64),
    inputs: InputSet = Unbounded(),
    q: float = 2.0,
    dtype: Any = None,
) -> Estimate:
    """J_X[V] for one JAX-callable V(x) (docs/math.md section 3); value and error are 0-d arrays."""
    est = admissibility_batch(
        _WithoutParams(V), {}, system, domain, rule=rule, inputs=inputs, q=q, dtype=dtype
    )
    return Estimate(est.value[0], est.error[0], est.n_points)

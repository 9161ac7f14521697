"""Sum-of-squares candidate families: SOS polynomials and sum-of-squares networks."""

from __future__ import annotations

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from ._family import Family, Params, ParamSpec, check_dimension

SOS_EPS = 1e-2  # example value of eps in Q = L L^T + eps I: V >= eps ||m(x)||^2 > 0 for x != 0
SOSNET_EPS = 1e-2  # example value of eps in V = ||phi(x) - phi(0)||^2 + eps ||x||^2


@functools.lru_cache(maxsize=None)
def monomial_exponents(n: int, degree: int) -> np.ndarray:
    """Exponents of all monomials of total degree 1..degree in n variables, shape (M, n)."""
    rows = [
        e
        for d in range(1, degree + 1)
        for e in sorted((e for e in itertools.product(range(d + 1), repeat=n) if sum(e) == d), reverse=True)
    ]
    return np.array(rows, dtype=np.int32)


def monomials(x: jax.Array, exponents: np.ndarray) -> jax.Array:
    """m(x) = (prod_i x_i^e_i) for each exponent row; x of shape (n,).

    Integer powers (``lax.integer_pow``) keep the gradient finite at x = 0.
    """
    one = jnp.ones((), x.dtype)
    terms = [
        functools.reduce(jnp.multiply, [x[i] ** int(e) for i, e in enumerate(row) if e], one)
        for row in exponents
    ]
    return jnp.stack(terms)


def _dimension(n: int) -> dict[str, int]:
    """The option n as the V file records it: absent for the published n = 3 (files unchanged)."""
    return {} if n == 3 else {"n": int(n)}


def sos_family(degree: int = 2, n: int = 3) -> Family:
    """V(x) = m(x)^T (L L^T + eps I) m(x) with m(x) the monomials of degree 1..degree.

    degree 1 gives quadratics, degree 2 quartics. Positive definite for every L.
    """
    if not (isinstance(degree, (int, np.integer)) and 1 <= degree <= 4):
        raise InputError(f"sos: degree must be an integer in 1..4, got {degree}")
    n = check_dimension("sos", n)
    exps = monomial_exponents(n, int(degree))
    size = len(exps)

    def V(params: Params, x: jax.Array) -> jax.Array:
        m = monomials(x, exps)
        lm = params["L"].T @ m
        return lm @ lm + params["eps"] * (m @ m)

    def scale(params: Params, c) -> Params:
        return {"L": params["L"] * jnp.sqrt(c), "eps": params["eps"] * c}

    example = {"L": np.eye(size), "eps": SOS_EPS}

    def from_quadratic(P: np.ndarray) -> Params:
        """The degree-1 block of L a Cholesky factor of P: V = x^T P x + eps ||m(x)||^2."""
        L = np.zeros((size, size))
        L[:n, :n] = np.linalg.cholesky(np.asarray(P, dtype=float))
        return {"L": L, "eps": 1e-3 * float(np.min(np.linalg.eigvalsh(P)))}

    return Family(
        "sos",
        V,
        (
            ParamSpec("L", (size, size), description="Gram factor, Q = L L^T + eps I"),
            ParamSpec("eps", positive=True, description="diagonal shift of Q"),
        ),
        n,
        f"SOS polynomial of degree {2 * degree}: m(x)^T (L L^T + eps I) m(x)",
        example=example,
        options={"degree": int(degree)} | _dimension(n),
        scale=scale,
        from_quadratic=from_quadratic,
    )


def mlp(params: Params, x: jax.Array, depth: int) -> jax.Array:
    """phi(x): ``depth`` tanh layers W_k h + b_k, then a linear output layer."""
    h = x
    for k in range(depth):
        h = jnp.tanh(params[f"W{k}"] @ h + params[f"b{k}"])
    return params[f"W{depth}"] @ h


def sosnet_family(width: int = 16, depth: int = 2, n: int = 3) -> Family:
    """V(x) = ||phi(x) - phi(0)||^2 + eps ||x||^2, phi a tanh MLP (plain JAX pytree)."""
    for name, value, lo, hi in (("width", width, 1, 256), ("depth", depth, 1, 8)):
        if not (isinstance(value, (int, np.integer)) and lo <= value <= hi):
            raise InputError(f"sosnet: {name} must be an integer in {lo}..{hi}, got {value}")
    width, depth, n = int(width), int(depth), check_dimension("sosnet", n)
    shapes = []
    fan_in = n
    for k in range(depth):
        shapes += [(f"W{k}", (width, fan_in)), (f"b{k}", (width,))]
        fan_in = width
    shapes.append((f"W{depth}", (width, width)))

    def V(params: Params, x: jax.Array) -> jax.Array:
        d = mlp(params, x, depth) - mlp(params, jnp.zeros_like(x), depth)
        return d @ d + params["eps"] * (x @ x)

    def scale(params: Params, c) -> Params:
        out = dict(params, eps=params["eps"] * c)
        out[f"W{depth}"] = params[f"W{depth}"] * jnp.sqrt(c)
        return out

    rng = np.random.default_rng(0)
    example = {
        name: rng.normal(size=shape) / np.sqrt(shape[-1]) if name.startswith("W") else np.zeros(shape)
        for name, shape in shapes
    }
    example["eps"] = SOSNET_EPS

    def from_quadratic(P: np.ndarray, scale: float = 0.05) -> Params:
        """A first layer so small that tanh is linear: V ~ x^T P x + eps ||x||^2; each later
        layer passes the first n channels on unchanged."""
        chol = np.linalg.cholesky(np.asarray(P, dtype=float))
        params: Params = {}
        fan_in = n
        for k in range(depth):
            W = np.zeros((width, fan_in))
            W[:n, :n] = (chol.T if k == 0 else np.eye(n)) * (scale if k == 0 else 1.0)
            params[f"W{k}"], params[f"b{k}"] = W, np.zeros(width)
            fan_in = width
        out = np.zeros((width, width))
        out[:n, :n] = np.eye(n) / scale
        params[f"W{depth}"] = out
        params["eps"] = 1e-3 * float(np.min(np.linalg.eigvalsh(P)))
        return params

    return Family(
        "sosnet",
        V,
        tuple(ParamSpec(name, shape) for name, shape in shapes)
        + (ParamSpec("eps", positive=True, description="weight of ||x||^2"),),
        n,
        f"sum-of-squares network, tanh MLP width {width}, depth {depth}",
        example=example,
        options={"width": width, "depth": depth} | _dimension(n),
        scale=scale,
        from_quadratic=from_quadratic,
        search_starts=8,
    )

"""Driftless control-affine systems dx/dt = sum_i u_i f_i(x) (docs/math.md section 1)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from ..errors import InputError

VectorField = Callable[[jax.Array], jax.Array]  # x: (n,) -> (n,)


def lie_bracket(f: VectorField, g: VectorField) -> VectorField:
    """[f, g](x) = Dg(x) f(x) - Df(x) g(x), the convention of docs/math.md section 1.

    Jacobians come from ``jax.jacfwd``; the result is again a vector field.
    """

    def bracket(x: jax.Array) -> jax.Array:
        return jax.jacfwd(g)(x) @ f(x) - jax.jacfwd(f)(x) @ g(x)

    return bracket


@dataclass(frozen=True, eq=False)
class ControlAffineSystem:
    """A driftless control-affine system on R^n with m inputs.

    Attributes:
        name: short identifier used by the CLI and the V file.
        fields: the input vector fields f_1, ..., f_m, each mapping x of shape (n,) to (n,).
        n: state dimension.
        state_names: one label per state coordinate (for tables and plots).

    Instances are hashable by identity so they can be static arguments of ``jax.jit``.
    """

    name: str
    fields: tuple[VectorField, ...]
    n: int
    state_names: tuple[str, ...] = ()
    brackets: tuple[tuple[int, int], ...] = ((0, 1),)

    @property
    def m(self) -> int:
        return len(self.fields)

    def input_matrix(self, x: jax.Array) -> jax.Array:
        """F_m(x) = (f_1 ... f_m)(x), shape (n, m)."""
        return jnp.stack([f(x) for f in self.fields], axis=-1)

    def bracket_fields(self) -> tuple[VectorField, ...]:
        """The Lie brackets [f_i, f_j] named in ``brackets``, by automatic differentiation."""
        return tuple(lie_bracket(self.fields[i], self.fields[j]) for i, j in self.brackets)

    def extended_matrix(self, x: jax.Array) -> jax.Array:
        """F(x) = (f_1, ..., f_m, [f_i, f_j], ...)(x) (docs/math.md section 1), shape (n, m + #brackets)."""
        cols = [f(x) for f in self.fields] + [b(x) for b in self.bracket_fields()]
        return jnp.stack(cols, axis=-1)

    def rho(self, x: jax.Array, p: jax.Array) -> jax.Array:
        """rho(x, p) = inf_{u in R^m} ||F_m(x) u + p|| = ||(I - F_m F_m^+) p|| (docs/math.md section 3).

        General form: the length of the component of p normal to span{f_i(x)}.
        Subclasses may override this with a closed form that must agree with
        :meth:`rho_projection`.
        """
        return self.rho_projection(x, p)

    def rho_projection(self, x: jax.Array, p: jax.Array) -> jax.Array:
        """The general projection formula for rho, kept separate so closed forms can be tested."""
        fm = self.input_matrix(x)
        residual = p - fm @ (jnp.linalg.pinv(fm) @ p)
        return _safe_norm(residual)


def _safe_norm(v: jax.Array) -> jax.Array:
    """Euclidean norm with a finite gradient at v = 0."""
    sq = jnp.sum(v * v)
    positive = sq > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0)


def make_system(
    name: str,
    fields: Sequence[VectorField],
    n: int,
    state_names: Sequence[str] = (),
    brackets: Sequence[tuple[int, int]] = ((0, 1),),
) -> ControlAffineSystem:
    """Build a general system from its vector fields (no closed forms: everything via autodiff)."""
    names = tuple(state_names) or tuple(f"x{i + 1}" for i in range(n))
    if len(names) != n:
        raise InputError(f"state_names has {len(names)} entries, expected n = {n}")
    return ControlAffineSystem(name, tuple(fields), n, names, tuple(brackets))

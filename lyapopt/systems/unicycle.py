"""The unicycle, kinematic model of a differential-drive robot (docs/math.md section 1)."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from ._base import ControlAffineSystem


def _drive(x: jax.Array) -> jax.Array:
    """f_1(x) = (cos x3, sin x3, 0): translational velocity."""
    return jnp.stack([jnp.cos(x[2]), jnp.sin(x[2]), jnp.zeros_like(x[2])])


def _turn(x: jax.Array) -> jax.Array:
    """f_2(x) = (0, 0, 1): angular velocity."""
    zero = jnp.zeros_like(x[2])
    return jnp.stack([zero, zero, jnp.ones_like(x[2])])


@dataclass(frozen=True, eq=False)
class Unicycle(ControlAffineSystem):
    """Unicycle x = (x, y, heading) with u = (linear, angular) velocity."""

    def rho(self, x: jax.Array, p: jax.Array) -> jax.Array:
        """Lemma of docs/math.md section 3: rho(x, p) = |p1 sin x3 - p2 cos x3|."""
        return jnp.abs(p[0] * jnp.sin(x[2]) - p[1] * jnp.cos(x[2]))

    def extended_matrix(self, x: jax.Array) -> jax.Array:
        """Closed-form F(x) = (f_1, f_2, [f_1, f_2])(x) of docs/math.md section 1."""
        c, s = jnp.cos(x[2]), jnp.sin(x[2])
        zero, one = jnp.zeros_like(c), jnp.ones_like(c)
        return jnp.array([[c, zero, s], [s, zero, -c], [zero, one, zero]])

    @staticmethod
    def extended_matrix_inverse(x: jax.Array) -> jax.Array:
        """F^-1(x) of docs/math.md section 1 (F is orthogonal, so F^-1 = F^T)."""
        c, s = jnp.cos(x[2]), jnp.sin(x[2])
        zero, one = jnp.zeros_like(c), jnp.ones_like(c)
        return jnp.array([[c, s, zero], [zero, zero, one], [s, -c, zero]])


UNICYCLE = Unicycle("unicycle", (_drive, _turn), 3, ("x", "y", "theta"), ((0, 1),))

"""Further driftless systems (docs/math.md section 1).

They exist to keep the core honest: nothing in the admissibility code may assume the unicycle.
The Brockett integrator and the kinematic car go through the general (autodiff, projection) path
only; the three-input integrator ``brockett3`` has a closed-form rho and F, tested against it.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from ._base import ControlAffineSystem, _safe_norm, make_system


def _brockett_f1(x: jax.Array) -> jax.Array:
    """Brockett integrator: f_1(x) = (1, 0, -x2)."""
    return jnp.stack([jnp.ones_like(x[0]), jnp.zeros_like(x[0]), -x[1]])


def _brockett_f2(x: jax.Array) -> jax.Array:
    """Brockett integrator: f_2(x) = (0, 1, x1)."""
    return jnp.stack([jnp.zeros_like(x[0]), jnp.ones_like(x[0]), x[0]])


BROCKETT = make_system("brockett", (_brockett_f1, _brockett_f2), 3, ("x1", "x2", "x3"))


def _brockett3_f1(x: jax.Array) -> jax.Array:
    """Three-input nonholonomic integrator: f_1(x) = (1, 0, 0, -x2/2, -x3/2, 0)."""
    zero, one = jnp.zeros_like(x[0]), jnp.ones_like(x[0])
    return jnp.stack([one, zero, zero, -0.5 * x[1], -0.5 * x[2], zero])


def _brockett3_f2(x: jax.Array) -> jax.Array:
    """Three-input nonholonomic integrator: f_2(x) = (0, 1, 0, x1/2, 0, -x3/2)."""
    zero, one = jnp.zeros_like(x[0]), jnp.ones_like(x[0])
    return jnp.stack([zero, one, zero, 0.5 * x[0], zero, -0.5 * x[2]])


def _brockett3_f3(x: jax.Array) -> jax.Array:
    """Three-input nonholonomic integrator: f_3(x) = (0, 0, 1, 0, x1/2, x2/2)."""
    zero, one = jnp.zeros_like(x[0]), jnp.ones_like(x[0])
    return jnp.stack([zero, zero, one, zero, 0.5 * x[0], 0.5 * x[1]])


def brockett3_coupling(x: jax.Array) -> jax.Array:
    """A(x), the lower-left block of F_m(x) = (I; A(x)) (docs/math.md section 1): row k of A is
    the part of f_1, f_2, f_3 along x_(k+4)."""
    x1, x2, x3 = x[0], x[1], x[2]
    zero = jnp.zeros_like(x1)
    return 0.5 * jnp.array([[-x2, x1, zero], [-x3, zero, x1], [zero, -x3, x2]])


@dataclass(frozen=True, eq=False)
class NonholonomicIntegrator3(ControlAffineSystem):
    """The three-input nonholonomic integrator on R^6 (Brockett's integrator for m = 3):
    x = (x1, x2, x3, x4, x5, x6), x4..x6 the signed areas swept in the planes (1,2), (1,3), (2,3).

    Its brackets [f_1, f_2], [f_1, f_3], [f_2, f_3] are the constants e4, e5, e6, and F(x) is
    lower block-triangular with identity diagonal blocks (det F = 1 at every x): docs/math.md
    section 1, which also proves the closed form of rho used here.
    """

    def rho(self, x: jax.Array, p: jax.Array) -> jax.Array:
        """rho(x, p) = sqrt(w^T (I + A A^T)^-1 w), w = p_(4..6) - A p_(1..3) (docs/math.md section 1)."""
        a = brockett3_coupling(x)
        w = p[3:] - a @ p[:3]
        m = jnp.eye(3, dtype=w.dtype) + a @ a.T
        c = jnp.linalg.cholesky(m)
        return _safe_norm(jax.scipy.linalg.solve_triangular(c, w, lower=True))

    def extended_matrix(self, x: jax.Array) -> jax.Array:
        """Closed-form F(x) = (f_1, f_2, f_3, e4, e5, e6) = (I 0; A(x) I) (docs/math.md section 1)."""
        a = brockett3_coupling(x)
        eye, zero = jnp.eye(3, dtype=a.dtype), jnp.zeros((3, 3), a.dtype)
        return jnp.block([[eye, zero], [a, eye]])

    def extended_matrix_inverse(self, x: jax.Array) -> jax.Array:
        """F^-1(x) = (I 0; -A(x) I) (docs/math.md section 1)."""
        a = brockett3_coupling(x)
        eye, zero = jnp.eye(3, dtype=a.dtype), jnp.zeros((3, 3), a.dtype)
        return jnp.block([[eye, zero], [-a, eye]])


BROCKETT3 = NonholonomicIntegrator3(
    "brockett3",
    (_brockett3_f1, _brockett3_f2, _brockett3_f3),
    6,
    ("x1", "x2", "x3", "x4", "x5", "x6"),
    ((0, 1), (0, 2), (1, 2)),
)

CAR_WHEELBASE = 1.0  # m


def _car_drive(x: jax.Array) -> jax.Array:
    """Kinematic car (x, y, heading, steering angle): f_1 = (cos th, sin th, tan(phi) / L, 0)."""
    zero = jnp.zeros_like(x[0])
    return jnp.stack([jnp.cos(x[2]), jnp.sin(x[2]), jnp.tan(x[3]) / CAR_WHEELBASE, zero])


def _car_steer(x: jax.Array) -> jax.Array:
    """Kinematic car: f_2 = (0, 0, 0, 1), the steering rate."""
    zero = jnp.zeros_like(x[0])
    return jnp.stack([zero, zero, zero, jnp.ones_like(x[0])])


KINEMATIC_CAR = make_system("car", (_car_drive, _car_steer), 4, ("x", "y", "theta", "phi"), ((0, 1),))

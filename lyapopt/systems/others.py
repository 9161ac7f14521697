"""Further driftless systems that go through the general (autodiff) path only.

They exist to keep the core honest: nothing in the admissibility code may assume the unicycle.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._base import make_system


def _brockett_f1(x: jax.Array) -> jax.Array:
    """Brockett integrator: f_1(x) = (1, 0, -x2)."""
    return jnp.stack([jnp.ones_like(x[0]), jnp.zeros_like(x[0]), -x[1]])


def _brockett_f2(x: jax.Array) -> jax.Array:
    """Brockett integrator: f_2(x) = (0, 1, x1)."""
    return jnp.stack([jnp.zeros_like(x[0]), jnp.ones_like(x[0]), x[0]])


BROCKETT = make_system("brockett", (_brockett_f1, _brockett_f2), 3, ("x1", "x2", "x3"))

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

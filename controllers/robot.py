"""The robot model between controller updates: exact unicycle integration under zero-order hold,
saturation (box or the differential-drive diamond), and the optional imperfections of ROBOT.md."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

BURGER_MAX_LINEAR = 0.22  # m/s
BURGER_MAX_ANGULAR = 2.84  # rad/s
BURGER_SEPARATION = 0.160  # m


def unicycle_step(x: jax.Array, u: jax.Array, h: jax.Array) -> jax.Array:
    """Exact solution after time h with u constant (MATH.md section 2); straight line as u_2 -> 0.

    Uses sin(x3 + w h) - sin x3 = 2 cos(x3 + w h / 2) sin(w h / 2), so that u_2 = 0 needs no
    special case: u_1 h sinc(w h / 2) is the chord length.
    """
    half = 0.5 * u[1] * h
    chord = u[0] * h * jnp.sinc(half / jnp.pi)
    mid = x[2] + half
    return jnp.stack([x[0] + chord * jnp.cos(mid), x[1] + chord * jnp.sin(mid), x[2] + 2.0 * half])


class Limits(NamedTuple):
    """Input limits: |u_1| <= max_linear, |u_2| <= max_angular; with ``diamond`` also each wheel
    speed |u_1 +- (d/2) u_2| <= max_linear (the wheel limit behind both, ROBOT.md)."""

    max_linear: float = BURGER_MAX_LINEAR
    max_angular: float = BURGER_MAX_ANGULAR
    diamond: bool = False
    separation: float = BURGER_SEPARATION


def saturate(u: jax.Array, limits: Limits) -> jax.Array:
    """Clip to the box; with ``diamond``, clip each wheel speed as the motor driver does."""
    u = jnp.stack(
        [
            jnp.clip(u[0], -limits.max_linear, limits.max_linear),
            jnp.clip(u[1], -limits.max_angular, limits.max_angular),
        ]
    )
    if not limits.diamond:
        return u
    half = 0.5 * limits.separation
    right = jnp.clip(u[0] + half * u[1], -limits.max_linear, limits.max_linear)
    left = jnp.clip(u[0] - half * u[1], -limits.max_linear, limits.max_linear)
    return jnp.stack([0.5 * (right + left), (right - left) / limits.separation])


def truncate_command(u: jax.Array, step: float = 0.01) -> jax.Array:
    """int32(u / step) * step: the TurtleBot3 driver's truncation toward zero (ROBOT.md)."""
    return jnp.trunc(u / step) * step


def dead_zone(u: jax.Array, threshold: float, separation: float = BURGER_SEPARATION) -> jax.Array:
    """Wheels whose commanded speed is below ``threshold`` (m/s) do not turn."""
    half = 0.5 * separation
    right, left = u[0] + half * u[1], u[0] - half * u[1]
    right = jnp.where(jnp.abs(right) < threshold, 0.0, right)
    left = jnp.where(jnp.abs(left) < threshold, 0.0, left)
    return jnp.stack([0.5 * (right + left), (right - left) / separation])

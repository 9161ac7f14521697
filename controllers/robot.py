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


def small_angle_cos_sin(phi: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(cos phi, sin phi / phi) by their Taylor series through phi^6; for |phi| <= 0.01 the
    truncation error is below phi^8 / 8! < 3e-21, under float64 rounding."""
    p2 = phi * phi
    cos = 1.0 - p2 * (0.5 - p2 * (1.0 / 24 - p2 / 720))
    sinc = 1.0 - p2 * (1.0 / 6 - p2 * (1.0 / 120 - p2 / 5040))
    return cos, sinc


def unicycle_step_carried(
    x: jax.Array, cs: jax.Array, u: jax.Array, h: float, series: bool = True
) -> tuple[jax.Array, jax.Array]:
    """:func:`unicycle_step` with (cos x3, sin x3) carried as state and rotated by the step angle,
    so that no trigonometric function is evaluated (``series``: |u_2| h / 2 <= 0.01 guaranteed by
    the caller). x, cs and u may carry a trailing batch axis. Returns (x, cs) after time h."""
    half = 0.5 * u[1] * h
    if series:
        c_half, sinc_half = small_angle_cos_sin(half)
    else:
        c_half, sinc_half = jnp.cos(half), jnp.sinc(half / jnp.pi)
    s_half = half * sinc_half
    chord = u[0] * h * sinc_half
    c_mid = cs[0] * c_half - cs[1] * s_half  # cos(x3 + half)
    s_mid = cs[1] * c_half + cs[0] * s_half
    x_new = jnp.stack([x[0] + chord * c_mid, x[1] + chord * s_mid, x[2] + 2.0 * half])
    cs_new = jnp.stack([c_mid * c_half - s_mid * s_half, s_mid * c_half + c_mid * s_half])
    return x_new, cs_new


def max_turn_rate(limits: "Limits") -> float:
    """A bound on |u_2| after saturation and the dead zone (which may zero one wheel)."""
    return max(limits.max_angular, limits.max_linear / limits.separation + 0.5 * limits.max_angular)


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

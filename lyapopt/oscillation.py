"""The gradient-flow-approximation law's parameters and the formulas its inputs are made of
(docs/math.md section 2): the bracket coefficients a(x), the oscillation amplitudes, the rule
k1 k2 = 4, and the factor by which a command exceeds the robot's limits (clipping or, in
continuous mode, time scaling meets them). One definition, used by the law
(:mod:`controllers.laws`), the simulator, the V file, the robot node, the command line, and the
flow-time functional (:mod:`lyapopt.flowtime`)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .errors import InputError
from .systems import Unicycle

K1_K2 = 4.0
SATURATIONS = ("clip", "time_scale")  # time_scale needs the continuous mode


def check_softening(value, name: str = "softening", error: type = InputError) -> float:
    """The oscillation amplitude's softening delta (docs/math.md section 2, "Softened amplitude"):
    a finite number >= 0 (0: the published amplitude)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 <= value < float("inf")):
        raise error(f"{name} must be a finite number >= 0 (0: the published amplitude), got {value!r}")
    return float(value)


def check_estimator_gain(value, name: str = "estimator_gain", error: type = InputError, off: str = "") -> float:
    """The pose estimate's gain g (docs/math.md section 2, "The pose estimate"): a number in (0, 1]
    (1: trust every pose); ``off`` says how "no estimator" is written where the value is read."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value <= 1):
        raise error(f"{name} must be a number in (0, 1] (1: trust every pose{off}), got {value!r}")
    return float(value)


def check_k1_k2(k1: float, k2: float, names: tuple[str, str] = ("k1", "k2"), error: type = InputError) -> None:
    """Raise ``error`` naming both fields unless k1 k2 = 4 (to 1e-9)."""
    if abs(k1 * k2 - K1_K2) > 1e-9:
        raise error(
            f"{names[0]} * {names[1]} must equal 4 (docs/math.md section 2), got "
            f"{k1:g} * {k2:g} = {k1 * k2:g}"
        )


class GradientGains(NamedTuple):
    """gamma > 0, k1 k2 = 4, omega = 2 pi / eps (rad/s), softening >= 0 (of the oscillation
    amplitude, in the units of a_12; 0: the published law)."""

    gamma: jax.Array
    k1: jax.Array
    k2: jax.Array
    omega: jax.Array
    softening: jax.Array = 0.0


def bracket_coefficients(grad_v: jax.Array, x: jax.Array, gamma: jax.Array) -> jax.Array:
    """a(x) = (a_1, a_2, a_12) = -gamma F^-1(x) grad V(x)^T (docs/math.md section 2)."""
    return -gamma * (Unicycle.extended_matrix_inverse(x) @ grad_v)


def oscillation_amplitudes(a: jax.Array, gains: GradientGains) -> jax.Array:
    """(k1 A sign(a_12), k2 A) with A = sqrt(omega) (sqrt(|a_12| + delta) - sqrt(delta)), delta the
    softening (0: A = sqrt(omega |a_12|), the published law): the factors of cos(omega t) and
    sin(omega t) in u (docs/math.md section 2, "Softened amplitude"). a of shape (3,) or (3, B)."""
    # sqrt has an infinite slope at 0: where a_12 = 0 exactly (a start on the goal's axis) the
    # value is 0 and the gradient (controllers.tune.gradient) is taken as 0, not NaN
    zero = a[2] == 0
    delta = gains.softening
    size = jnp.where(zero, 1.0, jnp.abs(a[2]))
    # sqrt(|a_12| + delta) - sqrt(delta) without the cancellation of the difference for
    # |a_12| << delta (relative error 1e-7 at |a_12| = 1e-9 delta before): |a_12| / (sum of roots)
    root = size / (jnp.sqrt(size + delta) + jnp.sqrt(delta))
    amp = jnp.where(zero, 0.0, jnp.sqrt(gains.omega) * root)
    return jnp.stack([gains.k1 * amp * jnp.sign(a[2]), gains.k2 * amp])


def wheel_speed(u: jax.Array, separation: float) -> jax.Array:
    """The faster wheel's |speed| |v| + (d/2) |omega| of u = (v, omega), m/s; u (2,) or (2, B):
    the wheel diamond |u_1| + (d/2) |u_2| <= limit is wheel_speed(u, d) <= limit."""
    return jnp.abs(u[0]) + 0.5 * separation * jnp.abs(u[1])


def limit_excess(
    u: jax.Array, max_linear: float, max_angular: float, wheel_limit: float | None, separation: float
) -> jax.Array:
    """s >= 1, the factor by which u exceeds the limits: the box |u_1| <= max_linear,
    |u_2| <= max_angular and, with a wheel limit, the diamond |u_1| + (d/2)|u_2| <= wheel_limit.
    u / s is the largest command along u inside them (docs/math.md section 2, "Saturation").
    u of shape (2,) or (2, B)."""
    s = jnp.maximum(jnp.abs(u[0]) / max_linear, jnp.abs(u[1]) / max_angular)
    if wheel_limit is not None:
        s = jnp.maximum(s, wheel_speed(u, separation) / wheel_limit)
    return jnp.maximum(s, 1.0)

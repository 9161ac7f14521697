"""Control laws: the gradient-flow-approximation controller (docs/math.md section 2) and the polar
baselines (docs/math.md section 6). Pure JAX functions of one state; the simulator and the robot
node both call these (batch with ``jax.vmap``)."""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from lyapopt.errors import InputError
from lyapopt.oscillation import GradientGains as GradientGains
from lyapopt.oscillation import bracket_coefficients as bracket_coefficients
from lyapopt.oscillation import check_k1_k2, check_softening
from lyapopt.oscillation import controller_gains as controller_gains
from lyapopt.oscillation import oscillation_amplitudes as oscillation_amplitudes

GradV = Callable[[jax.Array], jax.Array]  # x (3,) -> grad V(x) (3,)


class AstolfiGains(NamedTuple):
    """k_rho > 0, k_alpha > k_rho, k_beta < 0 (docs/math.md section 6)."""

    k_rho: jax.Array
    k_alpha: jax.Array
    k_beta: jax.Array


class AicardiGains(NamedTuple):
    """g, k, h > 0 (docs/math.md section 6)."""

    g: jax.Array
    k: jax.Array
    h: jax.Array


def combine(a: jax.Array, amplitudes: jax.Array, cos_sin: jax.Array) -> jax.Array:
    """u = (a_1, a_2) + amplitudes * (cos(omega t), sin(omega t)); the simulator passes a carried
    (cos, sin) pair, the robot node the direct one (docs/math.md section 2)."""
    return a[:2] + amplitudes * cos_sin


def oscillating_input(a: jax.Array, t: jax.Array, gains: GradientGains) -> jax.Array:
    """u_1 = a_1 + k1 sqrt(omega |a_12|) sign(a_12) cos(omega t),
    u_2 = a_2 + k2 sqrt(omega |a_12|) sin(omega t)  (docs/math.md section 2)."""
    phase = gains.omega * t
    return combine(a, oscillation_amplitudes(a, gains), jnp.stack([jnp.cos(phase), jnp.sin(phase)]))


def gradient_control(grad_v: GradV, x: jax.Array, t: jax.Array, gains: GradientGains) -> jax.Array:
    """The continuous-time law u(x, t) with a re-evaluated at x."""
    return oscillating_input(bracket_coefficients(grad_v(x), x, gains.gamma), t, gains)


def nearest_turn(angle: jax.Array) -> jax.Array:
    """angle - 2 pi round(angle / 2 pi), in [-pi, pi]: the heading error modulo whole turns, with
    no trigonometric function (the simulator calls it at every update)."""
    return angle - 2.0 * jnp.pi * jnp.round(angle / (2.0 * jnp.pi))


def law_heading(measured: jax.Array, previous: jax.Array, margin: float) -> jax.Array:
    """The heading error the law sees (docs/math.md section 2, "The heading the law sees"): the
    measured one on the branch nearest the heading the law saw last, so that it runs on through
    +-pi, and brought back by a whole turn once its size exceeds pi + margin. margin = inf: the
    heading unwound since the start; margin = 0: the wrapped heading of the pose."""
    h = previous + nearest_turn(measured - previous)
    return jnp.where(jnp.abs(h) > jnp.pi + margin, nearest_turn(h), h)


def reached(x: jax.Array, tol_position: float, tol_heading: float) -> jax.Array:
    """The stopping rule (docs/math.md section 5): x1^2 + x2^2 <= tol_position^2 and
    |x3| <= tol_heading, x3 modulo whole turns. x of shape (3,) or (3, B); the simulator, the node
    and compare use it."""
    return (x[0] ** 2 + x[1] ** 2 <= tol_position**2) & (jnp.abs(nearest_turn(x[2])) <= tol_heading)


def wrap(angle: jax.Array, xp: Any = jnp) -> jax.Array:
    """Angle wrapped to (-pi, pi]; ``xp=numpy`` for plain floats outside JAX (the node's pose
    callback, where a JAX dispatch would cost about 0.1 ms)."""
    return xp.arctan2(xp.sin(angle), xp.cos(angle))


def astolfi_control(x: jax.Array, gains: AstolfiGains) -> jax.Array:
    """Polar law u_1 = k_rho rho, u_2 = k_alpha alpha + k_beta beta, driving backwards when the
    goal is behind (|alpha| > pi/2) (docs/math.md section 6)."""
    rho = jnp.hypot(x[0], x[1])
    alpha = wrap(jnp.arctan2(-x[1], -x[0]) - x[2])
    backwards = jnp.abs(alpha) > jnp.pi / 2
    alpha = jnp.where(backwards, wrap(alpha + jnp.pi), alpha)
    beta = wrap(-x[2] - alpha)
    direction = jnp.where(backwards, -1.0, 1.0)
    return jnp.stack([direction * gains.k_rho * rho, gains.k_alpha * alpha + gains.k_beta * beta])


def aicardi_control(x: jax.Array, gains: AicardiGains) -> jax.Array:
    """Aicardi et al. 1995: e = rho, theta = atan2(-x2, -x1), a = wrap(theta - x3),
    u_1 = g e cos a, u_2 = k a + g cos(a) sinc(a) (a + h theta) (docs/math.md section 6)."""
    e = jnp.hypot(x[0], x[1])
    theta = jnp.arctan2(-x[1], -x[0])
    a = wrap(theta - x[2])
    sinc = jnp.sinc(a / jnp.pi)
    return jnp.stack(
        [gains.g * e * jnp.cos(a), gains.k * a + gains.g * jnp.cos(a) * sinc * (a + gains.h * theta)]
    )


def check_gradient_gains(gamma: float, k1: float, k2: float, omega: float, softening: float = 0.0) -> None:
    """Validate at the boundary; messages name the field and the allowed range."""
    for name, value in (("gamma", gamma), ("k1", k1), ("k2", k2), ("omega", omega)):
        if not (jnp.isfinite(value) and value > 0):
            raise InputError(f"{name} must be a finite number > 0, got {value}")
    check_k1_k2(k1, k2)
    check_softening(softening)

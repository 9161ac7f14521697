"""The stop rule (docs/math.md section 2, "Stopping"): when the controller stops and how it brings
the robot to rest, so that the robot's true pose ends within the tolerance whether its wheels
follow a command at once or need time to. The simulator and the robot node both call these
functions with the same :class:`lyapopt.stoprule.StopRule` (deceleration a, margins, latency
allowance, floor).

With a deceleration a, at every update with the pose x the law uses:

    approach  the law's command is slowed (time scaling) so that the faster wheel is within
              sqrt(2 a D) + floor, D = |x1, x2| + (d/2) |x3| the wheel travel left to the goal
              pose: the robot arrives at a speed it can stop from
    believed  the wheel speeds w of a robot whose wheels follow the published commands at a
              (the slowest the rule allows for): w' = w + clip(wheels(u) - w, -a h, a h); where
              the controller's profile has wheel dynamics, through them instead
              (controllers.robot.follow)
    stop      at a fresh pose (between poses the estimate drifts by what the profile does not
              model), when the resting poses from x with the believed motion, braking at a,
              without and with the latency allowance, are within the tolerance shrunk by the margins
    brake     from then on the command follows the believed motion down: each update it shrinks
              along itself so that the faster wheel is a h slower, until zero; zero for good after

A wheel that can follow a command at a or faster follows the ramp, so the resting pose does not
depend on how fast the wheels really are. A wheel that lags its command with the time constant
tau runs on by tau times its speed whatever the ramp (the integral of a first-order lag's output
is the input's plus tau times the initial speed): the resting pose adds the arc tau (v, omega).
Without a deceleration (``IMMEDIATE``) the rule is the published one: u = 0 as soon as x is
within the tolerance.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from lyapopt.stoprule import StopRule

from .laws import nearest_turn, reached
from .profiles import RobotProfile
from .robot import follow, from_wheels, has_dynamics, rate_limited, to_wheels, unicycle_step, wheel_speed


def approach_scale(u: jax.Array, x: jax.Array, rule: StopRule, separation: float) -> jax.Array:
    """s >= 1 such that u / s keeps the faster wheel within the approach limit
    sqrt(2 a D) + floor at the pose x, D = |x1, x2| + (d/2) |x3 mod 2 pi| the wheel travel left to
    the goal pose (1 without a deceleration)."""
    if rule.deceleration is None:
        return jnp.ones_like(u[0])
    travel = jnp.hypot(x[0], x[1]) + 0.5 * separation * jnp.abs(nearest_turn(x[2]))
    limit = jnp.sqrt(2.0 * rule.deceleration * travel) + rule.floor
    return jnp.maximum(wheel_speed(u, separation) / limit, 1.0)


def believed_wheels(wheels: jax.Array, u: jax.Array, rule: StopRule, profile: RobotProfile, h: float) -> jax.Array:
    """The believed wheel speeds (right, left) one period h after ``wheels`` under the published
    command u: through the wheel dynamics of ``profile`` (the controller's) where it has them,
    else each moving toward u's by at most a h (u's own without a deceleration)."""
    target = jnp.stack(to_wheels(u, profile.separation))
    if has_dynamics(profile):
        return follow(wheels, target, profile, h)
    if rule.deceleration is None:
        return target
    return rate_limited(wheels, target, rule.deceleration, rule.deceleration, h)


def believed_motion(wheels: jax.Array, separation: float) -> jax.Array:
    """(v, omega) of the believed wheel speeds."""
    return from_wheels(wheels[0], wheels[1], separation)


def braking_distance(u: jax.Array, rule: StopRule, separation: float) -> jax.Array:
    """(the arc length v T / 2, the turn omega T / 2) of the braking ramp from u, T = the faster
    wheel's speed / a: for a straight run the distance v^2 / (2 a). Zero without a deceleration."""
    if rule.deceleration is None:
        return jnp.zeros_like(u)
    return u * (0.5 * wheel_speed(u, separation) / rule.deceleration)


def resting_pose(
    x: jax.Array, u: jax.Array, rule: StopRule, separation: float, latency: float = 0.0, lag: float = 0.0
) -> jax.Array:
    """Where the robot at x moving with u comes to rest if it runs on with u for ``latency`` s
    and then follows the braking ramp with wheels that lag it by the time constant ``lag`` (an
    arc of constant curvature: the ramp's, plus lag (v, omega)); x (3,) or (3, B)."""
    if latency > 0:
        x = unicycle_step(x, u, latency)
    if rule.deceleration is None:
        return x
    return unicycle_step(x, braking_distance(u, rule, separation) + lag * u, 1.0)


def stop_due(
    x: jax.Array,
    u: jax.Array,
    fresh: jax.Array,
    rule: StopRule,
    tol_position: float,
    tol_heading: float,
    separation: float,
    lag: float = 0.0,
) -> jax.Array:
    """Whether the controller stops at this update: with a deceleration, at a fresh pose, when the
    resting poses from x with the believed motion u (wheels lagging by ``lag`` s), without and
    with the rule's latency, are within the shrunk tolerance; without one, when x is within the
    tolerance."""
    if rule.immediate:
        return reached(x, tol_position, tol_heading)
    tol_p, tol_h = tol_position - rule.margin, tol_heading - rule.heading_margin
    inside = reached(resting_pose(x, u, rule, separation, lag=lag), tol_p, tol_h)
    if rule.latency > 0:
        inside = inside & reached(resting_pose(x, u, rule, separation, rule.latency, lag), tol_p, tol_h)
    return inside & fresh


def stop_and_approach(
    x: jax.Array,
    u_law: jax.Array,
    u: jax.Array,
    fresh: jax.Array,
    rule: StopRule,
    tol_position: float,
    tol_heading: float,
    separation: float,
    lag: float = 0.0,
) -> tuple[jax.Array, jax.Array]:
    """(``stop_due(x, u, fresh, ...)``, ``approach_scale(u_law, x, ...)``) of one update, the law's
    command u_law and the believed motion u, evaluated only where some run (of a batch) is near
    enough to the goal for either to matter: elsewhere they are False and 1 exactly (the resting
    poses lie within the path still to go of x, and the approach limit binds only within
    (w(u_law) - floor)^2 / (2 a) of the goal), so the far runs cost no trigonometry."""
    if rule.immediate:
        return reached(x, tol_position, tol_heading), approach_scale(u_law, x, rule, separation)
    to_go = jnp.abs(braking_distance(u, rule, separation)[0]) + jnp.abs(u[0]) * (rule.latency + lag)
    reach = tol_position - rule.margin + to_go
    zone = jnp.maximum(wheel_speed(u_law, separation) - rule.floor, 0.0) ** 2 / (2.0 * rule.deceleration)
    r2 = x[0] ** 2 + x[1] ** 2
    near = (fresh & (r2 <= reach**2)) | (r2 < zone**2)

    def exact(_):
        return (
            stop_due(x, u, fresh, rule, tol_position, tol_heading, separation, lag),
            approach_scale(u_law, x, rule, separation),
        )

    def far(_):
        return jnp.zeros_like(near), jnp.ones_like(r2)

    return jax.lax.cond(jnp.any(near), exact, far, None)


def braking_command(u: jax.Array, rule: StopRule, separation: float, h: float) -> jax.Array:
    """The command of the braking ramp one period h after the believed motion u: u scaled so that
    the faster wheel is a h slower, zero once it would pass zero (at once without a deceleration)."""
    if rule.deceleration is None:
        return jnp.zeros_like(u)
    w = wheel_speed(u, separation)
    step = rule.deceleration * h
    return u * jnp.where(w > step, 1.0 - step / jnp.where(w > 0, w, 1.0), 0.0)

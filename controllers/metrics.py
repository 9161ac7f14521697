"""The closed-loop metrics (docs/math.md section 2, "Metrics"): one reducer over blocks of
controller updates, in JAX for the simulator (``xp=jax.numpy``, inside its compiled loop) and in
NumPy for the MuJoCo plant's loop (``xp=numpy``, a block of one update). Each update brings the
applied motion u (2, B) and a flag word per run (the ``SATURATED`` ... ``MOVED`` bits below); the
tally carries what the metrics need; :func:`final_metrics` turns it into :class:`Metrics`.

Trial logs (``controllers.field.trial``) integrate each logged command over its own, uneven,
duration instead; a test holds their metrics to the simulator's on the same updates (1e-9)."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from .laws import nearest_turn

# the flag word of one update of one run
SATURATED = 1  # saturation changed the command (counted while running)
RUNNING = 2  # the controller has not stopped
NEWLY_STOPPED = 4  # it stops at this update
INSIDE = 8  # the true pose is within the tolerance at the update's start
MOVED = 16  # the robot moved during the update


class Metrics(NamedTuple):
    """Per run. t_conv: the time from which the true pose is within the tolerance for good, the run
    having stopped there (inf if it ends outside or never stops), s. t_stop: the controller's stop
    decision (inf if never), s. t_rest: the time the robot comes to rest after the stop (the end of
    its last motion), s. final_error: true distance to the goal at the end (at rest once stopped:
    after the commands in flight and the wheels' run-down), m; final_heading: |x3| at the end
    modulo whole turns, rad. path_length: integral of |u_1|, m. effort: integral of u_1^2 + u_2^2.
    chattering: total variation of the applied u_1 per second of motion, m/s^2. max_u1, max_u2:
    largest applied |u|. saturated_fraction: share of the updates before the stop where
    saturation changed the command."""

    t_conv: jax.Array
    t_stop: jax.Array
    t_rest: jax.Array
    final_error: jax.Array
    final_heading: jax.Array
    path_length: jax.Array
    effort: jax.Array
    chattering: jax.Array
    max_u1: jax.Array
    max_u2: jax.Array
    saturated_fraction: jax.Array


class Tally(NamedTuple):
    """What the metrics carry between blocks; batch last."""

    t_stop: Any
    t_in: Any  # (B,) since when the true pose has been within the tolerance (inf: outside)
    t_rest: Any  # (B,) the end of the last update in which the robot moved
    path: Any
    effort: Any
    tv: Any
    u_prev: Any  # (2, B)
    max_u: Any  # (2, B)
    saturated: Any  # (B,) int32
    active: Any  # (B,) int32


def initial_tally(batch: int, dtype: Any, u_dtype: Any, xp: Any = jnp) -> Tally:
    """The tally before the first update: times inf, sums 0 (in ``dtype``; the last command in
    ``u_dtype``, the controller's)."""
    zero = xp.zeros((batch,), dtype)
    return Tally(
        t_stop=xp.full((batch,), xp.inf, dtype),
        t_in=xp.full((batch,), xp.inf, dtype),
        t_rest=zero,
        path=zero,
        effort=zero,
        tv=zero,
        u_prev=xp.zeros((2, batch), u_dtype),
        max_u=xp.zeros((2, batch), dtype),
        saturated=xp.zeros((batch,), xp.int32),
        active=xp.zeros((batch,), xp.int32),
    )


def reduce_block(m: Tally, k0, h, u, flags, xp: Any = jnp) -> Tally:
    """The tally after a block of n updates, each h long, the first the k0-th (an integer): u
    (n, 2, B) applied, flags (n, B). Update k is at k h, one rounding whatever the compiler does
    (a sum t0 + j h may become one fused multiply-add in one program and not in another)."""
    newly = (flags & NEWLY_STOPPED) > 0
    first_hit = xp.argmax(newly, axis=0)
    u1 = u[:, 0]
    n_block = flags.shape[0]
    # the last update of the block at which the true pose was outside (the robot moved), if any
    outside, moved = (flags & INSIDE) == 0, (flags & MOVED) > 0
    last_out = n_block - 1 - xp.argmax(outside[::-1], axis=0)
    last_moved = n_block - 1 - xp.argmax(moved[::-1], axis=0)
    t_in = xp.where(
        xp.any(outside, axis=0),
        xp.where(outside[-1], xp.inf, (k0 + last_out + 1) * h),
        xp.minimum(m.t_in, k0 * h),
    )
    return Tally(
        t_stop=xp.where(xp.any(newly, axis=0), (k0 + first_hit) * h, m.t_stop),
        t_in=t_in,
        t_rest=xp.where(xp.any(moved, axis=0), (k0 + last_moved + 1) * h, m.t_rest),
        path=m.path + xp.sum(xp.abs(u1), axis=0) * h,
        effort=m.effort + xp.sum(u[:, 0] ** 2 + u[:, 1] ** 2, axis=0) * h,
        tv=m.tv + xp.abs(u1[0] - m.u_prev[0]) + xp.sum(xp.abs(xp.diff(u1, axis=0)), axis=0),
        u_prev=u[-1],
        max_u=xp.maximum(m.max_u, xp.max(xp.abs(u), axis=0)),
        saturated=m.saturated + xp.sum((flags & SATURATED) > 0, axis=0, dtype=xp.int32),
        active=m.active + xp.sum((flags & RUNNING) > 0, axis=0, dtype=xp.int32),
    )


def final_metrics(m: Tally, x, done, converged, h, xp: Any = jnp) -> Metrics:
    """The metrics at the end: x (3, B) the true state, ``done`` whether each run stopped,
    ``converged`` whether its t_in counts as t_conv (the simulator: stopped and within the
    tolerance; the MuJoCo plant: within it at the end)."""
    active_time = xp.maximum(m.active * h, h)
    heading = nearest_turn(x[2], xp)
    return Metrics(
        t_conv=xp.where(converged, m.t_in, xp.inf),
        t_stop=m.t_stop,
        t_rest=xp.where(done, m.t_rest, xp.inf),
        final_error=xp.hypot(x[0], x[1]),
        final_heading=xp.abs(heading),
        path_length=m.path,
        effort=m.effort,
        chattering=m.tv / active_time,
        max_u1=m.max_u[0],
        max_u2=m.max_u[1],
        saturated_fraction=m.saturated.astype(x.dtype) / xp.maximum(m.active, 1).astype(x.dtype),
    )

"""The flow time T[V]: how long the saturated gradient flow of V takes from a start set to the
goal's tolerance under a controller's gains and limits (docs/flow-time.md).

J_X (docs/math.md section 3) measures the *direction* of the gradient flow, how much of it the
unicycle cannot follow directly; it says nothing of its speed. The flow time measures the speed
the closed loop can reach along that flow. The law of docs/math.md section 2 averages to the flow
x' = -gamma grad V; with time scaling its own time tau runs 1 / s times as fast as the clock while
its command exceeds the limits by s >= 1 (:func:`lyapopt.oscillation.limit_excess`). Over one
period of the oscillation the clock therefore advances s_bar(x) times the law's time, with

    s_bar(x) = (1 / 2 pi) Integral_0^{2 pi} s(a(x) + A(x) (cos th, sin th)) dth,

a the bracket coefficients and A the oscillation amplitudes at x. Along the flow, in the variable
m = log V (which falls at the rate gamma ||grad V||^2 / V),

    dx/dm = V grad V / ||grad V||^2,     dt/dm = -s_bar(x) V / (gamma ||grad V||^2),

and T(x0) is the clock time from m = log V(x0) down to log c_tol, c_tol the largest level of V
whose sublevel set lies inside the tolerance set {x1^2 + x2^2 <= tol_p^2, |x3| <= tol_h}. gamma
and the scale of V enter only as gamma V. Where the limits never bind T is the plain flow's time,
proportional to 1 / gamma; once they bind, the drive part of the command (proportional to gamma)
is scaled back to them, the oscillation (proportional to sqrt(gamma)) only partly.

Beside T, the same pass measures how far the law is from the regime the averaging assumes: the
heading swing 2 A_2 / omega (A_2 the u_2 amplitude, docs/math.md section 2), the peak-to-peak
turn of the heading in one period of the law's own time, averaged over the flow in m. The flow
x' = -gamma grad V is what the closed loop averages to only while that swing is small (well
under 1 rad); at several radians the robot turns round within a period and the closed loop
follows something else.

Unicycle only (the bracket coefficients are the unicycle's). A pure function of arrays: jit,
vmap and grad apply (``lyapopt.optimize`` minimises it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .errors import InputError
from .oscillation import (
    GradientGains,
    bracket_coefficients,
    limit_excess,
    oscillation_amplitudes,
)
from .validate import number_in

ParamV = Callable[[Any, jax.Array], jax.Array]

STEPS = 64  # RK4 steps in log V from the start to the tolerance level
PHASES = 32  # points of the period average s_bar (the midpoint rule, exact for the constant part)


class Limits(NamedTuple):
    """The controller's limits: the box (m/s, rad/s), the wheel limit (m/s; None: no diamond) and
    the wheel separation (m)."""

    max_linear: float
    max_angular: float
    wheel_limit: float | None
    separation: float


class Tolerance(NamedTuple):
    """The stopping rule's tolerances (docs/math.md section 5): position (m) and heading (rad)."""

    position: float
    heading: float


def check_limits(limits: Limits) -> None:
    """Each limit a finite number > 0 (the wheel limit may be absent), named in the error."""
    for name in ("max_linear", "max_angular", "wheel_limit", "separation"):
        value = getattr(limits, name)
        if value is not None or name != "wheel_limit":
            number_in(value, f"flow time: {name}", 0.0, open_lo=True)


def period_time_scale(a: jax.Array, gains: GradientGains, limits: Limits, phases: int = PHASES) -> jax.Array:
    """s_bar at one state: the mean over one oscillation period of the limit excess of the law's
    command (module docstring); a = (a_1, a_2, a_12)."""
    return _period_mean_excess(a, oscillation_amplitudes(a, gains), limits, phases)


def _period_mean_excess(a: jax.Array, amplitudes: jax.Array, limits: Limits, phases: int) -> jax.Array:
    th = (jnp.arange(phases) + 0.5) * (2.0 * jnp.pi / phases)
    u = a[:2, None] + amplitudes[:, None] * jnp.stack([jnp.cos(th), jnp.sin(th)])
    return jnp.mean(limit_excess(u, limits.max_linear, limits.max_angular, limits.wheel_limit, limits.separation))


def tolerance_points(tol: Tolerance, around: int = 16) -> np.ndarray:
    """Points of the tolerance set's boundary: its side (|p| = tol_p at headings -tol_h, 0, tol_h)
    and its two caps (|x3| = tol_h at |p| = 0, tol_p / 2, tol_p); shape (N, 3)."""
    ang = np.linspace(0.0, 2.0 * np.pi, around, endpoint=False)
    rows = []
    for r, headings in ((tol.position, (-tol.heading, 0.0, tol.heading)), (0.5 * tol.position, (-tol.heading, tol.heading))):
        for h in headings:
            rows += [(r * math.cos(a), r * math.sin(a), h) for a in ang]
    rows += [(0.0, 0.0, -tol.heading), (0.0, 0.0, tol.heading)]
    return np.asarray(rows)


class FlowTime(NamedTuple):
    """T (s) and the mean heading swing (rad) along the flow (module docstring)."""

    time: jax.Array
    swing: jax.Array


def heading_swing(a: jax.Array, gains: GradientGains) -> jax.Array:
    """2 A_2 / omega: the peak-to-peak turn of the heading over one period of the law's time (rad)."""
    return _swing(oscillation_amplitudes(a, gains), gains)


def _swing(amplitudes: jax.Array, gains: GradientGains) -> jax.Array:
    return 2.0 * amplitudes[1] / gains.omega


def _flow_time_from(V: ParamV, params, x0, log_tol, gains, limits, steps: int, phases: int) -> FlowTime:
    """T(x0) and the mean heading swing along the flow from one start x0 (3,) down to the level
    log_tol of log V (module docstring)."""
    grad_v = jax.grad(V, argnums=1)

    def rates(x):
        v, p = V(params, x), grad_v(params, x)
        pn2 = jnp.maximum(p @ p, jnp.finfo(x.dtype).tiny)
        a = bracket_coefficients(p, x, gains.gamma)
        amp = oscillation_amplitudes(a, gains)
        s = _period_mean_excess(a, amp, limits, phases)
        rate = jnp.stack([s * v / (gains.gamma * pn2), _swing(amp, gains)])  # -dt/dm, heading swing
        return v * p / pn2, rate  # dx/dm

    log_v0 = jnp.log(V(params, x0))
    dm = jnp.minimum(log_tol - log_v0, 0.0) / steps  # < 0; 0 where the start is inside already

    def step(x, _):
        k1, c1 = rates(x)
        k2, c2 = rates(x + 0.5 * dm * k1)
        k3, c3 = rates(x + 0.5 * dm * k2)
        k4, c4 = rates(x + dm * k3)
        return x + dm / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), -dm / 6.0 * (c1 + 2 * c2 + 2 * c3 + c4)

    _, parts = jax.lax.scan(step, x0, None, length=steps)
    total = jnp.sum(parts, axis=0)
    span = jnp.maximum(-dm * steps, jnp.finfo(x0.dtype).tiny)  # the swing's mean over m; 0 if no span
    return FlowTime(total[0], total[1] / span)


def flow_time(
    V: ParamV,
    params: Any,
    starts: jax.Array,
    gains: GradientGains,
    limits: Limits,
    tol: Tolerance,
    steps: int = STEPS,
    phases: int = PHASES,
) -> FlowTime:
    """:class:`FlowTime` for every start, each of shape (S,) for starts (S, 3) (module docstring);
    differentiable in params, jit and vmap apply."""
    starts = jnp.asarray(starts)
    edge = jnp.asarray(tolerance_points(tol), starts.dtype)
    log_tol = jnp.log(jnp.min(jax.vmap(lambda x: V(params, x))(edge)))  # c_tol, the same for every start
    return jax.vmap(lambda x0: _flow_time_from(V, params, x0, log_tol, gains, limits, steps, phases))(starts)


TRAIN_STEPS, TRAIN_PHASES = 32, 16  # the search's cheaper pass: T within 0.3 % of the full one (tested)


@dataclass(frozen=True, eq=False)
class FlowSetting:
    """What the flow time of a V depends on besides V: the law's gains, the controller's limits and
    tolerances (:func:`flow_setting`) and the start set."""

    gains: GradientGains
    limits: Limits
    tol: Tolerance
    starts: np.ndarray  # (S, 3)

    def times(self, V: ParamV, params: Any, steps: int = STEPS, phases: int = PHASES) -> FlowTime:
        return flow_time(V, params, jnp.asarray(self.starts), self.gains, self.limits, self.tol, steps, phases)

    def summary(self, V: ParamV, params: Any) -> dict[str, float]:
        """The V file's ``flow_time`` object: mean, median and worst T over the starts (s) and the
        median heading swing (rad), with the full pass."""
        ft = jax.jit(lambda prm: self.times(V, prm))(params)
        t, sw = np.asarray(ft.time), np.asarray(ft.swing)
        if not (np.isfinite(t).all() and np.isfinite(sw).all()):
            raise FloatingPointError("the flow time is not finite: check that V is finite and differentiable")
        return {
            "mean": float(t.mean()),
            "median": float(np.median(t)),
            "worst": float(t.max()),
            "swing_median": float(np.median(sw)),
            "starts": int(len(t)),
        }


def flow_setting(gains: GradientGains, tol: Tolerance, starts: np.ndarray, limits: Limits) -> FlowSetting:
    """The FlowSetting of the gradient law's ``gains`` and tolerances ``tol`` under ``limits``
    (those of the profile the controller saturates with) from ``starts`` (S, 3), checked;
    ``controllers.spec.ControllerSpec.flow_setting`` gives it for a V file's controller."""
    check_limits(limits)
    starts = np.asarray(starts, dtype=float)
    if starts.ndim != 2 or starts.shape[1] != 3 or len(starts) == 0:
        raise InputError(f"flow time: the start set must have shape (S, 3) with S >= 1, got {starts.shape}")
    gains = GradientGains(*(float(g) for g in gains))
    return FlowSetting(gains, limits, Tolerance(float(tol[0]), float(tol[1])), starts)

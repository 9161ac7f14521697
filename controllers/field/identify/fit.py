"""The least-squares fit of a profile's fields to a recording (docs/identify.md, "The fit"): the
chosen fields are fitted to the window residuals (each window shifted by the offset that fits it
best, docs/identify.md "Windows") by ``scipy.optimize.least_squares`` (trust-region reflective,
bounds from the profile's ranges, Jacobian by ``jax.jacfwd``), from the best of a coarse scan of
the least convex directions; the replays of whole profiles through the compiled model.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Any, NamedTuple

import numpy as np

from lyapopt.errors import InputError

from ...laws import wrap
from ...profiles import _RANGES, RobotProfile
from ...robot import wheel_speed
from .replay import FITTABLE, LOG_FIELDS, Problem, _value, make_replay, window_anchors

ACCELERATION_LOG10 = (-2.0, 4.0)  # the fit works on log10 of the acceleration, in this range
RESTART_GAIN = 1e-3  # the latency scan restarts the solver where it is this much (relatively) lower


def parse_fields(text: str) -> tuple[str, ...]:
    """--fit: a comma-separated subset of FIELDS."""
    names = tuple(f.strip() for f in text.split(",") if f.strip())
    bad = [f for f in names if f not in FITTABLE]
    if bad or not names:
        raise InputError(f"--fit: unknown field {bad[0]!r}; use a comma-separated subset of {','.join(FITTABLE)}" if bad else f"--fit: name at least one of {','.join(FITTABLE)}")
    if len(set(names)) != len(names):
        raise InputError(f"--fit: a field is named twice in {text!r}")
    return names


def _bounds(field: str, profile: RobotProfile) -> tuple[float, float]:
    lo, hi = next((lo, hi) for name, lo, hi, _, _ in _RANGES if name == field)
    if field == "wheel_limit":
        lo = max(lo, profile.wheel_quantum, 1e-4)
    if field in LOG_FIELDS:
        return ACCELERATION_LOG10 if field != "angular_acceleration" else (-1.0, 5.0)
    if field == "wheel_time_constant":
        return 1e-3, 2.0  # below a replay step (4 ms) a lag is no lag; smaller bounds overflow its gradient
    return (max(lo, 1e-6) if field != "command_latency" else lo), hi


def _start(field: str, profile: RobotProfile) -> float:
    v = getattr(profile, field)
    if field in LOG_FIELDS:
        return math.log10(LOG_FIELDS[field] if v is None else v)
    if field == "wheel_time_constant":
        return max(float(v), 0.02)
    if field == "wheel_limit" and v is None:
        return profile.max_linear + 0.5 * profile.separation * profile.max_angular
    return float(v)


def _scanned_start(prob: Problem, base: RobotProfile, fields, cost, lo, hi) -> np.ndarray:
    """The fit's start: the base's values, with the latency, the acceleration (the least convex
    directions, and confounded: both delay the response) and the wheel limit the best of a coarse
    scan of ``cost``."""
    theta0 = np.clip(np.array([_start(f, base) for f in fields]), lo, hi)
    grid = {
        "command_latency": np.arange(0.0, min(hi[fields.index("command_latency")], 0.3) + 1e-9, 0.02)
        if "command_latency" in fields
        else None,
        "wheel_acceleration": np.log10([0.5, 1.0, 2.0, 4.0, 10.0, 100.0]) if "wheel_acceleration" in fields else None,
        # a limit above every commanded wheel speed has no gradient: scan below the largest one
        "wheel_limit": np.unique(
            [
                theta0[fields.index("wheel_limit")],
                *(np.array([0.6, 0.7, 0.8, 0.9]) * float(np.max(wheel_speed(prob.u.T, base.separation)))),
            ]
        )
        if "wheel_limit" in fields
        else None,
    }
    axes = [(fields.index(f), g) for f, g in grid.items() if g is not None]
    if not axes:
        return theta0
    best = (math.inf, theta0)
    for combo in itertools.product(*(g for _, g in axes)):
        th = theta0.copy()
        for (i, _), value in zip(axes, combo):
            th[i] = np.clip(value, lo[i], hi[i])
        best = min(best, (cost(th), th), key=lambda b: b[0])
    return best[1]


def _least_squares(res, jac, theta0, lo, hi, fields, max_nfev: int):
    """scipy's trust-region least squares from theta0; (solution, evaluations). The replay is
    continuous in the latency but only piecewise smooth (the clamps switch as commands move), so
    the trust region can stall at a kink: restart from the best of a fine latency scan around the
    solution while that is markedly (RESTART_GAIN) lower."""
    from scipy.optimize import least_squares

    def finite_jac(t):
        J = np.asarray(jac(t))
        if not np.all(np.isfinite(J)):
            values = ", ".join(f"{f} {_value(f, v):.4g}" for f, v in zip(fields, t))
            raise FloatingPointError(
                f"identify: the fit's Jacobian is not finite at {values}; fit fewer fields (--fit)"
            )
        return J

    def solve(th):
        return least_squares(
            lambda t: np.asarray(res(t)),
            th,
            jac=finite_jac,
            bounds=(lo, hi),
            x_scale="jac",
            method="trf",
            xtol=1e-12,
            ftol=1e-12,
            max_nfev=max_nfev,
        )

    sol = solve(theta0)
    nfev = sol.nfev
    for _ in range(4 if "command_latency" in fields else 0):
        i = fields.index("command_latency")
        best = (2 * sol.cost, sol.x)
        for d in np.arange(-0.02, 0.0201, 0.002):
            th = sol.x.copy()
            th[i] = np.clip(th[i] + d, lo[i], hi[i])
            best = min(best, (0.5 * float(np.sum(np.asarray(res(th)) ** 2)), th), key=lambda b: b[0])
        if best[0] >= sol.cost * (1 - RESTART_GAIN):
            break  # no latency nearby does markedly better with the rest held: a minimum
        again = solve(best[1])
        nfev += again.nfev
        if again.cost >= sol.cost * (1 - 1e-6):
            break
        sol = again
    return sol, nfev


class Model(NamedTuple):
    """The replay of a recording with ``fields`` free, compiled once: residuals(theta, row
    weights) and their Jacobian over all of ``fields`` (theta: the accelerations as log10), the
    window of each residual row, the replay itself and each field's bounds."""

    fields: tuple[str, ...]
    res: Any
    jac: Any
    groups: np.ndarray
    replay: Any
    lo: np.ndarray
    hi: np.ndarray
    counted: int  # residual rows 0..counted-1 and counted..2 counted-1: x and y of the poses
    base: RobotProfile | None = None  # the profile whose other fields the replay holds


def model(prob: Problem, base: RobotProfile, fields: tuple[str, ...], heading_weight: float) -> Model:
    import jax
    import jax.numpy as jnp

    replay, warr, _ = make_replay(prob, base, fields)
    counted = warr["counted"]
    if not counted.any():
        raise InputError("the recording has no pose after the first one: nothing to compare")
    pose = jnp.asarray(prob.pose[counted])
    anchors = window_anchors(prob)
    g = len(anchors)
    window = np.searchsorted(prob.tau[anchors], prob.tau[counted], side="right") - 1
    groups = np.concatenate([window, window, window, np.arange(g), np.arange(g)])
    # each window's start is a recorded pose, as noisy as any other: the window's predictions are
    # shifted by the offset that fits its poses and its start best (variable projection), and the
    # offset at the start is a residual too
    shrink = jnp.asarray(1.0 / (np.bincount(window, minlength=g) + 1.0))
    window_j = jnp.asarray(window)

    def residuals(theta, weights):
        d = replay(theta)[0][counted] - pose
        off = -jnp.zeros((g, 2)).at[window_j].add(d[:, :2]) * shrink[:, None]
        dp = d[:, :2] + off[window_j]
        return weights * jnp.concatenate([dp[:, 0], dp[:, 1], heading_weight * wrap(d[:, 2]), off[:, 0], off[:, 1]])

    lo, hi = (np.array(b, float) for b in zip(*(_bounds(f, base) for f in fields))) if fields else (np.zeros(0), np.zeros(0))
    return Model(
        tuple(fields), jax.jit(residuals), jax.jit(jax.jacfwd(residuals)), groups, replay, lo, hi, int(counted.sum()), base
    )


class Solved(NamedTuple):
    """One fit of the ``fields`` of a model (the model's other fields held at ``theta_all``):
    theta, the residuals r and Jacobian J (those fields' columns) at it, and the window of each
    residual row (``groups``); ``res``/``jac`` (theta, row weights) on these fields alone."""

    fields: tuple[str, ...]
    theta: np.ndarray
    theta_all: np.ndarray
    values: dict[str, float]
    r: np.ndarray
    J: np.ndarray
    groups: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    nfev: int
    status: int
    message: str
    res: Any
    jac: Any


def theta_of(profile: RobotProfile, fields: tuple[str, ...]) -> np.ndarray | None:
    """The model's theta that replays ``profile`` exactly, None where a field cannot be one
    (an unlimited acceleration, no wheel limit, a lag below its fitted range)."""
    theta = []
    for f in fields:
        v = getattr(profile, f)
        if v is None or (f == "wheel_time_constant" and not v >= _bounds(f, profile)[0]):
            return None
        theta.append(math.log10(v) if f in LOG_FIELDS else float(v))
    return np.array(theta, float)


def solve(
    prob: Problem, m: Model, base: RobotProfile, free: tuple[str, ...], held: np.ndarray, max_nfev: int
) -> Solved:
    """Fit the ``free`` fields of the model, the others at ``held`` (theta of all the model's
    fields): a coarse scan for the start, then trust-region least squares (:func:`_least_squares`)."""
    idx = np.array([m.fields.index(f) for f in free], int)
    ones = np.ones(m.groups.size)

    def full(t):
        th = np.array(held, float)
        th[idx] = t
        return th

    def res_w(t, w):
        return m.res(full(t), w)

    def jac_w(t, w):
        return np.asarray(m.jac(full(t), w))[:, idx]

    def res(t):
        return res_w(t, ones)

    def jac(t):
        return jac_w(t, ones)

    lo, hi = m.lo[idx], m.hi[idx]
    theta0 = _scanned_start(prob, base, free, lambda th: float(np.sum(np.asarray(res(th)) ** 2)), lo, hi)
    sol, nfev = _least_squares(res, jac, theta0, lo, hi, free, max_nfev)
    theta = sol.x
    values = {f: float(_value(f, theta[i])) for i, f in enumerate(free)}
    return Solved(
        tuple(free), theta, full(theta), values, np.asarray(res(theta)), np.asarray(jac(theta)), m.groups, lo, hi,
        int(nfev), int(sol.status), str(sol.message), res_w, jac_w,
    )  # fmt: skip


def _quantum_cell(base: RobotProfile, values: dict[str, float]) -> dict[str, float]:
    """A wheel limit fitted on a profile with a wheel quantum is known to one quantum only (every
    limit in [N q, (N + 1) q) clamps the same): the centre of its cell."""
    q = base.wheel_quantum
    if "wheel_limit" not in values or q <= 0:
        return values
    return {**values, "wheel_limit": (math.floor(values["wheel_limit"] / q) + 0.5) * q}


def _unlimited_theta(prob: Problem, m: Model, profile: RobotProfile) -> np.ndarray | None:
    """theta of ``profile`` with a limit of None at the top of its fitted range, where that acts
    alike: a wheel limit above every commanded wheel speed (exact), an acceleration at 1e4 m/s^2
    (a ramp of 0.1 ms); None where a field cannot be one. For choosing among candidates only."""
    wheel = float(np.max(wheel_speed(prob.u.T, profile.separation)))
    theta = []
    for i, f in enumerate(m.fields):
        v = getattr(profile, f)
        if v is None and (f in LOG_FIELDS or (f == "wheel_limit" and m.hi[i] > wheel)):
            theta.append(m.hi[i])
        elif v is None or (f == "wheel_time_constant" and not v >= _bounds(f, profile)[0]):
            return None
        else:
            theta.append(math.log10(v) if f in LOG_FIELDS else float(v))
    return np.array(theta, float)


def _replayed(prob: Problem, m: Model, profile: RobotProfile, approximate: bool = False):
    """The replay (windows, whole, v) of ``profile``: through the model where its fields can be
    theta (no recompilation; with ``approximate`` also a limit of None, :func:`_unlimited_theta`),
    else through a replay of its own."""
    theta = _unlimited_theta(prob, m, profile) if approximate else theta_of(profile, m.fields)
    held = m.base is None or all(
        getattr(profile, f.name) == getattr(m.base, f.name)
        for f in dataclasses.fields(profile)
        if f.name not in m.fields and f.name != "name"
    )
    if theta is not None and held:
        return (np.asarray(a) for a in m.replay(theta))
    return (np.asarray(a) for a in make_replay(prob, profile, ())[0](np.zeros(0)))

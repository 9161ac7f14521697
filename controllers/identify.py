"""Fitting a robot profile to a recorded run (docs/identify.md): the recorded command stream is
replayed open loop through a profile (``controllers.robot.drive``, exact ``unicycle_step``) and
the predicted poses are compared with the recorded ones, over the whole recording from its
first pose and over re-anchored windows (each restarted from the recorded pose at its start).
The chosen fields are fitted to the window residuals by ``scipy.optimize.least_squares``
(trust-region reflective, bounds from the profile's ranges, Jacobian by ``jax.jacfwd``).

Replay model: each command holds from its stamp to the next one (zero-order hold); the command
latency shifts the whole stream later. The replay advances in steps of ``step`` s; a step's
command is the mean of the shifted hold over the step (the hold's running integral, linearly
interpolated in time), so that the residuals are continuous in the latency. The driver's
truncation is applied to each recorded command before the shift (it acts on each command as
received, so this is exact); the rest of the profile (wheel clamp, quantum, dead zone,
acceleration, scales) is ``drive`` itself, carrying the wheel speeds from step to step.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import types
from typing import Any, NamedTuple

import numpy as np

from lyapopt.errors import InputError

from .laws import wrap
from .profiles import _RANGES, RobotProfile
from .recordings import Recording
from .robot import wheel_speed

FIELDS = ("command_latency", "wheel_limit", "wheel_acceleration", "linear_scale", "angular_scale")
# the other wheel dynamics (docs/robot-profile.md, "Wheel dynamics"), fitted when named by --fit
DYNAMICS = ("linear_acceleration", "linear_deceleration", "angular_acceleration", "wheel_time_constant")
FITTABLE = FIELDS + DYNAMICS
# the accelerations are fitted as log10 (m/s^2 or rad/s^2), from 10 (100 angular) when unlimited
LOG_FIELDS = {"wheel_acceleration": 10.0, "linear_acceleration": 10.0, "linear_deceleration": 10.0,
              "angular_acceleration": 100.0}  # fmt: skip
ACCELERATION_LOG10 = (-2.0, 4.0)  # the fit works on log10 of the acceleration, in this range
STILL_SPEED = 0.005  # m/s: a recorded robot slower than this (and STILL_TURN) does not move
STILL_TURN = 0.02  # rad/s
ZERO_COMMAND = 1e-3  # |u1| m/s or |u2| rad/s at or above this is a non-zero command


class Problem(NamedTuple):
    """A recording prepared for replay: times in s from ``t_ref_ns``."""

    t_ref_ns: int
    h: float
    t0: float  # grid start
    n: int  # grid steps
    t_cmd: np.ndarray  # (M,)
    u: np.ndarray  # (M, 2) published commands, truncated by the profile's driver
    tau: np.ndarray  # (N,) pose times
    pose: np.ndarray  # (N, 3), yaw unwrapped
    window: float
    u_raw: np.ndarray  # (M, 2) as recorded


class Fit(NamedTuple):
    profile: RobotProfile
    values: dict[str, float]
    stderr: dict[str, float]
    report: dict[str, Any]
    plot: dict[str, np.ndarray]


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


def _value(field: str, theta: float) -> float:
    return 10.0**theta if field in LOG_FIELDS else theta


def prepare(rec: Recording, profile: RobotProfile, step: float = 0.004, window: float = 1.5) -> Problem:
    """Times in s, the commands truncated by ``profile``'s driver, yaw unwrapped."""
    if len(rec.t_pose) < 2:
        raise InputError(f"the recording has {len(rec.t_pose)} poses on {rec.pose_topic}: need at least 2")
    if len(rec.t_cmd) < 1:
        raise InputError(f"the recording has no commands on {rec.cmd_topic}")
    for name, values in (("poses", rec.pose), ("commands", rec.u)):
        bad = int(np.sum(~np.all(np.isfinite(np.asarray(values, float)), axis=1)))
        if bad:
            raise InputError(f"the recording has {bad} {name} with NaN or inf: remove them first")
    if not (0 < step <= 0.1):
        raise InputError(f"step must be in (0, 0.1] s, got {step!r}")
    if not (window > 0):
        raise InputError(f"window must be > 0 s, got {window!r}")
    ref = int(min(rec.t_pose[0], rec.t_cmd[0]))
    tau = (rec.t_pose - ref) * 1e-9
    t_cmd = (rec.t_cmd - ref) * 1e-9
    u = np.asarray(rec.u, float)
    if profile.truncate > 0:
        u = np.trunc(u * (1.0 / profile.truncate)) * profile.truncate
    pose = np.array(rec.pose, float)
    pose[:, 2] = np.unwrap(pose[:, 2])
    t0 = 0.0
    n = int(math.ceil((tau[-1] - t0) / step)) + 1
    if n > 2_000_000:
        raise InputError(f"the recording is {tau[-1]:.0f} s long: {n} replay steps of {step:g} s are too many")
    return Problem(ref, step, t0, n, t_cmd, u, tau, pose, window, np.asarray(rec.u, float))


def window_anchors(prob: Problem) -> np.ndarray:
    """Indices of the poses that start a window: the first pose at or after each multiple of the
    window length from the first pose (a gap in the poses merges windows)."""
    marks = prob.tau[0] + prob.window * np.arange(int((prob.tau[-1] - prob.tau[0]) / prob.window) + 1)
    return np.unique(np.searchsorted(prob.tau, marks - 1e-12))


def _anchor_arrays(prob: Problem, anchors: np.ndarray) -> dict[str, np.ndarray]:
    h, n = prob.h, prob.n
    k_a = np.minimum(np.floor((prob.tau[anchors] - prob.t0) / h + 1e-9).astype(int), n - 1)
    reset = np.zeros(n, bool)
    reset[k_a] = True
    a_state = np.zeros((n, 3))
    a_state[k_a] = prob.pose[anchors]
    a_time = np.full(n, np.inf)
    a_time[k_a] = prob.tau[anchors]
    dt = np.full(n, h)
    dt[k_a] = prob.t0 + (k_a + 1) * h - prob.tau[anchors]
    k_j = np.minimum(np.floor((prob.tau - prob.t0) / h + 1e-9).astype(int), n - 1)
    use_anchor = reset[k_j] & (prob.tau >= a_time[k_j] - 1e-12)
    start_t = np.where(use_anchor, a_time[k_j], prob.t0 + k_j * h)
    which = np.searchsorted(prob.tau[anchors], prob.tau, side="right") - 1
    counted = which >= 0
    counted[anchors] = False  # an anchor's own residual is zero by construction
    return {
        "reset": reset,
        "a_state": a_state,
        "dt": dt,
        "k_j": k_j,
        "use_anchor": use_anchor,
        "dt_j": prob.tau - start_t,
        "counted": counted,
    }


def make_replay(prob: Problem, base: RobotProfile, fields: tuple[str, ...]):
    """A jitted function theta -> (predicted poses at the pose times over windows (N, 3), over the
    whole recording (N, 3), true (v, omega) per step (n, 2)); theta holds the fitted fields
    (the acceleration as log10)."""
    import jax
    import jax.numpy as jnp

    from .robot import drive, unicycle_step

    h, n = prob.h, prob.n
    # first and second running integrals of the zero-order hold: zero before the first command,
    # the last one held on; held[i] on [knots[i], knots[i + 1])
    t_far = max(prob.tau[-1], prob.t_cmd[-1]) + 2.0 + 1.0  # beyond any shifted query (latency <= 1 s)
    knots = np.concatenate([[min(prob.t_cmd[0], 0.0) - 2.0], prob.t_cmd, [t_far]])
    held = np.concatenate([np.zeros((1, 2)), prob.u, np.zeros((1, 2))])
    gaps = np.diff(knots)[:, None]
    cum = np.concatenate([np.zeros((1, 2)), np.cumsum(held[:-1] * gaps, axis=0)])
    cum2 = np.concatenate([np.zeros((1, 2)), np.cumsum(cum[:-1] * gaps + 0.5 * held[:-1] * gaps**2, axis=0)])
    centres = prob.t0 + h * (np.arange(n) + 0.5)
    knots, held, cum, cum2 = (jnp.asarray(a) for a in (knots, held, cum, cum2))

    def second_integral(t):
        i = jnp.clip(jnp.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 2)
        d = (t - knots[i])[:, None]
        return cum2[i] + cum[i] * d + 0.5 * held[i] * d * d

    windows = _anchor_arrays(prob, window_anchors(prob))
    whole = _anchor_arrays(prob, np.array([0]))
    plain = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
    plain["truncate"] = 0.0  # applied to the recorded commands in prepare()

    def velocities(theta):
        values = {f: _value(f, theta[i]) for i, f in enumerate(fields)}
        robot = types.SimpleNamespace(**{**plain, **values})
        latency = values.get("command_latency", base.command_latency)
        # the hold averaged over the step and smoothed by a box of one step (a triangle of half
        # width h about the step's centre): C^1 in the latency, so its gradient is exact
        m = centres - latency
        ubar = (second_integral(m + h) - 2.0 * second_integral(m) + second_integral(m - h)) / (h * h)

        def one(wheels, u):
            v, wheels = drive(u, wheels, robot, h)
            return wheels, v

        _, v = jax.lax.scan(one, jnp.zeros(2), ubar)
        return v

    def poses(v, arr):
        def one(x, inp):
            reset, a, dt, vk = inp
            start = jnp.where(reset, a, x)
            return unicycle_step(start, vk, dt), x

        _, x_pre = jax.lax.scan(one, jnp.asarray(prob.pose[0]), (arr["reset"], arr["a_state"], arr["dt"], v))
        k = arr["k_j"]
        start = jnp.where(arr["use_anchor"][:, None], jnp.asarray(arr["a_state"])[k], x_pre[k])
        return unicycle_step(start.T, v[k].T, jnp.asarray(arr["dt_j"])).T

    @jax.jit
    def replay(theta):
        v = velocities(theta)
        return poses(v, windows), poses(v, whole), v

    return replay, windows, whole


def _errors(pred: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = pred - pose
    return np.hypot(d[:, 0], d[:, 1]), wrap(d[:, 2], np)


def unmoved(prob: Problem, v_fit: np.ndarray, latency: float) -> dict[str, float]:
    """Non-zero commands during which the recorded robot did not move (count, time), and how many
    of them the fitted replay also leaves still (explained by the wheel clamp, quantum,
    truncation or dead zone)."""
    tau, pose = prob.tau, prob.pose
    dt = np.diff(tau)
    ok = dt > 0
    speed = np.where(ok, np.hypot(*np.diff(pose[:, :2], axis=0).T) / np.where(ok, dt, 1), 0)
    turn = np.where(ok, np.abs(np.diff(pose[:, 2])) / np.where(ok, dt, 1), 0)
    moving = (speed >= STILL_SPEED) | (turn >= STILL_TURN)
    start = prob.t_cmd + latency
    stop = np.append(prob.t_cmd[1:], tau[-1]) + latency
    nonzero = (np.abs(prob.u_raw[:, 0]) >= ZERO_COMMAND) | (np.abs(prob.u_raw[:, 1]) >= ZERO_COMMAND)
    count, time, explained = 0, 0.0, 0
    for i in np.flatnonzero(nonzero & (start >= tau[0]) & (stop <= tau[-1]) & (stop > start)):
        lo = max(int(np.searchsorted(tau, start[i], side="right")) - 1, 0)
        hi = max(int(np.searchsorted(tau, stop[i], side="left")), lo + 1)
        if moving[lo:hi].any():
            continue
        count += 1
        time += stop[i] - start[i]
        k0 = int((start[i] - prob.t0) / prob.h)
        k1 = max(int(math.ceil((stop[i] - prob.t0) / prob.h)), k0 + 1)
        seg = v_fit[k0:k1]
        explained += bool(seg.size and (np.abs(seg[:, 0]).max() < ZERO_COMMAND) and (np.abs(seg[:, 1]).max() < 10 * ZERO_COMMAND))
    return {"unmoved_commands": count, "unmoved_s": time, "unmoved_explained": explained}


def parse_fields(text: str) -> tuple[str, ...]:
    """--fit: a comma-separated subset of FIELDS."""
    names = tuple(f.strip() for f in text.split(",") if f.strip())
    bad = [f for f in names if f not in FITTABLE]
    if bad or not names:
        raise InputError(f"--fit: unknown field {bad[0]!r}; use a comma-separated subset of {','.join(FITTABLE)}" if bad else f"--fit: name at least one of {','.join(FITTABLE)}")
    if len(set(names)) != len(names):
        raise InputError(f"--fit: a field is named twice in {text!r}")
    return names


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
    piecewise smooth in the latency (the acceleration clamp switches as commands move across
    steps), so the trust region can stall at a kink: restart from the best of a fine latency scan
    around the solution until the cost stops falling."""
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
            best = min(best, (float(np.sum(np.asarray(res(th)) ** 2)), th), key=lambda b: b[0])
        again = solve(best[1])
        nfev += again.nfev
        if again.cost >= sol.cost * (1 - 1e-6):
            break
        sol = again
    return sol, nfev


def _standard_errors(J: np.ndarray, r: np.ndarray, fields, values) -> dict[str, float]:
    """From the Gauss-Newton covariance s^2 (J^T J)^-1, in each field's own unit."""
    dof = max(r.size - len(fields), 1)
    cov = np.linalg.pinv(J.T @ J) * float(r @ r) / dof
    se = np.sqrt(np.maximum(np.diag(cov), 0))
    return {f: float(se[i] * (math.log(10) * values[f] if f in LOG_FIELDS else 1.0)) for i, f in enumerate(fields)}


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e**2))) if e.size else math.nan


def identify(
    rec: Recording,
    base: RobotProfile,
    fields: tuple[str, ...] = FIELDS,
    step: float = 0.004,
    window: float = 1.5,
    heading_weight: float = 0.1,
    max_nfev: int = 100,
) -> Fit:
    """Fit ``fields`` of ``base`` to ``rec`` (docs/identify.md)."""
    import jax
    import jax.numpy as jnp

    prob = prepare(rec, base, step, window)
    replay, warr, _ = make_replay(prob, base, fields)
    counted = warr["counted"]
    pose = jnp.asarray(prob.pose[counted])
    if not counted.any():
        raise InputError("the recording has no pose after the first one: nothing to compare")

    def residuals(theta):
        d = replay(theta)[0][counted] - pose
        return jnp.concatenate([d[:, 0], d[:, 1], heading_weight * wrap(d[:, 2])])

    res = jax.jit(residuals)
    jac = jax.jit(jax.jacfwd(residuals))
    lo, hi = (np.array(b) for b in zip(*(_bounds(f, base) for f in fields)))
    theta0 = _scanned_start(prob, base, fields, lambda th: float(np.sum(np.asarray(res(th)) ** 2)), lo, hi)
    sol, nfev = _least_squares(res, jac, theta0, lo, hi, fields, max_nfev)
    theta = sol.x
    values = {f: _value(f, theta[i]) for i, f in enumerate(fields)}
    stderr = _standard_errors(np.asarray(jac(theta)), np.asarray(res(theta)), fields, values)
    fitted = base.replace(name=f"{base.name}+fitted", **values)

    pw, pa, v = (np.asarray(a) for a in replay(theta))
    base_replay = make_replay(prob, base, ())[0]  # the base profile as it is (None fields included)
    bw, ba, _ = (np.asarray(a) for a in base_replay(np.zeros(0)))
    ew, hw = _errors(pw, prob.pose)
    ea, _ = _errors(pa, prob.pose)
    bew, _ = _errors(bw, prob.pose)
    bea, _ = _errors(ba, prob.pose)
    report = {
        "rms_error_m": _rms(ew[counted]),
        "max_error_m": float(ew[counted].max()),
        "baseline_rms_error_m": _rms(bew[counted]),
        "baseline_max_error_m": float(bew[counted].max()),
        "rms_heading_error_rad": _rms(hw[counted]),
        "whole_rms_error_m": _rms(ea[1:]),
        "whole_max_error_m": float(ea[1:].max()),
        "baseline_whole_rms_error_m": _rms(bea[1:]),
        "duration_s": float(prob.tau[-1] - prob.tau[0]),
        "commands": int(len(prob.t_cmd)),
        "poses": int(len(prob.tau)),
        "windows": int(len(window_anchors(prob))),
        "window_s": window,
        "step_s": step,
        "fitted": values,
        "stderr": stderr,
        "fit": list(fields),
        "optimiser": {
            "method": "scipy.optimize.least_squares (trf)",
            "nfev": int(nfev),
            "status": int(sol.status),
            "message": str(sol.message),
        },
        **unmoved(prob, v, values.get("command_latency", base.command_latency)),
    }
    plot = {"tau": prob.tau - prob.tau[0], "pose": prob.pose, "whole": pa, "baseline_whole": ba,
            "window_error": ew, "baseline_window_error": bew, "counted": counted}  # fmt: skip
    return Fit(fitted, values, stderr, report, plot)


def replay_recording(
    profile: RobotProfile, t_cmd_ns: np.ndarray, u: np.ndarray, t_pose_ns: np.ndarray, x0, step: float = 0.004
) -> np.ndarray:
    """The poses at ``t_pose_ns`` of a robot under ``profile`` driven open loop by the commands,
    from x0 at the first pose time: a synthetic recording's poses (tests, docs/identify.md)."""
    rec = Recording("synthetic", "pose", np.asarray(t_pose_ns, np.int64), np.tile(np.asarray(x0, float), (len(t_pose_ns), 1)), "cmd", np.asarray(t_cmd_ns, np.int64), np.asarray(u, float))
    prob = prepare(rec, profile, step, window=1e9)
    replay = make_replay(prob, profile, ())[0]
    return np.asarray(replay(np.zeros(0))[1])

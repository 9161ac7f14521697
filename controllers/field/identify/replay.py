"""Fitting a robot profile to a recorded run (docs/identify.md): the recorded command stream is
replayed open loop through a profile (``controllers.robot``, exact ``unicycle_step``) and the
predicted poses are compared with the recorded ones, over the whole recording from its first
pose and over re-anchored windows (each restarted from the recorded pose at its start). The
chosen fields are fitted to the window residuals by ``scipy.optimize.least_squares``
(trust-region reflective, bounds from the profile's ranges, Jacobian by ``jax.jacfwd``), and
each is judged determined or not by the recording (docs/identify.md, "Determined or not").

Replay model: each command holds from its stamp to the next one (zero-order hold); the command
latency shifts the whole stream later. The replay advances in steps of ``step`` s, each cut at
the shifted command edges inside it; over each piece the wheels follow their held target
(``robot.follow_integral``: exact in continuous time for instant wheels and for the per-wheel
acceleration) and the step moves the robot by the mean of its pieces, so that the residuals are
continuous in the latency even where the wheels ramp. The driver's truncation is applied to
each recorded command before the shift (it acts on each command as received, so this is
exact); the rest of the profile (wheel clamp, quantum, dead zone, acceleration, scales) is
``robot.wheel_commands``, ``follow_integral`` and ``motion``, carrying the wheel speeds.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import types
from typing import Any, NamedTuple

import numpy as np

from lyapopt.errors import InputError

from ..laws import wrap
from ..profiles import _RANGES, RobotProfile
from ..robot import wheel_speed
from .recordings import Recording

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
# determined or not (docs/identify.md, "Determined or not")
MOTION_DISTANCE = 0.01  # m: poses all this close to the first (and MOTION_TURN) show no motion
MOTION_TURN = 0.05  # rad
EXCITED_S = 0.5  # s of linear (angular) commands the linear (angular) fields need
LINEAR_FIELDS = ("linear_scale", "linear_acceleration", "linear_deceleration")
ANGULAR_FIELDS = ("angular_scale", "angular_acceleration")
LIMIT_S = 0.3  # s of commands asking a wheel for more than LIMIT_MARGIN times the fitted limit
LIMIT_MARGIN = 1.02
RAMP_S = 0.2  # s the wheels must spend ramping at the fitted acceleration
RELATIVE_ERROR = 0.1  # a field whose stated error exceeds this share of its value is not determined
LATENCY_ERROR = 0.01  # s, the same for the latency
DEGENERATE = 1e-9  # the normalised curvature's eigenvalue ratio below which a direction is flat
RESTART_GAIN = 1e-3  # the latency scan restarts the solver where it is this much (relatively) lower
BOOTSTRAP = 0  # default block-bootstrap replicates (0: the jackknife alone)
# what the data support (docs/identify.md, "What is written")
SEEN_S = 0.2  # s: the robot's speeds seen in the poses, each over this span of poses
FIRMWARE_MARGIN = 1.1  # a firmware limit the seen speeds exceed by this (the scales unknown) is dropped
REPLAY_RATIO = 1.5  # the written profile replays within this times the fit's own window error
TIE = 1.01  # a candidate value within this factor of the best window error replays as well
# the limits of the profile's firmware path that a recording can contradict (docs/robot.md)
FIRMWARE_LIMITS = ("body_max_linear", "body_max_angular", "servo_limit", "wheel_limit")
# fields that may be None (no limit): a limit not determined may be written as None
LIMIT_FIELDS = ("wheel_limit", "wheel_acceleration", "linear_acceleration", "linear_deceleration", "angular_acceleration")


class Problem(NamedTuple):
    """A recording prepared for replay: times in s from ``t_ref_ns``."""

    t_ref_ns: int
    h: float
    t0: float  # grid start
    n: int  # grid steps
    t_cmd: np.ndarray  # (M,) the stamps at which the command changes (a repeat holds on)
    u: np.ndarray  # (M, 2) published commands, truncated by the profile's driver
    tau: np.ndarray  # (N,) pose times
    pose: np.ndarray  # (N, 3), yaw unwrapped
    window: float
    u_raw: np.ndarray  # (K, 2) every command as recorded
    t_raw: np.ndarray  # (K,) their stamps


class Fit(NamedTuple):
    """``values`` and ``stderr``: the determined fields; ``unobservable``: the others, with the
    reason, in ``profile`` as the recording supports (``report["written"]``; docs/identify.md,
    "What is written")."""

    profile: RobotProfile
    values: dict[str, float]
    stderr: dict[str, float]
    report: dict[str, Any]
    plot: dict[str, np.ndarray]
    unobservable: dict[str, str] = {}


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
    t_raw = (rec.t_cmd - ref) * 1e-9
    u_raw = np.asarray(rec.u, float)
    # a command repeated holds on: only the changes are edges of the hold (a trial log repeats the
    # held command at every pose it receives)
    change = np.concatenate([[True], np.any(u_raw[1:] != u_raw[:-1], axis=1)])
    t_cmd, u = t_raw[change], u_raw[change]
    if profile.truncate > 0:
        u = np.trunc(u * (1.0 / profile.truncate)) * profile.truncate
    pose = np.array(rec.pose, float)
    pose[:, 2] = np.unwrap(pose[:, 2])
    t0 = 0.0
    n = int(math.ceil((tau[-1] - t0) / step)) + 1
    if n > 2_000_000:
        raise InputError(f"the recording is {tau[-1]:.0f} s long: {n} replay steps of {step:g} s are too many")
    return Problem(ref, step, t0, n, t_cmd, u, tau, pose, window, u_raw, t_raw)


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


def max_edges(t_cmd: np.ndarray, h: float) -> int:
    """The most command stamps within any interval of length h (at least 1)."""
    t = np.asarray(t_cmd, float)
    return max(1, int(np.max(np.searchsorted(t, t + h, side="left") - np.arange(len(t)))))


def make_replay(prob: Problem, base: RobotProfile, fields: tuple[str, ...]):
    """A jitted function theta -> (predicted poses at the pose times over windows (N, 3), over the
    whole recording (N, 3), true (v, omega) per step (n, 2)); theta holds the fitted fields
    (the acceleration as log10)."""
    import jax
    import jax.numpy as jnp

    from ..robot import (
        applied,
        follow_integral,
        motion,
        servo_goals,
        unicycle_step,
        wheel_commands,
        works_per_wheel,
    )

    h, n, m = prob.h, prob.n, len(prob.t_cmd)
    # held[i]: the command after i edges (zero before the first, the last one held on); a step
    # holds at most `edges` shifted edges (the latency shifts them all alike)
    held = jnp.asarray(np.concatenate([np.zeros((1, 2)), prob.u]))
    edges = max_edges(prob.t_cmd, h)
    starts = jnp.asarray(prob.t0 + h * np.arange(n))
    t_cmd = jnp.asarray(prob.t_cmd)
    windows = _anchor_arrays(prob, window_anchors(prob))
    whole = _anchor_arrays(prob, np.array([0]))
    plain = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
    plain["truncate"] = 0.0  # applied to the recorded commands in prepare()

    def pieces(latency):
        """Each step cut at the shifted command edges inside it: (n, edges + 1) durations and
        (n, edges + 1, 2) commands."""
        e = t_cmd + latency
        i0 = jnp.searchsorted(e, starts, side="right")  # edges at or before the step's start
        j = i0[:, None] + jnp.arange(edges)[None, :]
        inside = jnp.clip(e[jnp.minimum(j, m - 1)], starts[:, None], starts[:, None] + h)
        cuts = jnp.where(j < m, inside, starts[:, None] + h)
        bounds = jnp.concatenate([starts[:, None], cuts, starts[:, None] + h], axis=1)
        which = jnp.minimum(i0[:, None] + jnp.arange(edges + 1)[None, :], m)
        return jnp.diff(bounds, axis=1), held[which]

    def velocities(theta):
        values = {f: _value(f, theta[i]) for i, f in enumerate(fields)}
        robot = types.SimpleNamespace(**{**plain, **values})
        durations, commands = pieces(values.get("command_latency", base.command_latency))
        per_wheel = works_per_wheel(robot)

        def one(state, inp):
            wheels, goals = state
            d, c = inp
            total = jnp.zeros(2)
            for k in range(edges + 1):  # the pieces in order: the mean motion over the step
                if per_wheel:
                    # the servo refuses a goal beyond its limit and keeps its previous one (a piece
                    # of no length sends nothing); the motor loop is not replayed: its mean delay
                    # of half a period is fitted as latency (docs/identify.md, "Limits")
                    goals = jnp.where(d[k] > 0, servo_goals(wheel_commands(c[k], robot), goals, robot), goals)
                    moved, integral = follow_integral(wheels, goals, robot, d[k])
                    # a piece of no length (the step holds fewer edges than ``edges``) carries a
                    # later command: it must not move the wheels, which an unlimited side of the
                    # body's limiter (v's fall, in Gazebo's) would do at once
                    wheels = jnp.where(d[k] > 0, moved, wheels)
                    total = total + integral
                else:
                    total = total + applied(c[k], robot) * d[k]
            return (wheels, goals), (motion(total / h, robot) if per_wheel else total / h)

        _, v = jax.lax.scan(one, (jnp.zeros(2), jnp.zeros(2)), (durations, commands))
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
    start = prob.t_raw + latency
    stop = np.append(prob.t_raw[1:], tau[-1]) + latency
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


def seen_motion(prob: Problem, span: float = SEEN_S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The recorded robot's (v, omega) from each pose to the first at least ``span`` s later (a pair
    farther apart than twice that spans a gap and is left out), and the time each stands for (the
    pose interval it starts at). The arc through the chord: exact for a constant (v, omega), so a
    turn is not seen slower than it was (docs/identify.md, "What is written")."""
    tau, pose = prob.tau, prob.pose
    j = np.searchsorted(tau, tau + span - 1e-9)
    i = np.flatnonzero(j < len(tau))
    j = j[i]
    dt = tau[j] - tau[i]
    keep = (dt > 0) & (dt <= 2 * span)
    i, j, dt = i[keep], j[keep], dt[keep]
    d = pose[j, :2] - pose[i, :2]
    half = 0.5 * (pose[j, 2] - pose[i, 2])
    small = np.abs(half) < 1e-6
    arc = np.where(small, 1.0, np.abs(half) / np.where(small, 1.0, np.abs(np.sin(np.clip(half, -3.0, 3.0)))))
    mid = pose[i, 2] + half
    sign = np.where(d[:, 0] * np.cos(mid) + d[:, 1] * np.sin(mid) < 0, -1.0, 1.0)
    v = sign * np.hypot(d[:, 0], d[:, 1]) * arc / dt
    weight = np.diff(tau, append=tau[-1])[i]
    return v, 2.0 * half / dt, weight


def seen_wheels(v: np.ndarray, omega: np.ndarray, separation: float, linear_scale=1.0, angular_scale=1.0) -> np.ndarray:
    """The faster wheel's speed behind a seen (v, omega): |v| / linear_scale + |omega| d / (2 angular_scale)."""
    return np.abs(v) / linear_scale + np.abs(omega) * separation / (2.0 * angular_scale)


def sustained(x: np.ndarray, weight: np.ndarray, hold: float = LIMIT_S) -> float:
    """The largest value that ``x`` reaches or exceeds for ``hold`` s in all (0 for no samples):
    a noise spike does not last that long."""
    if not x.size:
        return 0.0
    order = np.argsort(-x)
    k = int(np.searchsorted(np.cumsum(weight[order]), hold))
    return float(x[order][min(k, x.size - 1)])


def contradicted_limits(prob: Problem, profile: RobotProfile, fields) -> dict[str, str]:
    """The limits of ``profile``'s firmware path (FIRMWARE_LIMITS; docs/robot.md, "The firmware
    path") that the recorded robot exceeds by FIRMWARE_MARGIN (the scales are not known yet) for
    LIMIT_S s in all, with the reason: such a robot does not run that firmware. A fitted field
    (the wheel limit in --fit) is the fit's to find (docs/identify.md, "What is written")."""
    v, omega, weight = seen_motion(prob)
    wheel = seen_wheels(v, omega, profile.separation)
    seen = {"body_max_linear": (np.abs(v), "v", "m/s"), "body_max_angular": (np.abs(omega), "omega", "rad/s"),
            "servo_limit": (wheel, "a wheel", "m/s"), "wheel_limit": (wheel, "a wheel", "m/s")}  # fmt: skip
    out = {}
    for f in FIRMWARE_LIMITS:
        limit = getattr(profile, f)
        if limit is None or f in fields:
            continue
        x, what, unit = seen[f]
        above = float(weight[x > limit * FIRMWARE_MARGIN].sum())
        if above >= LIMIT_S:
            out[f] = (
                f"the recorded robot is seen at {what} {float(x.max()):.4g} {unit}, beyond {FIRMWARE_MARGIN:g} times "
                f"the limit {limit:.4g} {unit} for {above:.2f} s (needs {LIMIT_S:g} s)"
            )
    return out


def _stamp_jitter(t_ns: np.ndarray) -> float:
    """s: the spread of a stream's stamps about a regular grid, from the inter-arrival times near
    their nominal (median) period (within half of it: a lost or a doubled message is no jitter):
    the rms of their deviations / sqrt 2 (each interval is the difference of two stamps)."""
    dt = np.diff(np.asarray(t_ns, np.int64)) * 1e-9
    dt = dt[dt > 0]
    if dt.size < 10:
        return 0.0
    nominal = float(np.median(dt))
    near = dt[np.abs(dt - nominal) < 0.5 * nominal]
    return float(np.sqrt(np.mean((near - nominal) ** 2) / 2.0)) if near.size >= 10 else 0.0


def timing(rec: Recording, step: float) -> dict[str, float]:
    """The latency's timing terms (docs/identify.md, "Determined or not"): the replay's time
    resolution (``step`` / sqrt 12: an edge anywhere in a step) and the delivery jitter the
    recording shows, of the pose stamps and, but for a trial CSV (whose command stamps are the
    node's own publications, interleaved with its pose rows), of the command stamps."""
    return {
        "resolution_s": step / math.sqrt(12.0),
        "pose_jitter_s": _stamp_jitter(rec.t_pose),
        "command_jitter_s": 0.0 if rec.kind == "csv" else _stamp_jitter(rec.t_cmd),
    }


def window_error(prob: Problem, pred: np.ndarray) -> float:
    """The rms window position error of replayed window poses ``pred`` (N, 3) as the fit measures
    it (each window shifted by its offset, docs/identify.md "Windows"): for the fit's own values it
    is the fit's window error (``fit_rms_error_m``)."""
    anchors = window_anchors(prob)
    counted = _anchor_arrays(prob, anchors)["counted"]
    g = len(anchors)
    d = np.asarray(pred)[counted, :2] - prob.pose[counted, :2]
    window = np.searchsorted(prob.tau[anchors], prob.tau[counted], side="right") - 1
    total = np.zeros((g, 2))
    np.add.at(total, window, d)
    off = -total / (np.bincount(window, minlength=g) + 1.0)[:, None]
    dp = d + off[window]
    return _rms(np.hypot(dp[:, 0], dp[:, 1]))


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


def _unit(field: str, value: float) -> float:
    """d value / d theta: the accelerations are fitted as log10."""
    return math.log(10) * value if field in LOG_FIELDS else 1.0


def _inverse_curvature(J: np.ndarray) -> np.ndarray | None:
    """(J^T J)^-1; None when it is singular (see :func:`_inverse_curvature_of`)."""
    return _inverse_curvature_of(J.T @ J)


def _inverse_curvature_of(C: np.ndarray) -> np.ndarray | None:
    """C^-1 through C normalised to a unit diagonal; None when C is singular: a zero diagonal (the
    residuals do not depend on a field) or a direction along which they do not change."""
    norms = np.sqrt(np.clip(np.diag(C), 0.0, None))
    if not np.all(norms > 0):
        return None
    lam, V = np.linalg.eigh(C / np.outer(norms, norms))
    if lam[0] <= DEGENERATE * lam[-1]:
        return None
    return (V / lam) @ V.T / np.outer(norms, norms)


def standard_errors(s: Solved) -> dict[str, dict[str, float]]:
    """Per field, in its own unit: ``gauss_newton`` s^2 (J^T J)^-1 (independent residuals) and
    ``windows``, the cluster-robust (sandwich) covariance over the re-anchored windows
    (J^T J)^-1 (sum_w J_w^T r_w r_w^T J_w) (J^T J)^-1 G / (G - 1): the residuals of one window
    share its start pose and are far from independent. inf where the curvature is singular."""
    inv = _inverse_curvature(s.J)
    if inv is None:
        return {f: {"gauss_newton": math.inf, "windows": math.inf} for f in s.fields}
    dof = max(s.r.size - len(s.fields), 1)
    gn = inv * float(s.r @ s.r) / dof
    g = np.zeros((int(s.groups.max()) + 1, len(s.fields)))
    np.add.at(g, s.groups, s.J * s.r[:, None])
    used = int(np.count_nonzero(np.any(g != 0, axis=1)))
    meat = g.T @ g * (used / max(used - 1, 1))
    cl = inv @ meat @ inv
    jk = _jackknife(s)
    out = {}
    for i, f in enumerate(s.fields):
        u = abs(_unit(f, s.values[f]))
        out[f] = {
            "gauss_newton": float(np.sqrt(max(gn[i, i], 0.0)) * u),
            "windows": float(np.sqrt(max(cl[i, i], 0.0)) * u),
            "jackknife": float(np.sqrt(max(jk[i, i], 0.0)) * u) if np.isfinite(jk[i, i]) else math.inf,
        }
    return out


def _jackknife(s: Solved) -> np.ndarray:
    """The leave-one-window-out jackknife covariance, each refit by one Gauss-Newton step from
    the fit: without window w the fit moves by (C - C_w)^-1 J_w^T r_w (C = J^T J, C_w its part
    from window w). A field that only one window determines gets inf (C - C_w singular there)."""
    p = len(s.fields)
    C = s.J.T @ s.J
    moves = []
    for w in np.unique(s.groups):
        rows = s.groups == w
        Jw, rw = s.J[rows], s.r[rows]
        inv = _inverse_curvature_of(C - Jw.T @ Jw)
        if inv is None:
            return np.full((p, p), math.inf)
        moves.append(inv @ (Jw.T @ rw))
    d = np.asarray(moves)
    g = len(d)
    d = d - d.mean(axis=0)
    return d.T @ d * (g - 1) / g


def bootstrap(s: Solved, replicates: int, seed: int = 0, max_nfev: int = 20) -> tuple[dict[str, float], np.ndarray]:
    """The spread (standard deviation, each field in its own unit) of refits from the fit on
    ``replicates`` resamplings of the windows with replacement (a block bootstrap: a window's
    residuals are drawn together), and the refitted values (replicates, fields)."""
    from scipy.optimize import least_squares

    rng = np.random.default_rng(seed)
    n_win = int(s.groups.max()) + 1
    fits = []
    for _ in range(replicates):
        counts = np.bincount(rng.integers(0, n_win, n_win), minlength=n_win).astype(float)
        w = np.sqrt(counts[s.groups])
        sol = least_squares(
            lambda t, w=w: np.asarray(s.res(t, w)), s.theta, jac=lambda t, w=w: np.asarray(s.jac(t, w)),
            bounds=(s.lo, s.hi), x_scale="jac", method="trf", xtol=1e-10, ftol=1e-10, max_nfev=max_nfev,
        )  # fmt: skip
        fits.append([_value(f, sol.x[i]) for i, f in enumerate(s.fields)])
    fits = np.asarray(fits, float)
    spread = fits.std(axis=0, ddof=1) if replicates > 1 else np.full(len(s.fields), math.inf)
    return {f: float(spread[i]) for i, f in enumerate(s.fields)}, fits


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e**2))) if e.size else math.nan


def refuse_still(prob: Problem) -> None:
    """InputError when the recorded robot never moves (every pose within MOTION_DISTANCE and
    MOTION_TURN of the first): nothing in such a recording depends on any field."""
    far = float(np.max(np.hypot(*(prob.pose[:, :2] - prob.pose[0, :2]).T)))
    turn = float(np.max(np.abs(prob.pose[:, 2] - prob.pose[0, 2])))
    if far < MOTION_DISTANCE and turn < MOTION_TURN:
        held = _held(prob)
        asked = float(held[np.any(np.abs(prob.u) >= ZERO_COMMAND, axis=1)].sum())
        raise InputError(
            f"the recording shows no motion: its {len(prob.tau)} poses stay within {far * 1000:.1f} mm and "
            f"{turn:.3f} rad of the first over {prob.tau[-1] - prob.tau[0]:.2f} s, while the commands ask for "
            f"motion during {asked:.2f} s (motion needs {MOTION_DISTANCE * 1000:g} mm or {MOTION_TURN:g} rad): "
            "nothing to identify"
        )


def _held(prob: Problem) -> np.ndarray:
    """s each command holds: to the next one, the last to the end of the recording."""
    end = max(float(prob.tau[-1]), float(prob.t_cmd[-1]))
    return np.clip(np.diff(np.append(prob.t_cmd, end)), 0.0, None)


def excitation(prob: Problem, fields) -> dict[str, str]:
    """The fields the recording's commands do not excite at all, with the reason: the scales and
    body accelerations need EXCITED_S s of linear or angular commands, the latency commands that
    change (before any fit)."""
    held = _held(prob)
    linear = float(held[np.abs(prob.u[:, 0]) >= ZERO_COMMAND].sum())
    angular = float(held[np.abs(prob.u[:, 1]) >= ZERO_COMMAND].sum())
    changes = int(np.count_nonzero(np.any(np.abs(np.diff(prob.u, axis=0)) >= 0.01, axis=1)))
    out = {}
    for f in fields:
        if f in LINEAR_FIELDS and linear < EXCITED_S:
            out[f] = f"no linear motion: the commands ask for it during {linear:.2f} s (needs {EXCITED_S:g} s)"
        elif f in ANGULAR_FIELDS and angular < EXCITED_S:
            out[f] = f"no turning: the commands ask for it during {angular:.2f} s (needs {EXCITED_S:g} s)"
        elif f == "command_latency" and changes < 2:
            out[f] = f"the commands change {changes} times (needs 2)"
    return out


def _binding(prob: Problem, base: RobotProfile, s: Solved) -> dict[str, str]:
    """Fields of a fit that the recording does not determine by their structure: a wheel limit
    that no command reaches (LIMIT_S s above it), an acceleration the wheels ramp at for less than
    RAMP_S s in all, a field run to the end of its range, a field the poses do not depend on or
    that trades exactly against others (a singular curvature)."""
    import jax.numpy as jnp

    from ..robot import wheel_commands

    out: dict[str, str] = {}
    v, held = s.values, _held(prob)
    wheel = np.asarray(wheel_speed(prob.u.T, base.separation))
    if "wheel_limit" in v:
        above = float(held[wheel > v["wheel_limit"] * LIMIT_MARGIN].sum())
        if above < LIMIT_S:
            out["wheel_limit"] = (
                f"no command asks a wheel for more than the fitted {v['wheel_limit']:.4g} m/s long enough "
                f"({above:.2f} s, needs {LIMIT_S:g} s; the largest commanded wheel speed is {wheel.max():.4g} m/s)"
            )
    if "wheel_acceleration" in v:
        a = v["wheel_acceleration"]
        fitted = base.replace(**{f: x for f, x in v.items()})
        targets = np.asarray(wheel_commands(jnp.asarray(prob.u.T), fitted.replace(truncate=0.0)))
        jumps = np.abs(np.diff(targets, axis=1, prepend=0.0)).max(axis=0)
        ramp = float(np.minimum(jumps / a, held).sum())
        if ramp < RAMP_S:
            out["wheel_acceleration"] = (
                f"at the fitted {a:.4g} m/s^2 the wheels would ramp for {ramp:.2f} s in all (needs {RAMP_S:g} s): "
                "no command change is large enough for the limit to show"
            )
    for i, f in enumerate(s.fields):
        if f in ("command_latency", "linear_scale", "angular_scale") or f in out:
            continue
        span = s.hi[i] - s.lo[i]
        for end, name in ((s.lo[i], "bottom"), (s.hi[i], "top")):
            if abs(s.theta[i] - end) <= 1e-6 * span:
                out[f] = f"the fit runs to the {name} of its range ({_value(f, end):.4g})"
    norms = np.linalg.norm(s.J, axis=0)
    for i, f in enumerate(s.fields):
        if not norms[i] > 0 and f not in out:
            out[f] = "the recorded poses do not depend on it"
    for tied in tied_groups(s):
        for f in tied:
            if f not in out:
                others = ", ".join(g for g in tied if g != f) or "the others"
                out[f] = f"{TRADES} {others}: the recording cannot tell them apart"
    return out


TRADES = "it trades exactly against"


def tied_groups(s: Solved) -> list[dict[str, float]]:
    """The fields of a fit that trade exactly against each other: per flat direction of the
    curvature (normalised to a unit diagonal, an eigenvalue below DEGENERATE of the largest), the
    fields it moves (a component above 0.3) and how: the relative change of each that replays
    alike, the first field's +1 (values of a field at 0 in absolute units)."""
    norms = np.linalg.norm(s.J, axis=0)
    live = [i for i in range(len(s.fields)) if norms[i] > 0]
    if len(live) < 2:
        return []
    Jn = s.J[:, live] / norms[live]
    lam, V = np.linalg.eigh(Jn.T @ Jn)
    out = []
    for k in np.flatnonzero(lam <= DEGENERATE * lam[-1]):
        moved = np.flatnonzero(np.abs(V[:, k]) > 0.3)
        change = {}
        for j in moved:
            f = s.fields[live[j]]
            d = V[j, k] / norms[live[j]] * _unit(f, s.values[f])  # d value along the direction
            change[f] = d / s.values[f] if s.values[f] else d
        first = next(iter(change.values()), 1.0)
        out.append({f: float(c / first) for f, c in change.items()})
    return out


def _too_loose(s: Solved, stderr: dict[str, float]) -> dict[str, str]:
    """Fields whose stated error exceeds RELATIVE_ERROR of their value (LATENCY_ERROR s for the latency)."""
    out = {}
    for f, e in stderr.items():
        limit = LATENCY_ERROR if f == "command_latency" else RELATIVE_ERROR * abs(s.values[f])
        if not e <= limit:
            what = f"{LATENCY_ERROR * 1000:g} ms" if f == "command_latency" else f"{RELATIVE_ERROR:.0%} of its value"
            out[f] = f"its error +-{e:.3g} is more than {what} (fitted {s.values[f]:.4g})"
    return out


def _quantum_cell(base: RobotProfile, values: dict[str, float]) -> dict[str, float]:
    """A wheel limit fitted on a profile with a wheel quantum is known to one quantum only (every
    limit in [N q, (N + 1) q) clamps the same): the centre of its cell."""
    q = base.wheel_quantum
    if "wheel_limit" not in values or q <= 0:
        return values
    return {**values, "wheel_limit": (math.floor(values["wheel_limit"] / q) + 0.5) * q}


def identify(
    rec: Recording,
    base: RobotProfile,
    fields: tuple[str, ...] = FIELDS,
    step: float = 0.004,
    window: float = 1.5,
    heading_weight: float = 0.1,
    max_nfev: int = 100,
    replicates: int = BOOTSTRAP,
    seed: int = 0,
) -> Fit:
    """Fit ``fields`` of ``base`` to ``rec`` (docs/identify.md): those the recording determines;
    the others are listed in ``Fit.unobservable`` with the reason and written as the recording
    supports (:func:`written_values`; docs/identify.md, "What is written"). InputError for a
    recording with no motion.

    The limits of ``base``'s firmware path that the recorded robot exceeds are dropped first
    (:func:`contradicted_limits`). Rounds: fit the fields the commands excite (:func:`excitation`);
    drop those the fit does not determine by structure (:func:`_binding`), else by their stated
    error (:func:`_too_loose`); refit the rest with the dropped ones held where the fit put them (a
    value the recording is consistent with: a limit above every command, say, where the start's
    may not be)."""
    if not (isinstance(replicates, int) and not isinstance(replicates, bool) and replicates in range(1001) and replicates != 1):
        raise InputError(f"--bootstrap must be 0 or a whole number in [2, 1000], got {replicates!r}")
    prob = prepare(rec, base, step, window)
    refuse_still(prob)
    contradicted = contradicted_limits(prob, base, fields)
    start = base.replace(**dict.fromkeys(contradicted)) if contradicted else base
    unobservable = excitation(prob, fields)
    m = model(prob, start, tuple(fields), heading_weight)
    held = np.clip(np.array([_start(f, start) for f in fields], float), m.lo, m.hi)
    free = tuple(f for f in fields if f not in unobservable)
    times = timing(rec, step)
    s, errors, spread, tied = None, {}, {}, []
    loose: dict[str, float] = {}  # the stated error of each field dropped as too loose, when dropped
    for _ in range(len(fields) + 1):
        if not free:
            s = None
            break
        current = start.replace(**{f: _value(f, held[i]) for i, f in enumerate(fields) if f not in free and f not in unobservable})
        s = solve(prob, m, current, free, held, max_nfev)
        new = _binding(prob, current, s)
        tied += [g for g in tied_groups(s) if any(new.get(f, "").startswith(TRADES) for f in g)]
        if not new:
            errors = standard_errors(s)
            spread = bootstrap(s, replicates, seed)[0] if replicates else {}
            stated = _stated(s, start, errors, spread, times)
            new = _too_loose(s, stated)
            loose.update({f: stated[f] for f in new})
        if not new:
            break
        unobservable.update(new)
        held = s.theta_all.copy()
        free = tuple(f for f in free if f not in new)
    values = _quantum_cell(start, s.values) if s is not None else {}
    stderr = _stated(s, start, errors, spread, times) if s is not None else {}
    set_aside = {f: _value(f, s.theta_all[i]) for i, f in enumerate(fields) if f in unobservable} if s is not None else {}
    fit_rms = _rms(np.hypot(*s.r[: 2 * m.counted].reshape(2, -1))) if s is not None else None
    written = written_values(prob, m, start, values, set_aside, unobservable, tied, fit_rms)
    for f, w in written.items():  # a value written at the fit's keeps the (too large) error it had there
        if w["from"] == "fit" and f in loose:
            w["stderr"] = loose[f]
    fitted = start.replace(name=f"{base.name}+fitted", **values, **{f: w["value"] for f, w in written.items()})
    extra = {"timing": times, "contradicted": contradicted, "dropped": {f: getattr(base, f) for f in contradicted},
             "written": written, "combined": [{"fields": {f: written[f]["value"] for f in g}, "trade": g} for g in tied
                                              if all(written.get(f, {}).get("from") == "combined" for f in g)]}  # fmt: skip
    return _finish(prob, base, m, fitted, s, values, stderr, errors, spread, unobservable, step, window, extra)


def _stated(s: Solved, base: RobotProfile, errors, spread, times=None) -> dict[str, float]:
    """The stated standard error of each field: the largest of the Gauss-Newton error (right for
    independent noise), the windows' sandwich and jackknife (residuals that move together within a
    window: a model that differs from the robot) and the bootstrap's spread; for a wheel limit on a
    profile with a wheel quantum at least quantum / sqrt(12) (it is known to its cell); for the
    latency combined in quadrature with the timing terms of :func:`timing` (the replay's step /
    sqrt 12 and the delivery jitter the recording shows; docs/identify.md, "Determined or not")."""
    out = {}
    for f in s.fields:
        e = max(errors[f]["gauss_newton"], errors[f]["windows"], errors[f]["jackknife"], spread.get(f, 0.0))
        if f == "wheel_limit" and base.wheel_quantum > 0:
            e = math.hypot(e, base.wheel_quantum / math.sqrt(12))
        if f == "command_latency" and times:
            e = math.hypot(e, times["resolution_s"], times["pose_jitter_s"], times["command_jitter_s"])
        out[f] = float(e)
    return out


def _value_text(value) -> str:
    return "none" if value is None else f"{value:.6g}"


def written_values(prob, m, start, values, set_aside, unobservable, tied, fit_rms) -> dict[str, dict[str, Any]]:
    """Per field the recording does not determine, the value written and where it comes from
    (docs/identify.md, "What is written"): ``combined`` (the fit's, for fields that trade exactly
    against each other: determined together), for a limit the best replay of ``start`` (the
    start's value, kept on a tie; for the wheel limit only where it is not below what the robot
    was seen to do), ``seen`` (the wheel limit: the fastest wheel speed seen in the poses, at the
    fit's scales) and ``none`` (no limit), else ``start``; then, while the written profile replays
    worse than REPLAY_RATIO times the fit's own window error ``fit_rms``, the field whose fit's
    value (``set_aside``) helps most takes it (``fit``). ``note``: what the warning line says."""

    def error(over: dict) -> float:
        profile = start.replace(**values, **over)
        return window_error(prob, next(_replayed(prob, m, profile, approximate=True)))

    tie_group = {f: g for g in tied for f in g}
    out: dict[str, dict[str, Any]] = {}
    for f in unobservable:
        if f in tie_group and f in set_aside:
            others = ", ".join(g for g in tie_group[f] if g != f)
            trade = " with ".join(f"{g} {c:+.3g} %" for g, c in tie_group[f].items())
            out[f] = {"value": float(set_aside[f]), "from": "combined",
                      "note": f"written at the fit's {set_aside[f]:.6g}, determined together with {others} "
                              f"({trade} replays alike)"}  # fmt: skip
        else:
            v = getattr(start, f)
            out[f] = {"value": v, "from": "start", "note": f"kept at {_value_text(v)} of {start.name}"}
    if fit_rms is None:
        return out
    context = {f: (w["value"] if w["from"] == "combined" else set_aside.get(f, w["value"])) for f, w in out.items()}
    for f in [f for f in LIMIT_FIELDS if f in out and out[f]["from"] == "start" and f in set_aside]:
        begin = getattr(start, f)
        options = [("start", begin)]
        if f == "wheel_limit":
            v, omega, weight = seen_motion(prob)
            scale = {g: values.get(g, context.get(g, getattr(start, g))) for g in ("linear_scale", "angular_scale")}
            wheel = seen_wheels(v, omega, start.separation, scale["linear_scale"], scale["angular_scale"])
            fastest = float(wheel.max()) if wheel.size else 0.0
            if begin is not None and begin * LIMIT_MARGIN < sustained(wheel, weight):
                options = []  # the robot was seen faster than the start's limit
            options.append(("seen", fastest))
        options.append(("none", None))
        scored = [(name, x, error({**context, f: x})) for name, x in options]
        best = min(e for _, _, e in scored)
        name, x, _ = next(o for o in scored if o[2] <= best * TIE + 1e-12)
        context[f] = x
        if name == "seen":
            out[f] = {"value": x, "from": name, "note": f"written as {x:.4g}, the fastest wheel speed the robot was seen to do"}
        elif name == "none" and begin is not None:
            out[f] = {"value": None, "from": name, "note": "written as none (no limit): it replays the recording best"}
    over = {f: w["value"] for f, w in out.items()}
    current = error(over)
    while current > REPLAY_RATIO * fit_rms:
        concerned = [f for f in out if out[f]["from"] not in ("fit", "combined") and over[f] != set_aside.get(f, over[f])]
        if not concerned:
            break
        current, f = min((error({**over, g: set_aside[g]}), g) for g in concerned)
        was = over[f]
        over[f] = float(set_aside[f])
        out[f] = {"value": over[f], "from": "fit",
                  "note": f"written at the fit's {over[f]:.6g} (with {_value_text(was)} the profile replayed the "
                          f"windows worse than {REPLAY_RATIO:g} times the fit's {fit_rms * 1000:.3g} mm)"}  # fmt: skip
    return out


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


def _finish(prob, base, m, fitted, s, values, stderr, errors, spread, unobservable, step, window, extra) -> Fit:
    """The report and the plot data of a fit: the errors of the written profile (the unobservable
    fields as :func:`written_values` wrote them) and of the start; ``extra``: the timing terms, the
    contradicted firmware limits, what was written and the fields determined together."""
    pw, pa, v = _replayed(prob, m, fitted)
    bw, ba, _ = _replayed(prob, m, base)
    counted = _anchor_arrays(prob, window_anchors(prob))["counted"]
    ew, hw = _errors(pw, prob.pose)
    ea, _ = _errors(pa, prob.pose)
    bew, _ = _errors(bw, prob.pose)
    bea, _ = _errors(ba, prob.pose)
    free = s.fields if s is not None else ()
    report = {
        "rms_error_m": _rms(ew[counted]),
        "max_error_m": float(ew[counted].max()),
        "baseline_rms_error_m": _rms(bew[counted]),
        "baseline_max_error_m": float(bew[counted].max()),
        "rms_heading_error_rad": _rms(hw[counted]),
        "whole_rms_error_m": _rms(ea[1:]),
        "whole_max_error_m": float(ea[1:].max()),
        "baseline_whole_rms_error_m": _rms(bea[1:]),
        # the window error of the last fit, the unobservable fields where it held them
        "fit_rms_error_m": _rms(np.hypot(*s.r[: 2 * m.counted].reshape(2, -1))) if s is not None else None,
        # the written profile's window error measured as the fit measures it (with the offsets)
        "profile_fit_rms_error_m": window_error(prob, pw),
        "duration_s": float(prob.tau[-1] - prob.tau[0]),
        "commands": int(len(prob.t_raw)),
        "poses": int(len(prob.tau)),
        "windows": int(len(window_anchors(prob))),
        "window_s": window,
        "step_s": step,
        "fitted": dict(values),
        "stderr": dict(stderr),
        "unobservable": dict(unobservable),
        "kept": {f: w["value"] for f, w in extra["written"].items() if w["from"] == "start"},
        "written": {f: {k: w[k] for k in ("value", "from", "note", "stderr") if k in w} for f, w in extra["written"].items()},
        "combined": list(extra["combined"]),
        "contradicted": dict(extra["contradicted"]),
        "dropped": dict(extra["dropped"]),
        "timing": dict(extra["timing"]),
        "errors": {f: {**errors.get(f, {}), **({"bootstrap": spread[f]} if f in spread else {}), **_timing_terms(f, extra)}
                   for f in free},  # fmt: skip
        "fit": list(m.fields),
        "optimiser": {
            "method": "scipy.optimize.least_squares (trf)",
            "nfev": s.nfev if s is not None else 0,
            "status": s.status if s is not None else 0,
            "message": s.message if s is not None else "nothing to fit",
        },
        **unmoved(prob, v, fitted.command_latency),
    }
    plot = {"tau": prob.tau - prob.tau[0], "pose": prob.pose, "whole": pa, "baseline_whole": ba,
            "window_error": ew, "baseline_window_error": bew, "counted": counted}  # fmt: skip
    return Fit(fitted, dict(values), dict(stderr), report, plot, dict(unobservable))


def _timing_terms(field: str, extra) -> dict[str, float]:
    """The latency's timing terms in its ``errors`` (docs/identify.md, "Determined or not")."""
    if field != "command_latency":
        return {}
    t = extra["timing"]
    return {"resolution": t["resolution_s"], "jitter": math.hypot(t["pose_jitter_s"], t["command_jitter_s"])}


def replay_recording(
    profile: RobotProfile, t_cmd_ns: np.ndarray, u: np.ndarray, t_pose_ns: np.ndarray, x0, step: float = 0.004
) -> np.ndarray:
    """The poses at ``t_pose_ns`` of a robot under ``profile`` driven open loop by the commands,
    from x0 at the first pose time: a synthetic recording's poses (tests, docs/identify.md)."""
    rec = Recording("synthetic", "pose", np.asarray(t_pose_ns, np.int64), np.tile(np.asarray(x0, float), (len(t_pose_ns), 1)), "cmd", np.asarray(t_cmd_ns, np.int64), np.asarray(u, float))
    prob = prepare(rec, profile, step, window=1e9)
    replay = make_replay(prob, profile, ())[0]
    return np.asarray(replay(np.zeros(0))[1])

"""The open-loop replay of a recording through a profile (docs/identify.md, "The replay model",
"Windows"): the recorded command stream is replayed through a profile (``controllers.robot``,
exact ``unicycle_step``) and the predicted poses are compared with the recorded ones, over the
whole recording from its first pose and over re-anchored windows (each restarted from the
recorded pose at its start).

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
import math
import types
from typing import NamedTuple

import numpy as np

from lyapopt.errors import InputError

from ...laws import wrap
from ...profiles import RobotProfile
from ..recordings import Recording

FIELDS = ("command_latency", "wheel_limit", "wheel_acceleration", "linear_scale", "angular_scale")
# the other wheel dynamics (docs/robot-profile.md, "Wheel dynamics"), fitted when named by --fit
DYNAMICS = ("linear_acceleration", "linear_deceleration", "angular_acceleration", "wheel_time_constant")
FITTABLE = FIELDS + DYNAMICS
# the accelerations are fitted as log10 (m/s^2 or rad/s^2), from 10 (100 angular) when unlimited
LOG_FIELDS = {"wheel_acceleration": 10.0, "linear_acceleration": 10.0, "linear_deceleration": 10.0,
              "angular_acceleration": 100.0}  # fmt: skip
STILL_SPEED = 0.005  # m/s: a recorded robot slower than this (and STILL_TURN) does not move
STILL_TURN = 0.02  # rad/s
ZERO_COMMAND = 1e-3  # |u1| m/s or |u2| rad/s at or above this is a non-zero command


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

    velocities = _velocities(prob, base, fields)
    windows = _anchor_arrays(prob, window_anchors(prob))
    whole = _anchor_arrays(prob, np.array([0]))

    @jax.jit
    def replay(theta):
        v = velocities(theta)
        return _poses(prob, v, windows), _poses(prob, v, whole), v

    return replay, windows, whole


def _cutter(prob: Problem):
    """pieces(latency): each step cut at the shifted command edges inside it, (n, edges + 1)
    durations and (n, edges + 1, 2) commands; and ``edges``, the most shifted edges a step holds
    (the latency shifts them all alike)."""
    import jax.numpy as jnp

    h, n, m = prob.h, prob.n, len(prob.t_cmd)
    # held[i]: the command after i edges (zero before the first, the last one held on)
    held = jnp.asarray(np.concatenate([np.zeros((1, 2)), prob.u]))
    edges = max_edges(prob.t_cmd, h)
    starts = jnp.asarray(prob.t0 + h * np.arange(n))
    t_cmd = jnp.asarray(prob.t_cmd)

    def pieces(latency):
        e = t_cmd + latency
        i0 = jnp.searchsorted(e, starts, side="right")  # edges at or before the step's start
        j = i0[:, None] + jnp.arange(edges)[None, :]
        inside = jnp.clip(e[jnp.minimum(j, m - 1)], starts[:, None], starts[:, None] + h)
        cuts = jnp.where(j < m, inside, starts[:, None] + h)
        bounds = jnp.concatenate([starts[:, None], cuts, starts[:, None] + h], axis=1)
        which = jnp.minimum(i0[:, None] + jnp.arange(edges + 1)[None, :], m)
        return jnp.diff(bounds, axis=1), held[which]

    return pieces, edges


def _velocities(prob: Problem, base: RobotProfile, fields: tuple[str, ...]):
    """theta -> the true (v, omega) of each replay step (n, 2): ``base`` with ``fields`` at theta
    (the driver's truncation already applied in :func:`prepare`)."""
    import jax
    import jax.numpy as jnp

    from ...robot import works_per_wheel

    pieces, edges = _cutter(prob)
    plain = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
    plain["truncate"] = 0.0  # applied to the recorded commands in prepare()

    def velocities(theta):
        values = {f: _value(f, theta[i]) for i, f in enumerate(fields)}
        robot = types.SimpleNamespace(**{**plain, **values})
        durations, commands = pieces(values.get("command_latency", base.command_latency))
        step = _step(robot, edges, prob.h, works_per_wheel(robot))
        _, v = jax.lax.scan(step, (jnp.zeros(2), jnp.zeros(2)), (durations, commands))
        return v

    return velocities


def _step(robot, edges: int, h: float, per_wheel: bool):
    """One replay step for ``lax.scan``: (wheels, servo goals), (piece durations, commands) ->
    the carried state and the step's mean (v, omega)."""
    import jax.numpy as jnp

    from ...robot import applied, follow_integral, motion, servo_goals, wheel_commands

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

    return one


def _poses(prob: Problem, v, arr: dict[str, np.ndarray]):
    """The predicted poses at the pose times (N, 3) under the step velocities ``v``, each run
    restarted from the recorded pose at the anchors of ``arr`` (:func:`_anchor_arrays`)."""
    import jax
    import jax.numpy as jnp

    from ...robot import unicycle_step

    def one(x, inp):
        reset, a, dt, vk = inp
        start = jnp.where(reset, a, x)
        return unicycle_step(start, vk, dt), x

    _, x_pre = jax.lax.scan(one, jnp.asarray(prob.pose[0]), (arr["reset"], arr["a_state"], arr["dt"], v))
    k = arr["k_j"]
    start = jnp.where(arr["use_anchor"][:, None], jnp.asarray(arr["a_state"])[k], x_pre[k])
    return unicycle_step(start.T, v[k].T, jnp.asarray(arr["dt_j"])).T


def _errors(pred: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = pred - pose
    return np.hypot(d[:, 0], d[:, 1]), wrap(d[:, 2], np)


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e**2))) if e.size else math.nan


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


def replay_recording(
    profile: RobotProfile, t_cmd_ns: np.ndarray, u: np.ndarray, t_pose_ns: np.ndarray, x0, step: float = 0.004
) -> np.ndarray:
    """The poses at ``t_pose_ns`` of a robot under ``profile`` driven open loop by the commands,
    from x0 at the first pose time: a synthetic recording's poses (tests, docs/identify.md)."""
    rec = Recording("synthetic", "pose", np.asarray(t_pose_ns, np.int64), np.tile(np.asarray(x0, float), (len(t_pose_ns), 1)), "cmd", np.asarray(t_cmd_ns, np.int64), np.asarray(u, float))
    prob = prepare(rec, profile, step, window=1e9)
    replay = make_replay(prob, profile, ())[0]
    return np.asarray(replay(np.zeros(0))[1])

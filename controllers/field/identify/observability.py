"""What a recording determines (docs/identify.md, "Determined or not", "What is written"): a
recording with no motion is refused, the fields its commands do not excite are set aside before
any fit and those a fit does not determine by structure after it; the limits of a profile's
firmware path the recorded robot exceeds are dropped (docs/robot.md, "The firmware path"); and
per field not determined, the value written and where it comes from.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lyapopt.errors import InputError

from ...profiles import RobotProfile
from ...robot import wheel_speed
from .fit import Solved, _replayed
from .replay import ZERO_COMMAND, Problem, _value, window_error
from .uncertainty import DEGENERATE, _unit

# determined or not (docs/identify.md, "Determined or not")
MOTION_DISTANCE = 0.01  # m: poses all this close to the first (and MOTION_TURN) show no motion
MOTION_TURN = 0.05  # rad
EXCITED_S = 0.5  # s of linear (angular) commands the linear (angular) fields need
LINEAR_FIELDS = ("linear_scale", "linear_acceleration", "linear_deceleration")
ANGULAR_FIELDS = ("angular_scale", "angular_acceleration")
LIMIT_S = 0.3  # s of commands asking a wheel for more than LIMIT_MARGIN times the fitted limit
LIMIT_MARGIN = 1.02
RAMP_S = 0.2  # s the wheels must spend ramping at the fitted acceleration
TRADES = "it trades exactly against"
# what the data support (docs/identify.md, "What is written")
SEEN_S = 0.2  # s: the robot's speeds seen in the poses, each over this span of poses
FIRMWARE_MARGIN = 1.1  # a firmware limit the seen speeds exceed by this (the scales unknown) is dropped
REPLAY_RATIO = 1.5  # the written profile replays within this times the fit's own window error
TIE = 1.01  # a candidate value within this factor of the best window error replays as well
# the limits of the profile's firmware path that a recording can contradict (docs/robot.md)
FIRMWARE_LIMITS = ("body_max_linear", "body_max_angular", "servo_limit", "wheel_limit")
# fields that may be None (no limit): a limit not determined may be written as None
LIMIT_FIELDS = ("wheel_limit", "wheel_acceleration", "linear_acceleration", "linear_deceleration", "angular_acceleration")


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

    from ...robot import wheel_commands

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

    out = _combined_or_kept(start, set_aside, unobservable, tied)
    if fit_rms is None:
        return out
    context = {f: (w["value"] if w["from"] == "combined" else set_aside.get(f, w["value"])) for f, w in out.items()}
    for f in [f for f in LIMIT_FIELDS if f in out and out[f]["from"] == "start" and f in set_aside]:
        _choose_limit(prob, start, values, f, out, context, error)
    _take_fit_values(out, set_aside, error, fit_rms)
    return out


def _combined_or_kept(start: RobotProfile, set_aside, unobservable, tied) -> dict[str, dict[str, Any]]:
    """The first choice of :func:`written_values`: ``combined`` for a field that trades exactly
    against others (the fit's value), else ``start``'s value."""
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
    return out


def _limit_options(prob: Problem, start: RobotProfile, values, f: str, context) -> list[tuple[str, Any]]:
    """The candidate values of the limit ``f``: the start's (for the wheel limit only where the
    robot was not seen faster), the fastest wheel speed seen (the wheel limit) and none."""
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
    return options


def _choose_limit(prob: Problem, start: RobotProfile, values, f: str, out, context, error) -> None:
    """The limit ``f`` at the option of :func:`_limit_options` that replays best (the first on a
    TIE), in ``context`` and, where it is not the start's, in ``out``."""
    begin = getattr(start, f)
    scored = [(name, x, error({**context, f: x})) for name, x in _limit_options(prob, start, values, f, context)]
    best = min(e for _, _, e in scored)
    name, x, _ = next(o for o in scored if o[2] <= best * TIE + 1e-12)
    context[f] = x
    if name == "seen":
        out[f] = {"value": x, "from": name, "note": f"written as {x:.4g}, the fastest wheel speed the robot was seen to do"}
    elif name == "none" and begin is not None:
        out[f] = {"value": None, "from": name, "note": "written as none (no limit): it replays the recording best"}


def _take_fit_values(out, set_aside, error, fit_rms: float) -> None:
    """While the written profile replays worse than REPLAY_RATIO times ``fit_rms``, the field
    whose fit's value helps most takes it (``fit``)."""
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

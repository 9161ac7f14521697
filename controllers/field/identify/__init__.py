"""Fitting a robot profile to a recorded run (docs/identify.md): the recorded command stream is
replayed open loop through a profile (:mod:`.replay`; docs/identify.md, "The replay model",
"Windows"), the chosen fields are fitted to the window residuals (:mod:`.fit`; "The fit"), each
is judged determined or not by the recording, by its structure (:mod:`.observability`) and by its
stated error (:mod:`.uncertainty`; "Determined or not"), and the fields not determined are
written as the recording supports (:mod:`.observability`; "What is written").

Here: :func:`identify`, the rounds of fits that set fields aside, and its report. The precision
thresholds RELATIVE_ERROR and LATENCY_ERROR are looked up here, when :func:`identify` runs.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from lyapopt.errors import InputError

from ...profiles import RobotProfile
from ..recordings import Recording
from .fit import (
    ACCELERATION_LOG10,
    RESTART_GAIN,
    Model,
    Solved,
    _quantum_cell,
    _replayed,
    _start,
    model,
    parse_fields,
    solve,
    theta_of,
)
from .observability import (
    ANGULAR_FIELDS,
    EXCITED_S,
    FIRMWARE_LIMITS,
    FIRMWARE_MARGIN,
    LIMIT_FIELDS,
    LIMIT_MARGIN,
    LIMIT_S,
    LINEAR_FIELDS,
    MOTION_DISTANCE,
    MOTION_TURN,
    RAMP_S,
    REPLAY_RATIO,
    SEEN_S,
    TIE,
    TRADES,
    _binding,
    contradicted_limits,
    excitation,
    refuse_still,
    seen_motion,
    seen_wheels,
    sustained,
    tied_groups,
    written_values,
)
from .replay import (
    DYNAMICS,
    FIELDS,
    FITTABLE,
    LOG_FIELDS,
    STILL_SPEED,
    STILL_TURN,
    ZERO_COMMAND,
    Problem,
    _anchor_arrays,
    _errors,
    _rms,
    _value,
    make_replay,
    max_edges,
    prepare,
    replay_recording,
    unmoved,
    window_anchors,
    window_error,
)
from .uncertainty import BOOTSTRAP, DEGENERATE, _stated, _timing_terms, bootstrap, standard_errors, timing

__all__ = [
    "ACCELERATION_LOG10", "ANGULAR_FIELDS", "BOOTSTRAP", "DEGENERATE", "DYNAMICS", "EXCITED_S", "FIELDS",
    "FIRMWARE_LIMITS", "FIRMWARE_MARGIN", "FITTABLE", "LATENCY_ERROR", "LIMIT_FIELDS", "LIMIT_MARGIN", "LIMIT_S",
    "LINEAR_FIELDS", "LOG_FIELDS", "MOTION_DISTANCE", "MOTION_TURN", "RAMP_S", "RELATIVE_ERROR", "REPLAY_RATIO",
    "RESTART_GAIN", "SEEN_S", "STILL_SPEED", "STILL_TURN", "TIE", "TRADES", "ZERO_COMMAND",
    "Fit", "Model", "Problem", "Solved",
    "bootstrap", "contradicted_limits", "excitation", "identify", "make_replay", "max_edges", "model",
    "parse_fields", "prepare", "refuse_still", "replay_recording", "seen_motion", "seen_wheels", "solve",
    "standard_errors", "sustained", "theta_of", "tied_groups", "timing", "unmoved", "window_anchors",
    "window_error", "written_values",
]  # fmt: skip

# the precision round (docs/identify.md, "Determined or not"), read from this module at each call
RELATIVE_ERROR = 0.1  # a field whose stated error exceeds this share of its value is not determined
LATENCY_ERROR = 0.01  # s, the same for the latency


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


class _Rounds(NamedTuple):
    """What the rounds of :func:`_rounds` leave: the last fit (None: nothing left to fit), its
    errors and bootstrap spread, the fields found to trade exactly, and the stated error of each
    field dropped as too loose, when dropped."""

    s: Solved | None
    errors: dict
    spread: dict
    tied: list
    loose: dict[str, float]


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
    times = timing(rec, step)
    r = _rounds(prob, m, start, fields, unobservable, times, max_nfev, replicates, seed)
    fitted, values, stderr, written = _written_profile(prob, m, base, start, fields, r, unobservable, times)
    extra = {"timing": times, "contradicted": contradicted, "dropped": {f: getattr(base, f) for f in contradicted},
             "written": written, "combined": [{"fields": {f: written[f]["value"] for f in g}, "trade": g} for g in r.tied
                                              if all(written.get(f, {}).get("from") == "combined" for f in g)]}  # fmt: skip
    return _finish(prob, base, m, fitted, r.s, values, stderr, r.errors, r.spread, unobservable, step, window, extra)


def _rounds(prob: Problem, m: Model, start: RobotProfile, fields, unobservable: dict[str, str], times,
            max_nfev: int, replicates: int, seed: int) -> _Rounds:  # fmt: skip
    """The rounds of :func:`identify`: fit the fields not in ``unobservable``, add to it those the
    fit does not determine (by structure, else by their stated error), refit the rest with them
    held where the fit put them; until a fit sets none aside."""
    held = np.clip(np.array([_start(f, start) for f in fields], float), m.lo, m.hi)
    free = tuple(f for f in fields if f not in unobservable)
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
    return _Rounds(s, errors, spread, tied, loose)


def _too_loose(s: Solved, stderr: dict[str, float]) -> dict[str, str]:
    """Fields whose stated error exceeds RELATIVE_ERROR of their value (LATENCY_ERROR s for the latency)."""
    out = {}
    for f, e in stderr.items():
        limit = LATENCY_ERROR if f == "command_latency" else RELATIVE_ERROR * abs(s.values[f])
        if not e <= limit:
            what = f"{LATENCY_ERROR * 1000:g} ms" if f == "command_latency" else f"{RELATIVE_ERROR:.0%} of its value"
            out[f] = f"its error +-{e:.3g} is more than {what} (fitted {s.values[f]:.4g})"
    return out


def _written_profile(prob: Problem, m: Model, base: RobotProfile, start: RobotProfile, fields, r: _Rounds,
                     unobservable: dict[str, str], times):  # fmt: skip
    """(the fitted profile, the determined values, their stated errors, what is written): the
    values of the last fit of :func:`_rounds` and, for the fields not determined, those of
    :func:`written_values` (a value written at the fit's keeps the too large error it had there)."""
    s = r.s
    values = _quantum_cell(start, s.values) if s is not None else {}
    stderr = _stated(s, start, r.errors, r.spread, times) if s is not None else {}
    set_aside = {f: _value(f, s.theta_all[i]) for i, f in enumerate(fields) if f in unobservable} if s is not None else {}
    fit_rms = _rms(np.hypot(*s.r[: 2 * m.counted].reshape(2, -1))) if s is not None else None
    written = written_values(prob, m, start, values, set_aside, unobservable, r.tied, fit_rms)
    for f, w in written.items():  # a value written at the fit's keeps the (too large) error it had there
        if w["from"] == "fit" and f in r.loose:
            w["stderr"] = r.loose[f]
    fitted = start.replace(name=f"{base.name}+fitted", **values, **{f: w["value"] for f, w in written.items()})
    return fitted, values, stderr, written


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

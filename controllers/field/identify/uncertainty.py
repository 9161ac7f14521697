"""The stated errors of a fit (docs/identify.md, "Determined or not"): the Gauss-Newton error, the
windows' sandwich and jackknife, the block bootstrap's spread; for the latency the timing terms
the recording shows (the replay's step / sqrt 12, the delivery jitter of its stamps).
"""

from __future__ import annotations

import math

import numpy as np

from ...profiles import RobotProfile
from ..recordings import Recording
from .fit import Solved
from .replay import LOG_FIELDS, _value

DEGENERATE = 1e-9  # the normalised curvature's eigenvalue ratio below which a direction is flat
BOOTSTRAP = 0  # default block-bootstrap replicates (0: the jackknife alone)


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


def _timing_terms(field: str, extra) -> dict[str, float]:
    """The latency's timing terms in its ``errors`` (docs/identify.md, "Determined or not")."""
    if field != "command_latency":
        return {}
    t = extra["timing"]
    return {"resolution": t["resolution_s"], "jitter": math.hypot(t["pose_jitter_s"], t["command_jitter_s"])}

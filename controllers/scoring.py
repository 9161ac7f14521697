"""Closed-loop scoring of candidates: each V over a documented set of initial conditions."""

from __future__ import annotations

import numpy as np

from .laws import GradientGains
from .presets import Preset
from .reference import ratio_summary, reference_times
from .simulator import Settings, simulate
from .starts import ring_starts as ring_starts


def stop_summary(t_stop, final_error, final_heading, tol_position: float, tol_heading: float) -> dict:
    """Where the runs (arrays over starts) really stop: how many stopped, the share of those whose
    true resting pose is within the tolerance, the largest true distance to the goal among them
    (m; inf if none stopped) and the median stop decision time (s)."""
    t_stop, error, heading = (np.asarray(a, dtype=float) for a in (t_stop, final_error, final_heading))
    stopped = np.isfinite(t_stop)
    inside = stopped & (error <= tol_position) & (heading <= tol_heading)
    count = int(stopped.sum())
    return {
        "stopped": count,
        "stops_inside": float(inside.sum() / count) if count else 0.0,
        "worst_stop_error": float(error[stopped].max()) if count else float("inf"),
        "median_t_stop": float(np.median(t_stop)),
    }


def summarize_runs(t_conv, chattering, max_u1, max_u2, reference=None, stops: dict | None = None) -> dict:
    """One candidate's runs (arrays over its starts): converged count, median and worst t_conv
    (the true pose within the tolerance for good; inf when a start does not end there), median
    chattering, largest applied inputs, with ``reference`` (the time reference per start,
    :mod:`controllers.reference`) the median and worst of t_conv / reference, and ``stops``
    (:func:`stop_summary`) merged in. The summary that ``score --closed-loop`` and ``tune``'s
    report print."""
    t = np.asarray(t_conv, dtype=float)
    ratio = {}
    if reference is not None:
        r = ratio_summary(t, reference)
        ratio = {"median_ratio": float(r["median_ratio"]), "worst_ratio": float(r["worst_ratio"])}
    return {
        "converged": int(np.isfinite(t).sum()),
        "starts": int(t.size),
        "median_t_conv": float(np.median(t)),
        "worst_t_conv": float(np.max(t)),
        "chattering": float(np.median(chattering)),
        "max_u1": float(np.max(max_u1)),
        "max_u2": float(np.max(max_u2)),
        **ratio,
        **(stops or {}),
    }


def vfile_arguments(vf, batch: int) -> dict:
    """``simulate``'s V, v_params (repeated over ``batch`` runs) and gains of a V file with a
    ``controller`` section (``controllers.spec.file_spec``): the shipped V file's law over a start set."""
    from .spec import file_spec

    params = file_spec(vf).law_params(vf.params, batch)
    return dict(V=vf.family.V, v_params=params.v_params, gains=params.gains)


def closed_loop_scores(V, params: dict, preset: Preset, settings: Settings, starts: np.ndarray) -> list[dict]:
    """Per candidate (leading axis of params): converged count, median and worst t_conv (inf when
    a start does not converge), median chattering, largest applied inputs; one batched call."""
    count = int(np.shape(next(iter(params.values())))[0])
    n = len(starts)
    tiled = {k: np.repeat(np.asarray(v), n, axis=0) for k, v in params.items()}
    x0 = np.tile(starts, (count, 1))
    gains = GradientGains(preset.gamma, preset.k1, preset.k2, preset.omega)
    m, _ = simulate(settings, x0, V=V, v_params=tiled, gains=gains, shard=True)
    keys = ("t_conv", "chattering", "max_u1", "max_u2")
    per = {k: np.asarray(v).reshape(count, n) for k, v in m._asdict().items()}
    reference = reference_times(starts, settings.robot)["rotate_drive_rotate"]
    tol = (settings.tol_position, settings.tol_heading)
    return [
        summarize_runs(
            *(per[k][c] for k in keys),
            reference=reference,
            stops=stop_summary(per["t_stop"][c], per["final_error"][c], per["final_heading"][c], *tol),
        )
        for c in range(count)
    ]


def pareto_mask(points: np.ndarray) -> np.ndarray:
    """True for the rows of ``points`` (to be minimised in every column) that no other row dominates."""
    pts = np.asarray(points, dtype=float)
    keep = np.ones(len(pts), bool)
    for i in range(len(pts)):
        dominated = np.all(pts <= pts[i], axis=1) & np.any(pts < pts[i], axis=1)
        keep[i] = not dominated.any()
    return keep

"""Closed-loop scoring of candidates: each V over a documented set of initial conditions."""

from __future__ import annotations

import math

import numpy as np

from .laws import GradientGains
from .presets import PUBLISHED_START, Preset
from .simulator import Settings, simulate

RING_RADIUS = 0.707  # m


def ring_starts(n: int, radius: float = RING_RADIUS) -> np.ndarray:
    """The published start plus n - 1 positions equally spaced on a circle of ``radius`` around the
    goal (angles 0, 360/(n-1), ... degrees), heading 0; shape (n, 3)."""
    if n < 1:
        raise ValueError(f"--starts must be >= 1, got {n}")
    ang = 2 * math.pi * np.arange(n - 1) / max(n - 1, 1)
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(n - 1)], axis=1)
    return np.concatenate([np.array([PUBLISHED_START]), ring])


def closed_loop_scores(V, params: dict, preset: Preset, settings: Settings, starts: np.ndarray) -> list[dict]:
    """Per candidate (leading axis of params): converged count, median and worst t_conv (inf when
    a start does not converge), median chattering, largest applied inputs; one batched call."""
    count = int(np.shape(next(iter(params.values())))[0])
    n = len(starts)
    tiled = {k: np.repeat(np.asarray(v), n, axis=0) for k, v in params.items()}
    x0 = np.tile(starts, (count, 1))
    gains = GradientGains(preset.gamma, preset.k1, preset.k2, preset.omega)
    m, _ = simulate(settings, x0, V=V, v_params=tiled, gains=gains, shard=True)
    t = np.asarray(m.t_conv).reshape(count, n)
    chat = np.asarray(m.chattering).reshape(count, n)
    return [
        {
            "converged": int(np.isfinite(t[c]).sum()),
            "starts": n,
            "median_t_conv": float(np.median(t[c])),
            "worst_t_conv": float(np.max(t[c])),
            "chattering": float(np.median(chat[c])),
            "max_u1": float(np.asarray(m.max_u1).reshape(count, n)[c].max()),
            "max_u2": float(np.asarray(m.max_u2).reshape(count, n)[c].max()),
        }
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

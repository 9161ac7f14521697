"""Start sets for closed-loop scoring and tuning: the initial states every candidate or
configuration is simulated from.

``ring32`` (the default of ``lyapopt tune``): 8 positions on the circle of radius 0.707 m around
the goal (the distance of the published start, docs/math.md section 5), at angles 0, 45, ..., 315
degrees, times 4 headings 0, 90, 180 and -90 degrees; position-major order, shape (32, 3).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable

import numpy as np

from lyapopt.defaults import START_SET_HELP
from lyapopt.errors import InputError

RING_RADIUS = 0.707  # m
RING_ANGLES = tuple(range(0, 360, 45))  # degrees, position on the ring
RING_HEADINGS = (0, 90, 180, -90)  # degrees


def ring(radius: float = RING_RADIUS, angles=RING_ANGLES, headings=RING_HEADINGS) -> np.ndarray:
    """Positions on a circle around the goal times headings; shape (len(angles) * len(headings), 3)."""
    rows = [
        (radius * math.cos(math.radians(a)), radius * math.sin(math.radians(a)), math.radians(h))
        for a in angles
        for h in headings
    ]
    return np.array(rows, dtype=float)


def ring32() -> np.ndarray:
    """The default start set: 8 ring positions x 4 headings, shape (32, 3) (m, m, rad)."""
    return ring()


def published() -> np.ndarray:
    """The published start (-0.5, -0.5, 0) alone, shape (1, 3) (docs/math.md section 5)."""
    from .presets import PUBLISHED_START

    return np.array([PUBLISHED_START], dtype=float)


def ring_starts(n: int, radius: float = RING_RADIUS) -> np.ndarray:
    """The start set of ``score --closed-loop``: the published start plus n - 1 positions equally
    spaced on the ring (bearings 0, 360/(n-1), ... degrees), heading 0; shape (n, 3)."""
    if n < 1:
        raise InputError(f"ring:N needs N >= 1, got {n}")
    angles = tuple(360.0 * i / max(n - 1, 1) for i in range(n - 1))
    return np.concatenate([published(), ring(radius, angles, headings=(0,)).reshape(-1, 3)])


def ring8() -> np.ndarray:
    """8 ring positions with heading 0 (a cheap set for quick runs), shape (8, 3)."""
    return ring(headings=(0,))


START_SETS: dict[str, Callable[[], np.ndarray]] = {"ring32": ring32, "ring8": ring8, "published": published}


def load_csv(path: str) -> np.ndarray:
    """Initial states from a CSV file: one start per row, columns x, y, theta (m, m, rad); a
    header row is allowed. Errors name the file, the row and what is wrong."""
    rows = []
    with open(path, newline="") as fh:
        for i, row in enumerate(csv.reader(fh), start=1):
            cells = [c.strip() for c in row if c.strip()]
            if not cells:
                continue
            try:
                values = [float(c) for c in cells]
            except ValueError:
                if i == 1 and not rows:
                    continue  # header
                raise InputError(f"{path}: row {i}: expected numbers x,y,theta, got {row!r}") from None
            if len(values) != 3 or not all(math.isfinite(v) for v in values):
                raise InputError(f"{path}: row {i}: expected three finite numbers x,y,theta, got {row!r}")
            rows.append(values)
    if not rows:
        raise InputError(f"{path}: no starts (expected rows x,y,theta)")
    return np.array(rows, dtype=float)


def get_starts(spec: str) -> np.ndarray:
    """A start set (the one meaning of ``--starts`` in every command): by name (START_SETS),
    ``ring:N`` (:func:`ring_starts`) or from a CSV file; shape (S, 3)."""
    if spec in START_SETS:
        return START_SETS[spec]()
    if spec.startswith("ring:"):
        try:
            n = int(spec[5:])
        except ValueError:
            raise InputError(f"start set {spec!r}: ring:N needs a whole number N >= 1") from None
        return ring_starts(n)
    if os.path.exists(spec):
        return load_csv(spec)
    raise InputError(f"unknown start set {spec!r}: use {START_SET_HELP}")

"""The published parameter sets P1 to P4 (MATH.md section 5)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

PUBLISHED_START = (-0.5, -0.5, 0.0)  # m, m, rad
PUBLISHED_OMEGA = 2 * math.pi  # rad/s (eps = 1 s)
PUBLISHED_GAMMA = 0.05


class Preset(NamedTuple):
    name: str
    alpha: float  # V = V_alpha
    k1: float
    k2: float
    tol_position: float  # m
    tol_heading: float = 0.05  # rad
    gamma: float = PUBLISHED_GAMMA
    omega: float = PUBLISHED_OMEGA
    x0: tuple[float, float, float] = PUBLISHED_START

    def valpha_params(self) -> dict[str, np.ndarray]:
        return {"alpha": np.array(self.alpha)}


PRESETS: dict[str, Preset] = {
    "P1": Preset("P1", 1.0, 0.5, 8.0, 0.005),
    "P2": Preset("P2", 1.0, 1 / math.sqrt(2), 4 * math.sqrt(2), 0.005),
    "P3": Preset("P3", 4.0, 0.5, 8.0, 0.03),
    "P4": Preset("P4", 10.0, 0.5, 8.0, 0.03),
}


def get_preset(name: str) -> Preset:
    try:
        return PRESETS[name.upper()]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}") from None

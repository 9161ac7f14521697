"""The published parameter sets P1 to P4 (docs/math.md section 5)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from lyapopt.errors import InputError

from .controller import Mode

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

    def gains(self):
        from .laws import GradientGains

        return GradientGains(self.gamma, self.k1, self.k2, self.omega)

    def spec(self, period: float):
        """The preset as a controller (``controllers.spec.ControllerSpec``): sampling mode, its gains
        and tolerances at the controller ``period``, the Burger's box and profile, the default stop
        rule; what the robot node runs for ``preset:=P1`` with no V file."""
        from .profiles import BURGER
        from .spec import ControllerSpec

        return ControllerSpec(
            self.gains(), Mode.SAMPLING, period, BURGER.max_linear, BURGER.max_angular, self.tol_position,
            self.tol_heading, robot=BURGER,
        )  # fmt: skip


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
        raise InputError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}") from None


def simulate_preset(preset: str | Preset, x0=None, seed: int = 0, **settings):
    """One closed loop of a published preset: V_alpha, its gains and tolerances, from ``x0``
    (default the published start); ``settings`` are further Settings fields (mode, dt_ctrl,
    horizon, realism, block, log, ...). Returns ``simulate``'s (Metrics, Trajectory)."""
    from lyapopt.candidates import VALPHA

    from .simulator import Settings, simulate

    p = get_preset(preset) if isinstance(preset, str) else preset
    settings = {"tol_position": p.tol_position, "tol_heading": p.tol_heading, **settings}
    return simulate(
        Settings(**settings),
        np.array([p.x0 if x0 is None else x0], dtype=float),
        V=VALPHA.V,
        v_params={"alpha": np.array([p.alpha])},
        gains=p.gains(),
        seed=seed,
    )

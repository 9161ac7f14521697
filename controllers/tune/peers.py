"""The peers tuned as the gradient law is (docs/tune.md, "Peers"): the search space of a law
without V, whose gains are searched by the same CMA-ES (``search.tune``) on the same objective
(starts, horizon, plants, noise, stop rule and statistic).

A point z of a peer's space holds the logarithms of its coordinates, each in a range; the
coordinates are the law's gains, but where a law's gains must keep an order:

- ``astolfi``: (k_rho, k_alpha - k_rho, -k_beta), so that k_alpha > k_rho > 0 > k_beta holds
  everywhere in the box (docs/math.md section 6);
- ``aicardi``: (g, k, h);
- ``graceful``: its eleven constants; v_min is taken at most v_max.

The optimiser works in the unit cube of z, as for the gradient law (``space.Space``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import numpy as np

from lyapopt.errors import InputError

from ..controller import Mode
from ..laws import LAWS, AicardiGains, AstolfiGains, GracefulGains
from .objective import Evaluation, Objective, score_runs
from .space import UnitBox


class LawConfigs(NamedTuple):
    """A batch of C configurations of a law without V: its gains, each field of shape (C,)."""

    gains: Any


def _astolfi(c: dict) -> AstolfiGains:
    return AstolfiGains(c["k_rho"], c["k_rho"] + c["k_alpha_over_k_rho"], -c["minus_k_beta"])


def _astolfi_coordinates(g: AstolfiGains) -> dict:
    return {"k_rho": g.k_rho, "k_alpha_over_k_rho": g.k_alpha - g.k_rho, "minus_k_beta": -g.k_beta}


def _fields_of(gains: Any) -> dict:
    return gains._asdict()


def _graceful(c: dict) -> GracefulGains:
    return GracefulGains(**{**c, "v_min": np.minimum(c["v_min"], c["v_max"])})


@dataclass(frozen=True)
class LawSpace(UnitBox):
    """The gains of law ``law`` searched in log over ``ranges`` ((coordinate, low, high), each
    0 < low < high), decoded by ``gains_of`` (coordinates -> the law's gains) and encoded by
    ``coordinates_of`` (its inverse)."""

    law: str
    ranges: tuple[tuple[str, float, float], ...]
    gains_of: Callable[[dict], Any]
    coordinates_of: Callable[[Any], dict]

    def __post_init__(self) -> None:
        for name, lo, hi in self.ranges:
            if not (0 < lo < hi and math.isfinite(hi)):
                raise InputError(f"{self.law} range of {name} must satisfy 0 < lo < hi < inf, got ({lo}, {hi})")

    family = None  # no V

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"log_{name}" for name, _, _ in self.ranges)

    @property
    def dim(self) -> int:
        return len(self.ranges)

    def bounds(self) -> np.ndarray:
        return np.log(np.array([(lo, hi) for _, lo, hi in self.ranges], dtype=float))

    def decode(self, z: np.ndarray, mode: Mode | str = Mode.SAMPLING) -> LawConfigs:
        """The configurations of points z (C, D); the mode is not the law's (it has none)."""
        z = np.atleast_2d(np.asarray(z, float))
        values = {name: np.exp(z[:, i]) for i, (name, _, _) in enumerate(self.ranges)}
        return LawConfigs(self.gains_of(values))

    def encode(self, gains: Any) -> np.ndarray:
        """The point z of the law's gains, each coordinate clipped into its range."""
        c = self.coordinates_of(gains)
        return np.array([math.log(min(max(float(c[name]), lo), hi)) for name, lo, hi in self.ranges])

    def default_point(self) -> np.ndarray:
        """The point of the law's default gains (``default_gains``: docs/math.md section 6)."""
        return self.encode(LAWS[self.law].default_gains)

    def evaluate(self, objective: Objective, configs: LawConfigs, mode: Mode | str, horizon: float | None = None):
        return evaluate_law(objective, self.law, configs.gains, horizon)


def evaluate_law(objective: Objective, law: str, gains: Any, horizon: float | None = None) -> Evaluation:
    """Every configuration of a law without V (``gains``, fields (C,)) from every start under
    every robot of the objective, scored as ``objective.evaluate`` scores the gradient law's."""
    count = len(np.atleast_1d(gains[0]))

    def batch(n: int) -> dict:
        return {"gains": type(gains)(*(np.repeat(np.atleast_1d(g), n) for g in gains))}

    def settings(robot):
        return dataclasses.replace(objective.settings(Mode.SAMPLING, robot, horizon), controller=law)

    return score_runs(objective, count, batch, settings)


PEER_SPACES: dict[str, LawSpace] = {
    "astolfi": LawSpace(
        "astolfi",
        (("k_rho", 0.1, 20.0), ("k_alpha_over_k_rho", 0.1, 40.0), ("minus_k_beta", 0.05, 20.0)),
        _astolfi,
        _astolfi_coordinates,
    ),
    "aicardi": LawSpace(
        "aicardi", (("g", 0.1, 20.0), ("k", 0.1, 20.0), ("h", 0.05, 20.0)), lambda c: AicardiGains(**c), _fields_of
    ),
    "graceful": LawSpace(
        "graceful",
        (
            ("k_phi", 0.1, 10.0),
            ("k_delta", 0.1, 10.0),
            ("beta", 0.01, 10.0),
            ("lam", 0.5, 4.0),
            ("slowdown_radius", 0.01, 2.0),  # m
            ("v_min", 0.001, 0.2),  # m/s
            ("v_max", 0.05, 1.0),  # m/s
            ("w_max", 0.2, 5.0),  # rad/s
            ("rotate_radius", 0.0005, 0.05),  # m; peer_space: within the stop radius
            ("rotate_gain", 0.1, 10.0),
            ("w_min_rotate", 0.01, 1.0),  # rad/s
        ),
        _graceful,
        _fields_of,
    ),
}


def peer_space(law: str, error: type[Exception] = InputError, stop_radius: float | None = None) -> LawSpace:
    """The search space of a peer by its law's name (PEER_SPACES); with ``stop_radius`` (m), the
    distance within which the stop rule can end a run (``stop_radius``), the graceful law's final
    rotation starts within 5 % to 95 % of it, so that it turns in place where the stop rule can
    end it, not outside (where, without noise, it would turn there for ever)."""
    if law not in PEER_SPACES:
        raise error(f"a tuned peer must be one of {', '.join(PEER_SPACES)}, got {law!r}")
    space = PEER_SPACES[law]
    if stop_radius is None or law != "graceful":
        return space
    ranges = tuple(
        (n, 0.05 * stop_radius, 0.95 * stop_radius) if n == "rotate_radius" else (n, lo, hi) for n, lo, hi in space.ranges
    )
    return dataclasses.replace(space, ranges=ranges)


def stop_radius(tol_position: float, stop: Any) -> float:
    """The distance to the goal (m) within which the stop rule ends a run: the tolerance, less the
    rule's margin unless it stops at once (docs/math.md section 2, "Stopping")."""
    return tol_position if stop.immediate else tol_position - stop.margin

"""The robust closed-loop objective of ``lyapopt tune`` (MATH.md sections 2, 4 and 5).

Every configuration is simulated from every start of the start set (and, with realism, under every
realism sample); each run gives an *effective time*

    t_eff = t_conv                                   if the run reaches the tolerance within T,
    t_eff = T (1 + log10 max(1, d)),  d = max(e / tol_position, h / tol_heading)   otherwise,

with e, h the final position and heading errors at the objective horizon T. t_eff is continuous
at the tolerance boundary (d = 1 gives T) and keeps ranking runs that never converge by how far
they got (d = 100, half a metre away at tol 5 mm, gives 3 T). The objective of a configuration is a
robust statistic of its effective times (default ``cvar``: the mean of the worst quarter), plus
``chattering_weight`` times the median chattering (m/s^2, the simulator's total variation of u_1
per second of motion):

    f = statistic(t_eff over starts x realism samples) + w_chat * median(chattering).

Realism samples are common random numbers: drawn once from a seed and held fixed over the whole
search, each with its own noise seed, so every configuration meets the same robots (truncation,
latencies, dead zone, noise level). The pose-noise sequence of a run is fixed by the sample's seed
and the run's place in the batch (population slot, start): it repeats over generations but differs
between slots, since the simulator derives one key per run from the seed. Each sample is a
static ``controllers.Realism``, hence its own simulator call (and compile).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controllers import GradientGains, Realism, Settings, simulate
from controllers.robot import Limits

from ..candidates import QUADRATIC
from .space import Configs

# The robot of the realism target: TurtleBot3 driver truncation to 0.01, 10 ms pose
# latency (motion capture to controller), 1 mm pose noise.
ROBOT = Realism(truncate=True, pose_latency=0.01, pose_noise=0.001)

# Ranges of the random realism samples (uniform; latencies rounded to the controller period).
REALISM_RANGES = {
    "pose_latency": (0.0, 0.02),  # s
    "command_latency": (0.0, 0.01),  # s
    "pose_noise": (0.0, 0.002),  # m
    "heading_noise": (0.0, 0.01),  # rad
    "dead_zone": (0.0, 0.005),  # m/s
}


def _cvar(t: np.ndarray) -> np.ndarray:
    k = max(1, math.ceil(t.shape[1] / 4))
    return np.sort(t, axis=1)[:, -k:].mean(axis=1)


STATISTICS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "cvar": _cvar,  # mean of the worst quarter (conditional value at risk at 75 %)
    "worst": lambda t: t.max(axis=1),
    "p90": lambda t: np.quantile(t, 0.9, axis=1),
    "median": lambda t: np.median(t, axis=1),
}


def effective_times(
    t_conv: np.ndarray, final_error: np.ndarray, final_heading: np.ndarray, settings: Settings
) -> np.ndarray:
    """t_eff per run (see the module docstring); any shape, s."""
    d = np.maximum(final_error / settings.tol_position, final_heading / settings.tol_heading)
    penalty = settings.horizon * (1.0 + np.log10(np.maximum(d, 1.0)))
    return np.where(np.isfinite(t_conv), t_conv, penalty)


def realism_samples(count: int, seed: int, dt_ctrl: float) -> tuple[Realism, ...]:
    """The fixed robustness set: ROBOT first, then count - 1 draws from REALISM_RANGES (all with
    command truncation), latencies rounded to whole controller periods."""
    if count < 1:
        raise ValueError(f"realism samples must be >= 1, got {count}")
    rng = np.random.default_rng(seed)
    out = [ROBOT]
    for _ in range(count - 1):
        draw = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in REALISM_RANGES.items()}
        for k in ("pose_latency", "command_latency"):
            draw[k] = round(draw[k] / dt_ctrl) * dt_ctrl
        out.append(Realism(truncate=True, **draw))
    return tuple(out)


def block_for(dt_ctrl: float) -> int:
    """Controller updates per block: 10 ms of updates, as ``lyapopt simulate`` uses, so that a
    tuned file re-simulates to the same numbers."""
    return max(1, int(round(0.01 / dt_ctrl)))


@dataclass(frozen=True, eq=False)
class Objective:
    """What a configuration is scored on: starts (S, 3), horizon T (s), controller period,
    limits, tolerance, realism samples (R), statistic and chattering weight."""

    starts: np.ndarray
    horizon: float = 25.0  # s
    dt_ctrl: float = 0.002  # s
    limits: Limits = Limits()
    tol_position: float = 0.005  # m
    tol_heading: float = 0.05  # rad
    realism: tuple[Realism, ...] = (Realism(),)
    statistic: str = "cvar"
    chattering_weight: float = 0.0  # s per m/s^2
    seed: int = 0
    shard: bool = True  # split each batch over all JAX devices

    def __post_init__(self) -> None:
        if self.statistic not in STATISTICS:
            raise ValueError(f"statistic must be one of {', '.join(STATISTICS)}, got {self.statistic!r}")
        if not self.realism:
            raise ValueError("realism must hold at least one sample")

    @property
    def block(self) -> int:
        return block_for(self.dt_ctrl)

    def settings(self, mode: str, realism: Realism, horizon: float | None = None) -> Settings:
        return Settings(
            controller="gradient",
            mode=mode,
            dt_ctrl=self.dt_ctrl,
            horizon=self.horizon if horizon is None else horizon,
            limits=self.limits,
            tol_position=self.tol_position,
            tol_heading=self.tol_heading,
            realism=realism,
            block=self.block,
        )


@dataclass(frozen=True)
class Evaluation:
    """Per configuration and run: arrays of shape (C, R * S), runs ordered (sample, start)."""

    t_eff: np.ndarray
    t_conv: np.ndarray
    chattering: np.ndarray
    max_u1: np.ndarray
    max_u2: np.ndarray
    value: np.ndarray  # (C,) the objective f

    @property
    def converged(self) -> np.ndarray:
        return np.isfinite(self.t_conv).sum(axis=1)


def evaluate(
    objective: Objective, configs: Configs, mode: str, horizon: float | None = None, family=QUADRATIC
) -> Evaluation:
    """Simulate every configuration from every start under every realism sample (one simulator
    call per sample, sharded over all devices) and score it."""
    count = len(configs.gamma)
    n = len(objective.starts)
    x0 = np.tile(objective.starts, (count, 1))
    v_params = {k: np.repeat(np.asarray(v), n) for k, v in configs.v_params.items()}
    gains = GradientGains(*(np.repeat(g, n) for g in (configs.gamma, configs.k1, configs.k2, configs.omega)))
    parts = []
    for i, realism in enumerate(objective.realism):
        settings = objective.settings(mode, realism, horizon)
        m, _ = simulate(
            settings,
            x0,
            V=family.V,
            v_params=v_params,
            gains=gains,
            seed=objective.seed + i,
            shard=objective.shard,
        )
        m = {k: np.asarray(v).reshape(count, n) for k, v in m._asdict().items()}
        m["t_eff"] = effective_times(m["t_conv"], m["final_error"], m["final_heading"], settings)
        parts.append(m)
    cat = {k: np.concatenate([p[k] for p in parts], axis=1) for k in parts[0]}
    value = STATISTICS[objective.statistic](cat["t_eff"])
    value = value + objective.chattering_weight * np.median(cat["chattering"], axis=1)
    return Evaluation(cat["t_eff"], cat["t_conv"], cat["chattering"], cat["max_u1"], cat["max_u2"], value)

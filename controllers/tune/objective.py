"""The robust closed-loop objective of ``lyapopt tune`` (docs/math.md sections 2, 4 and 5, docs/tune.md).

Every configuration is simulated from every start of the start set under every robot of the
objective (the ``--robot`` profile, and with realism also samples around its pose and latency
fields); each run gives an *effective time*

    t_eff = t_conv                                   if the run ends within the tolerance within T,
    t_eff = T (1 + log10 max(1, d)),  d = max(e / tol_position, h / tol_heading)   otherwise,

with e, h the final position and heading errors at the objective horizon T. t_eff is continuous
at the tolerance boundary (d = 1 gives T) and keeps ranking runs that never converge by how far
they got (d = 100, half a metre away at tol 5 mm, gives 3 T). The objective of a configuration is a
robust statistic of its effective times (default ``cvar``: the mean of the worst quarter), plus
``chattering_weight`` times the median chattering (m/s^2, the simulator's total variation of u_1
per second of motion):

    f = statistic(t_eff over starts x robots) + w_chat * median(chattering).

Noise and plants are common random numbers. The plant family and the realism samples are drawn
once from the seed and held fixed over the whole search; each run's key (its pose noise, pose
phase and motor phase) is :func:`run_keys` of (seed, plant, start), so every configuration meets
the same robots under the same noise, and a configuration scores the same in any slot of any
generation (a deterministic objective). Each plant is a static ``controllers.RobotProfile``,
hence its own simulator call (and compile).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lyapopt import defaults
from lyapopt.errors import InputError
from lyapopt.stoprule import StopRule

from ..controller import Mode, Saturation, named
from ..laws import GradientGains
from ..plant import latency_slots
from ..profiles import BURGER, RobotProfile
from ..settings import of_mode
from ..simulator import Settings, block_for, simulate
from .space import Configs, decoded_family

FIELD_COMMAND_LATENCY = 0.03  # s, the field's command latency where the profile has none of its own
FIELD_POSE_NOISE = 0.001  # m, likewise its pose noise
FIELD_POSE_RATE_HZ = 20.0  # Hz, likewise its pose rate


def field_robot(robot: RobotProfile = BURGER) -> RobotProfile:
    """``robot`` as it meets the field (docs/tune.md): its own command latency, or 30 ms where it
    has none; its own pose noise and pose rate, or 1 mm and 20 Hz where it has none (a pose source
    slower and noisier than the controller); the motor loop's phase unknown (drawn per run): the
    conditions tune reports under. A profile's own values (a fitted one's) are kept, never replaced."""
    name = robot.name if robot.name.endswith("+field") else f"{robot.name}+field"
    latency = robot.command_latency if robot.command_latency > 0 else FIELD_COMMAND_LATENCY
    noise = robot.pose.noise if robot.pose.noise > 0 else FIELD_POSE_NOISE
    rate = robot.pose.rate_hz if robot.pose.rate_hz is not None else FIELD_POSE_RATE_HZ
    return robot.replace(
        name=name, command_latency=latency, pose_noise=noise, pose_rate_hz=rate,
        motor_phase=None if robot.motor_period > 0 else 0.0,
    )  # fmt: skip


# Realism samples around the base profile: each field uniform in [0, 2 max(base, floor)]
# (latencies rounded to the controller period); a pose rate, when the base has one, in [0.5, 2] x.
REALISM_FLOORS = {
    "pose_latency": 0.01,  # s
    "command_latency": 0.005,  # s
    "pose_noise": 0.001,  # m
    "pose_heading_noise": 0.005,  # rad
    "dead_zone": 0.0025,  # m/s
}


# The plant family (docs/tune.md, "Robust to the plant"): the controller predicts with one profile,
# the robot it drives differs from it. Each plant is drawn *around the profile's own fields*: within
# PLANT_STATED_ERRORS stated errors where the profile file states one (an identified robot), else
# within the relative spread below; a field the profile does not have (no latency, instant wheels,
# no wheel limit) stays as it is. The acceleration's relative spread is a factor (log-uniform), the
# others a share of the value.
PLANT_SPREADS = {
    "command_latency": 0.5,  # 0.5 to 1.5 times the profile's latency
    "wheel_acceleration": 2.0,  # a / 2 to 2 a
    "linear_scale": 0.05,  # within 5 %
    "angular_scale": 0.05,
}
# a field drawn only where the profile file states its error (a fitted limit; a firmware's is exact)
PLANT_FITTED_ONLY = ("wheel_limit",)
PLANT_STATED_ERRORS = 3.0  # half-width of a stated field's range, in stated errors
INSTANT_BELOW = 0.01  # s^2/m: a wheel that reaches 0.21 m/s within 2 ms is instant at dt 2 ms


def plant_ranges(base: RobotProfile, stderr: dict[str, float] | None = None) -> dict[str, tuple[float, float, str]]:
    """(low, high, how) of each drawn field of the plant family around ``base`` (docs/tune.md,
    "Robust to the plant"): ``how`` is "stated" (base +- PLANT_STATED_ERRORS stated errors, ``stderr``
    from the profile file), "relative" (PLANT_SPREADS) or "log" (the acceleration's factor). Fields
    ``base`` does not have are left out (they stay as they are)."""
    stderr = stderr or {}
    out: dict[str, tuple[float, float, str]] = {}
    for name in (*PLANT_SPREADS, *PLANT_FITTED_ONLY):
        value = getattr(base, name)
        if value is None or value == 0.0:
            continue  # none of it (no latency, instant wheels, no limit): stays so
        error = stderr.get(name)
        if error is not None and math.isfinite(error) and error > 0:
            half = PLANT_STATED_ERRORS * float(error)
            out[name] = (max(value - half, value * 0.1), value + half, "stated")
        elif name in PLANT_FITTED_ONLY:
            continue
        elif name == "wheel_acceleration":
            f = PLANT_SPREADS[name]
            out[name] = (value / f, value * f, "log")
        else:
            f = PLANT_SPREADS[name]
            out[name] = (value * (1 - f), value * (1 + f), "relative")
    return out


def plant_family(
    base: RobotProfile, count: int, seed: int, dt_ctrl: float, stderr: dict[str, float] | None = None
) -> tuple[RobotProfile, ...]:
    """The fixed plant family of the robust objective: ``base`` first, then count - 1 plants
    around it drawn by Latin hypercube over :func:`plant_ranges` (each range cut into count - 1
    strata, one draw per stratum, strata paired at random; the acceleration's strata in log),
    latencies rounded to whole controller periods. Pose model, driver and firmware are the base's."""
    if count < 1:
        raise InputError(f"plants must be >= 1, got {count}")
    n = count - 1
    ranges = plant_ranges(base, stderr)
    rng = np.random.default_rng(seed)
    names = (*PLANT_SPREADS, *PLANT_FITTED_ONLY)
    strata = np.stack([(rng.permutation(n) + rng.uniform(size=n)) / max(n, 1) for _ in names], axis=1)
    out = [base]
    for i, u in enumerate(strata):
        draw = {}
        for name, x in zip(names, u):
            if name not in ranges:
                continue
            lo, hi, how = ranges[name]
            draw[name] = lo * (hi / lo) ** float(x) if how == "log" else lo + (hi - lo) * float(x)
        if "command_latency" in draw:
            draw["command_latency"] = round(draw["command_latency"] / dt_ctrl) * dt_ctrl
        out.append(base.replace(name=f"{base.name}+plant{i + 1}", **draw))
    return tuple(out)


def run_keys(seed: int, plant: int, starts: np.ndarray) -> np.ndarray:
    """The PRNG key of each run from ``starts`` (indices into the start set) under plant number
    ``plant`` of the objective: fold_in(fold_in(PRNGKey(seed), plant), start), (len(starts), 2).
    A run's pose noise and phases depend on (seed, plant, start) only, never on the slot of its
    configuration in the population (common random numbers, docs/tune.md, "Objective")."""
    import jax
    import jax.numpy as jnp

    base = jax.random.fold_in(jax.random.PRNGKey(seed), plant)
    fold = jax.vmap(lambda j: jax.random.fold_in(base, j))
    return np.asarray(fold(jnp.asarray(np.asarray(starts), jnp.uint32)))


def _cvar(t: np.ndarray) -> np.ndarray:
    k = max(1, math.ceil(t.shape[1] / 4))
    return np.sort(t, axis=1)[:, -k:].mean(axis=1)


STATISTICS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "cvar": _cvar,  # mean of the worst quarter (conditional value at risk at 75 %)
    "worst": lambda t: t.max(axis=1),
    "p90": lambda t: np.quantile(t, 0.9, axis=1),
    "median": lambda t: np.median(t, axis=1),
    "mean": lambda t: t.mean(axis=1),  # every run alike: the median's starts and the tail's together
}


def effective_times(
    t_conv: np.ndarray, final_error: np.ndarray, final_heading: np.ndarray, settings: Settings
) -> np.ndarray:
    """t_eff per run (see the module docstring); any shape, s."""
    d = np.maximum(final_error / settings.tol_position, final_heading / settings.tol_heading)
    penalty = settings.horizon * (1.0 + np.log10(np.maximum(d, 1.0)))
    return np.where(np.isfinite(t_conv), t_conv, penalty)


def _base_value(robot: RobotProfile, key: str) -> float:
    return getattr(robot.pose, key[5:]) if key.startswith("pose_") else getattr(robot, key)


def realism_samples(base: RobotProfile, count: int, seed: int, dt_ctrl: float) -> tuple[RobotProfile, ...]:
    """The fixed robustness set: ``base`` first, then count - 1 draws around its pose and latency
    fields (REALISM_FLOORS), latencies rounded to whole controller periods."""
    if count < 1:
        raise InputError(f"realism samples must be >= 1, got {count}")
    rng = np.random.default_rng(seed)
    out = [base]
    for i in range(count - 1):
        draw = {
            k: float(rng.uniform(0.0, 2.0 * max(_base_value(base, k), floor)))
            for k, floor in REALISM_FLOORS.items()
        }
        for k in ("pose_latency", "command_latency"):
            draw[k] = round(draw[k] / dt_ctrl) * dt_ctrl
        if base.pose.rate_hz is not None:
            draw["pose_rate_hz"] = float(base.pose.rate_hz * rng.uniform(0.5, 2.0))
        out.append(base.replace(name=f"{base.name}+sample{i + 1}", **draw))
    return tuple(out)


@dataclass(frozen=True, eq=False)
class Objective:
    """What a configuration is scored on: starts (S, 3), horizon T (s), controller period,
    tolerance, robots (R profiles: the base and any realism samples), the law's options (their
    defaults those of ``lyapopt tune``), statistic and chattering weight."""

    starts: np.ndarray
    horizon: float = 25.0  # s
    dt_ctrl: float = 0.002  # s
    tol_position: float = 0.005  # m
    tol_heading: float = 0.05  # rad
    robots: tuple[RobotProfile, ...] = (BURGER,)
    # each start under one robot (a balanced random assignment fixed by the seed) instead of every
    # start under every robot: a family of R plants costs what one does
    split_starts: bool = False
    saturation: Saturation = Saturation(defaults.TUNE_SATURATION)  # of the continuous mode (the sampling mode clips); or its name
    heading_margin: float = defaults.TUNE_HEADING_MARGIN  # rad (docs/math.md section 2; inf: the heading unwound)
    estimator_gain: float | None = defaults.TUNE_ESTIMATOR_GAIN  # of the continuous mode (controllers.estimator; None: none)
    # what the estimator knows of the robot: the profile the V file records and the node predicts
    # with (None: each robot of the objective itself, a controller that knows every robot exactly)
    controller_profile: RobotProfile | None = None
    softening: float = defaults.TUNE_SOFTENING  # of the oscillation amplitude (controllers.laws.oscillation_amplitudes)
    stop: StopRule = StopRule()  # the stop rule (docs/math.md section 2, "Stopping"); --init: the file's
    statistic: str = "cvar"
    chattering_weight: float = 0.0  # s per m/s^2
    seed: int = 0
    shard: bool = True  # split each batch over all JAX devices

    def __post_init__(self) -> None:
        object.__setattr__(self, "saturation", named(Saturation, self.saturation, "saturation"))
        if self.statistic not in STATISTICS:
            raise InputError(f"statistic must be one of {', '.join(STATISTICS)}, got {self.statistic!r}")
        if not self.robots:
            raise InputError("robots must hold at least one profile")

    @property
    def robot(self) -> RobotProfile:
        """The base profile (the first of ``robots``)."""
        return self.robots[0]

    @property
    def profile(self) -> RobotProfile:
        """The profile the V file records and the robot node predicts with: ``controller_profile``
        where given (``lyapopt tune`` gives it the profile it was given, so also under
        ``--score-under field``), else the base profile."""
        return self.controller_profile or self.robot

    @property
    def runs(self) -> tuple[tuple[RobotProfile, np.ndarray], ...]:
        """(robot, indices of the starts it runs from) for each robot; with ``split_starts`` the
        starts are dealt out: a random permutation (seed) of them, the j-th to robot j mod R."""
        every = np.arange(len(self.starts))
        if not self.split_starts:
            return tuple((r, every) for r in self.robots)
        order = np.random.default_rng(self.seed).permutation(len(self.starts))
        count = len(self.robots)
        return tuple((r, np.sort(order[i::count])) for i, r in enumerate(self.robots) if len(order[i::count]))

    @property
    def run_count(self) -> int:
        """Closed-loop runs per configuration."""
        return sum(len(idx) for _, idx in self.runs)

    @property
    def block(self) -> int:
        return block_for(self.dt_ctrl)

    def settings(self, mode: Mode | str, robot: RobotProfile, horizon: float | None = None) -> Settings:
        return Settings(
            **of_mode(mode, self.saturation, self.estimator_gain),
            dt_ctrl=self.dt_ctrl,
            horizon=self.horizon if horizon is None else horizon,
            robot=robot,
            heading_margin=self.heading_margin,
            controller_profile=self.controller_profile,
            stop=self.stop,
            tol_position=self.tol_position,
            tol_heading=self.tol_heading,
            block=self.block,
            # one latency line for every robot of the objective: robots that differ in their
            # numbers only share one compile (controllers.plant.split)
            latency_slots=latency_slots((*self.robots, robot), self.dt_ctrl),
        )


@dataclass(frozen=True)
class Evaluation:
    """Per configuration and run: arrays of shape (C, runs), runs ordered by robot, then start
    (``Objective.runs``)."""

    t_eff: np.ndarray
    t_conv: np.ndarray
    t_stop: np.ndarray
    final_error: np.ndarray
    final_heading: np.ndarray
    chattering: np.ndarray
    max_u1: np.ndarray
    max_u2: np.ndarray
    value: np.ndarray  # (C,) the objective f

    @property
    def converged(self) -> np.ndarray:
        return np.isfinite(self.t_conv).sum(axis=1)


def evaluate(
    objective: Objective, configs: Configs, mode: str, horizon: float | None = None, family=None
) -> Evaluation:
    """Simulate every configuration from every start under every robot of the objective (or, with
    ``split_starts``, from each start under its robot; one simulator call per robot, sharded over
    all devices) and score it. ``family``: the V of the
    configurations' parameters; None: ``space.decoded_family`` of them. Parameters that are not
    the family's are an error (a lateral point scored as a quadratic would silently lose its c)."""
    family = family or decoded_family(configs.v_params)
    if set(configs.v_params) != set(family.param_names):
        raise InputError(
            f"evaluate: parameters {', '.join(sorted(configs.v_params))} are not those of family "
            f"{family.name} ({', '.join(family.param_names)})"
        )
    count = len(configs.gamma)

    def batch(n: int) -> dict:
        v_params = {k: np.repeat(np.asarray(v), n, axis=0) for k, v in configs.v_params.items()}
        gains = GradientGains(
            *(np.repeat(g, n) for g in (configs.gamma, configs.k1, configs.k2, configs.omega)),
            softening=np.full(count * n, objective.softening),
        )
        return {"V": family.V, "v_params": v_params, "gains": gains}

    return score_runs(objective, count, batch, lambda robot: objective.settings(mode, robot, horizon))


def score_runs(
    objective: Objective, count: int, batch: Callable[[int], dict], settings_of: Callable[[RobotProfile], Settings]
) -> Evaluation:
    """Simulate ``count`` configurations under each robot of the objective from its starts and
    score them: ``batch(n)`` gives the simulator's law arguments (V, v_params, gains) of the
    configurations, each repeated over n starts; ``settings_of(robot)`` the settings of a robot."""
    parts = []
    for i, (robot, starts) in enumerate(objective.runs):
        n = len(starts)
        x0 = np.tile(objective.starts[starts], (count, 1))
        settings = settings_of(robot)
        keys = np.tile(run_keys(objective.seed, i, starts), (count, 1))
        m, _ = simulate(settings, x0, **batch(n), keys=keys, shard=objective.shard)
        m = {k: np.asarray(v).reshape(count, n) for k, v in m._asdict().items()}
        m["t_eff"] = effective_times(m["t_conv"], m["final_error"], m["final_heading"], settings)
        parts.append(m)
    cat = {k: np.concatenate([p[k] for p in parts], axis=1) for k in parts[0]}
    value = STATISTICS[objective.statistic](cat["t_eff"])
    value = value + objective.chattering_weight * np.median(cat["chattering"], axis=1)
    return Evaluation(
        *(cat[k] for k in ("t_eff", "t_conv", "t_stop", "final_error", "final_heading", "chattering")),
        cat["max_u1"],
        cat["max_u2"],
        value,
    )

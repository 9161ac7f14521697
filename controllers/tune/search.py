"""The search of ``lyapopt tune``: CMA-ES over the space of ``space.py`` on the objective of
``objective.py``, within a wall-clock budget.

CMA-ES (Hansen and Ostermeier 2001; the ``cmaes`` package's ask-and-tell ``CMA``) runs in the unit
cube of the space, one instance per closed-loop mode. The mode is categorical and static in the
simulator, and the best gains differ between modes, so the modes *race*: their instances take
generations in turn until each has had ``race_generations`` of them (or the budget ends), after
which only the mode with the better best value goes on. The race counts generations, not wall
clock, so a mode whose first generation compiles longer, or whose runs settle later, still races;
the budget ends the search only after every mode has had one generation. An instance that stagnates (no relative improvement of 1e-3 in
``patience`` generations) or that CMA-ES itself stops is restarted IPOP-style (Auger and Hansen
2005): a uniformly random mean and twice the population. The best configuration over all
instances is kept; Ctrl-C ends the search and returns it. ``TuneOptions.init`` warm-starts every
instance at a given point with a quarter of the step size, that point its first candidate.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import jax
import numpy as np
from cmaes import CMA

from lyapopt.errors import InputError

from ..controller import Mode, named
from .objective import Evaluation, Objective
from .space import Configs, Space

if TYPE_CHECKING:
    from .peers import LawSpace

FAILED = 1e9  # objective value given to a generation whose simulation produced NaN


@dataclass(frozen=True)
class TuneOptions:
    """Budget (s of wall clock, compiles included), modes to race, CMA-ES settings."""

    budget_s: float = 600.0
    modes: tuple[Mode, ...] = (Mode.SAMPLING, Mode.CONTINUOUS)  # or their names
    race_generations: int = 8  # of each mode, before the better one goes on alone
    population: int = 16
    sigma: float = 0.2  # initial step size in the unit cube
    seed: int = 0
    patience: int = 50
    max_population: int = 128
    max_generations: int | None = None  # a hard cap besides the budget (tests)
    gamma0: float = 1.0  # initial mean: V = |x|^2, P1's k1, the published eps
    k10: float = 0.5
    eps0: float = 1.0  # s
    # a point z of the space to start from instead (a warm start): every mode's first generation
    # holds it, and the search starts at a quarter of sigma around it
    init: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.budget_s) and self.budget_s > 0):
            raise InputError(f"budget_s must be a finite number > 0, got {self.budget_s}")
        if isinstance(self.modes, (str, Mode)) or not self.modes:
            raise InputError(f"modes must be a tuple of sampling and/or continuous, got {self.modes!r}")
        modes = tuple(named(Mode, m, "modes") for m in self.modes)
        if len(set(modes)) != len(modes):
            raise InputError(f"modes must not repeat, got {self.modes}")
        object.__setattr__(self, "modes", modes)
        if self.race_generations < 1:
            raise InputError(f"race_generations must be >= 1, got {self.race_generations}")
        if self.population < 4:
            raise InputError(f"population must be >= 4, got {self.population}")


@dataclass
class _Instance:
    mode: Mode
    cma: CMA
    restart: int = 0
    best: float = math.inf
    last_gain: int = 0  # generation of this instance's last significant improvement
    generations: int = 0


@dataclass
class _Best:
    """The best configuration so far, over all instances."""

    value: float = math.inf
    mode: Mode | None = None
    converged: int = 0
    median_t: float = math.inf
    worst_t: float = math.inf
    z: np.ndarray | None = None
    configs: Configs | None = None
    evaluation: Evaluation | None = None


@dataclass
class TuneResult:
    """The best configuration found, its evaluation on the objective, and the history."""

    value: float
    z: np.ndarray
    mode: Mode
    configs: Configs
    evaluation: Evaluation
    history: list[dict[str, Any]]
    generations: int
    evaluations: int
    seconds: float
    interrupted: bool
    mode_best: dict[Mode, float] = field(default_factory=dict)
    # the warm start's own objective value in each mode raced (``TuneOptions.init``; else empty)
    init_value: dict[Mode, float] = field(default_factory=dict)


def _new_cma(
    space: Space, opts: TuneOptions, mean: np.ndarray, population: int, seed: int, sigma: float | None = None
) -> CMA:
    bounds = np.tile([0.0, 1.0], (space.dim, 1))
    return CMA(mean=mean, sigma=sigma or opts.sigma, bounds=bounds, seed=seed, population_size=population)


def _row(gen, seconds, inst: _Instance, ev: Evaluation, best: _Best, failed: bool) -> dict[str, Any]:
    """One history row (JSON: modes by name)."""
    return {
        "generation": gen,
        "seconds": round(seconds, 3),
        "mode": inst.mode.value,
        "restart": inst.restart,
        "population": inst.cma.population_size,
        "gen_best": float(np.min(ev.value)),
        "gen_median": float(np.median(ev.value)),
        "best": best.value,
        "best_mode": best.mode.value if best.mode else "",
        "best_converged": best.converged,
        "best_median_t": best.median_t,
        "best_worst_t": best.worst_t,
        "failed": int(failed),
    }


def _evaluate_safely(space: Space, objective: Objective, configs: Configs, mode: Mode) -> tuple[Evaluation, bool]:
    try:
        return space.evaluate(objective, configs, mode), False
    except FloatingPointError:
        c, n = _count(configs), objective.run_count
        full = np.full((c, n), np.inf)
        return Evaluation(full, full, full, full, full, np.full(c, FAILED)), True


def start_point(space: Space, opts: TuneOptions) -> np.ndarray:
    """The point z the search starts from: ``opts.init``, else gamma0, k10 and eps0 encoded (a
    peer's space: its law's default gains)."""
    if opts.init is not None:
        return opts.init
    if isinstance(space, Space):
        return space.encode(gamma=opts.gamma0, k1=opts.k10, eps=opts.eps0)
    return space.default_point()


def _start(space: Space, opts: TuneOptions) -> tuple[np.ndarray, dict[Mode, _Instance]]:
    """The start point in the unit cube and one CMA-ES instance per mode around it."""
    z0 = start_point(space, opts)
    if np.shape(z0) != (space.dim,) or not np.all(np.isfinite(z0)):
        raise InputError(f"the start point must be {space.dim} finite numbers ({', '.join(space.names)}), got {z0}")
    u0 = space.to_unit(z0)
    sigma0 = opts.sigma if opts.init is None else opts.sigma / 4
    live = {
        m: _Instance(m, _new_cma(space, opts, u0, opts.population, opts.seed + 101 * i, sigma0))
        for i, m in enumerate(opts.modes)
    }
    return u0, live


def _generation(space: Space, objective: Objective, opts: TuneOptions, inst: _Instance, u0: np.ndarray):
    """Ask the instance for a population, score it, tell it: (points z, configs, evaluation, failed)."""
    units = np.array([inst.cma.ask() for _ in range(inst.cma.population_size)])
    if _is_warm_start(opts, inst):
        units[0] = np.clip(u0, 0.0, 1.0)  # the warm start's own point is scored
    zs = space.from_unit(units)
    configs = space.decode(zs, inst.mode)
    ev, failed = _evaluate_safely(space, objective, configs, inst.mode)
    inst.cma.tell(list(zip(units, ev.value)))
    return zs, configs, ev, failed


def _is_warm_start(opts: TuneOptions, inst: _Instance) -> bool:
    """True for the generation whose first candidate is the warm start's point."""
    return opts.init is not None and inst.generations == 0 and inst.restart == 0


def _kept(best: _Best, inst: _Instance, zs, configs: Configs, ev: Evaluation) -> _Best:
    """The best so far after the instance's generation (updates the instance's own best)."""
    i = int(np.argmin(ev.value))
    value = float(ev.value[i])
    if value < inst.best - 1e-3 * abs(inst.best) or not math.isfinite(inst.best):
        inst.last_gain = inst.generations
    inst.best = min(inst.best, value)
    inst.generations += 1
    if value >= best.value:
        return best
    t = ev.t_conv[i]
    return _Best(
        value, inst.mode, int(np.isfinite(t).sum()), float(np.median(t)), float(np.max(t)),
        zs[i].copy(), _take(configs, i), _take_ev(ev, i),
    )  # fmt: skip


def _restart_if_stalled(inst: _Instance, space: Space, opts: TuneOptions, rng: np.random.Generator) -> None:
    """IPOP: a stopped or stagnant instance restarts at a random mean with twice the population."""
    if inst.cma.should_stop() or inst.generations - inst.last_gain >= opts.patience:
        population = min(2 * inst.cma.population_size, opts.max_population)
        mean = rng.uniform(0.1, 0.9, space.dim)
        inst.cma = _new_cma(space, opts, mean, population, opts.seed + 7919 * (inst.restart + 1))
        inst.restart += 1
        inst.best, inst.last_gain, inst.generations = math.inf, 0, 0


def tune(
    space: Space | LawSpace,
    objective: Objective,
    opts: TuneOptions = TuneOptions(),
    progress: Callable[[dict[str, Any]], None] | None = None,
    clock: Callable[[], float] = time.perf_counter,
) -> TuneResult:
    """Minimise the objective over the space within ``opts.budget_s`` seconds (module docstring).

    ``progress`` is called with each history row. ``clock`` (s) decides the budget and the race;
    on several hosts pass one that every process reads alike (process 0's clock), so that all
    run the same generations. Returns the best configuration found so far, also when
    interrupted (Ctrl-C) or when the first generations fail.
    """
    t0 = clock()
    rng = np.random.default_rng(opts.seed)
    u0, live = _start(space, opts)
    race = _Race(live, mode_best={m: math.inf for m in opts.modes}, raced=dict.fromkeys(opts.modes, 0))
    interrupted = False
    try:
        while not _over(race, opts, clock() - t0):
            inst = _next_instance(race, opts)
            start = clock()
            warm = _is_warm_start(opts, inst)
            zs, configs, ev, failed = _generation(space, objective, opts, inst, u0)
            _record(race, inst, warm, zs, configs, ev)
            race.last_duration = clock() - start
            race.history.append(_row(race.gen, clock() - t0, inst, ev, race.best, failed))
            if progress is not None:
                progress(race.history[-1])
            race.gen += 1
            _restart_if_stalled(inst, space, opts, rng)
    except KeyboardInterrupt:
        interrupted = True
    best = race.best
    if best.z is None:
        raise KeyboardInterrupt if interrupted else RuntimeError("tune: no generation finished")
    return TuneResult(
        value=best.value,
        z=best.z,
        mode=best.mode,
        configs=best.configs,
        evaluation=best.evaluation,
        history=race.history,
        generations=race.gen,
        evaluations=race.evaluations,
        seconds=clock() - t0,
        interrupted=interrupted,
        mode_best=race.mode_best,
        init_value=race.init_value,
    )


@dataclass
class _Race:
    """The search's state between generations: the instances still live, the best so far, each
    mode's best value and generations raced, the warm start's value in each mode, the history, the
    generations and configurations so far, and the last generation's duration (s)."""

    live: dict[Mode, _Instance]
    mode_best: dict[Mode, float]
    raced: dict[Mode, int]
    best: _Best = field(default_factory=_Best)
    init_value: dict[Mode, float] = field(default_factory=dict)
    history: list[dict[str, Any]] = field(default_factory=list)
    gen: int = 0
    evaluations: int = 0
    last_duration: float = 0.0


def _over(race: _Race, opts: TuneOptions, elapsed: float) -> bool:
    """True when the search ends: the next generation would overrun the budget once every mode has
    had one, or ``opts.max_generations`` are done."""
    over = elapsed + race.last_duration > opts.budget_s and min(race.raced.values()) > 0  # every mode ran once
    return over or race.gen >= (opts.max_generations or math.inf)


def _next_instance(race: _Race, opts: TuneOptions) -> _Instance:
    """The instance of the next generation: the modes in turn, the first mode first; once each has
    had ``opts.race_generations``, only the mode with the better best value goes on."""
    if len(race.live) > 1 and min(race.raced.values()) >= opts.race_generations:
        winner = min(race.live, key=lambda m: race.mode_best[m])
        race.live = {winner: race.live[winner]}
    return min(race.live.values(), key=lambda i: race.raced[i.mode])  # in turn, the first mode first


def _record(race: _Race, inst: _Instance, warm: bool, zs, configs: Configs, ev: Evaluation) -> None:
    """Count the instance's generation: the warm start's value (``warm``: its first candidate), the
    configurations, the mode's best and generations raced, and the best so far."""
    if warm:
        race.init_value[inst.mode] = float(ev.value[0])
    race.evaluations += len(zs)
    race.mode_best[inst.mode] = min(race.mode_best[inst.mode], float(np.min(ev.value)))
    race.raced[inst.mode] += 1
    race.best = _kept(race.best, inst, zs, configs, ev)


def _take(configs, i: int):
    """The i-th configuration as a batch of one (of any space's configurations: arrays (C,) in
    named tuples and dicts)."""
    return jax.tree.map(lambda a: np.asarray(a)[i : i + 1].copy(), configs)


def _count(configs) -> int:
    return len(jax.tree.leaves(configs)[0])


def _take_ev(ev: Evaluation, i: int) -> Evaluation:
    return Evaluation(*(np.asarray(getattr(ev, f.name))[i : i + 1].copy() for f in fields(ev)))

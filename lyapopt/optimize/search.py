"""Gradient search for a V of low J_X under the regularity constraint (docs/math.md section 4).

    minimise  J_train(V_theta) + w * max(0, log kappa(V_theta) - log(margin * kappa_max))^2

or, with ``SearchOptions.flow``, the mean flow time over a start set of the normalised V (the
one the V file will hold) instead of J_train (lyapopt.flowtime, docs/flow-time.md)

over the unconstrained coordinates theta of :mod:`lyapopt.optimize.parameterisation`; the penalty
term is absent for families that satisfy the constraint by construction. Several starts run as
one vmapped batch; the best start that satisfies the constraint is kept, normalised, checked on a
dense check set and scored with the (finer) reporting rule.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm import tqdm

from .._config import require_x64
from ..candidates import Family, Params
from ..defaults import KAPPA_MAX
from ..errors import InputError
from ..flowtime import TRAIN_PHASES, TRAIN_STEPS, FlowSetting
from ..functional import tensor_mean
from ..problem import Problem
from ..quadrature import GaussLegendre, TensorRule, check_memory
from .parameterisation import Parameterisation, initial_thetas, parameterise
from .regularity import check_points, condition, constraint_method, normalise

PENALTY_WEIGHT = 10.0
PENALTY_MARGIN = 0.97  # the penalty aims at 0.97 kappa_max so that the dense check passes
ACCEPT_MARGIN = 0.98  # a penalised iterate is kept as "best" only if kappa <= 0.98 kappa_max
CHUNK = 10  # optimiser steps per compiled call (one progress-bar update); the last may be fewer


class ConstraintViolation(ValueError):
    """The search result violates the regularity constraint on the dense check set."""

    def __init__(self, message: str, result: "SearchResult") -> None:
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class SearchOptions:
    """How to search. ``optimizer``: "adam" (cosine-decayed learning rate) or "lbfgs"."""

    kappa_max: float | None = KAPPA_MAX
    optimizer: str = "adam"
    steps: int = 600
    starts: int = 16
    seed: int = 0
    learning_rate: float = 0.5
    spread: float = 0.5  # standard deviation of the random starts around the first, in theta
    patience: int = 60  # steps without a relative improvement of ``tol`` before stopping
    tol: float = 1e-5
    train_rule: TensorRule = GaussLegendre(16)
    check_per_axis: int = 9  # training check grid (penalised families) ...
    check_random: int = 1024  # ... plus this many random points drawn at every step
    dense_per_axis: int = 41  # final check set
    flow: FlowSetting | None = None  # minimise the mean flow time under these gains instead of J ...
    j_weight: float = 0.0  # ... times (1 + j_weight J_train) (docs/flow-time.md, "The combined functional")

    @property
    def objective(self) -> str:
        """The name of what the search minimises: its history's column."""
        if self.flow is None:
            return "J_train"
        return f"T_flow*(1+{self.j_weight:g}J)" if self.j_weight else "T_flow"

    def __post_init__(self) -> None:
        if self.kappa_max is not None and not (math.isfinite(self.kappa_max) and self.kappa_max > 1):
            raise InputError(f"--kappa-max must be a finite number > 1, got {self.kappa_max}")
        if self.optimizer not in ("adam", "lbfgs"):
            raise InputError(f"optimizer must be adam or lbfgs, got {self.optimizer!r}")
        for name in ("steps", "starts"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise InputError(f"--{name} must be an integer >= 1, got {value}")
        if not (self.learning_rate > 0 and math.isfinite(self.learning_rate)):
            raise InputError(f"learning rate must be > 0, got {self.learning_rate}")
        if not (math.isfinite(self.j_weight) and self.j_weight >= 0):
            raise InputError(f"--j-weight must be a finite number >= 0, got {self.j_weight}")
        if self.j_weight and self.flow is None:
            raise InputError("--j-weight: only with --objective flow-time")


@dataclass
class SearchResult:
    family: Family
    params: dict[str, np.ndarray]  # normalised: max V / ||x||^2 = 1
    J: float
    J_err: float
    kappa: float  # measured: exact eigenvalue ratio, or on the dense check set
    lower: float  # min V / ||x||^2 after normalisation (mu)
    upper: float  # max V / ||x||^2 after normalisation (1 where the family can be scaled)
    satisfied: bool
    best_start: int
    steps_run: int
    seconds: float
    initial_J: float  # the objective (J_train or T_flow) at the best start's initial point
    history: list[dict[str, Any]] = field(default_factory=list)
    options: SearchOptions = field(default_factory=SearchOptions)
    constraint_method: str = ""
    interrupted: bool = False  # stopped by Ctrl-C (or SIGTERM / SIGHUP in the CLI) before its steps ran
    flow_time: dict[str, float] | None = None  # FlowSetting.summary of the result, with opts.flow


def _optimizer(opts: SearchOptions) -> optax.GradientTransformation:
    if opts.optimizer == "lbfgs":
        return optax.lbfgs()
    # a short warm-up keeps the first Adam steps (which move every parameter by ~lr) from
    # throwing a warm start out of its basin
    schedule = optax.warmup_cosine_decay_schedule(
        opts.learning_rate / 100,
        opts.learning_rate,
        max(1, opts.steps // 10),
        opts.steps,
        opts.learning_rate / 50,
    )
    return optax.adam(schedule)


def _objective(param: Parameterisation, problem: Problem, opts: SearchOptions):
    """theta -> (loss, (objective, log kappa)) for one start; the objective is J_train, or with
    ``opts.flow`` the mean flow time of the normalised V (cheaper pass, TRAIN_STEPS), times
    (1 + j_weight J_train) where ``opts.j_weight`` is set."""
    family = param.family
    nodes = opts.train_rule.primary(problem.domain)
    penalised = opts.kappa_max is not None and not param.by_construction
    log_target = math.log(PENALTY_MARGIN * opts.kappa_max) if penalised else 0.0
    flow = opts.flow

    def loss(theta, points):
        params = param.to_params(theta)
        cond = condition(family, params, points)
        log_kappa = jnp.log(cond.upper) - jnp.log(cond.lower)
        if flow is None or opts.j_weight:
            j = tensor_mean(family.V, params, problem.system, problem.inputs, problem.q, nodes)
        if flow is not None:
            scaled = normalise(family, params, cond)
            t = jnp.mean(flow.times(family.V, scaled, TRAIN_STEPS, TRAIN_PHASES).time)
            j = t * (1.0 + opts.j_weight * j) if opts.j_weight else t
        total = j
        if penalised:
            total = total + PENALTY_WEIGHT * jnp.maximum(log_kappa - log_target, 0.0) ** 2
        return total, (j, log_kappa)

    return loss


class _Carry(NamedTuple):
    """Per start: the iterate, the optimiser state, and the best feasible iterate seen so far."""

    theta: Any
    state: Any
    best_theta: Any
    best_J: jax.Array  # J_train of best_theta (inf until a feasible iterate is seen)


def _make_chunk(loss, optimizer: optax.GradientTransformation, lbfgs: bool, project, log_limit: float):
    value_and_grad = jax.value_and_grad(loss, has_aux=True)

    def step(carry: _Carry, points):
        theta, state = carry.theta, carry.state
        (value, (j, log_kappa)), grad = value_and_grad(theta, points)
        better = (log_kappa <= log_limit) & (j < carry.best_J)
        best_theta = jax.tree_util.tree_map(lambda a, b: jnp.where(better, a, b), theta, carry.best_theta)
        best_J = jnp.where(better, j, carry.best_J)
        if lbfgs:
            updates, state = optimizer.update(
                grad, state, theta, value=value, grad=grad, value_fn=lambda t: loss(t, points)[0]
            )
        else:
            updates, state = optimizer.update(grad, state, theta)
        theta = optax.apply_updates(theta, updates)
        if project is not None:
            theta = project(theta)
        return _Carry(theta, state, best_theta, best_J), (value, j, log_kappa)

    @jax.jit
    def chunk(carry: _Carry, points):
        return jax.vmap(lambda c: jax.lax.scan(step, c, points))(carry)

    return chunk


def optimize_V(
    family: Family,
    problem: Problem,
    opts: SearchOptions = SearchOptions(),
    *,
    progress: bool | None = None,
    on_chunk: Callable[[int, float], None] | None = None,
    init: Params | None = None,
) -> SearchResult:
    """Search ``family`` for low J_X on ``problem`` under ``opts.kappa_max`` (see module doc).

    The result's J and J_err come from ``problem.rule`` (the reporting rule), its constraint
    values from the exact eigenvalues (quadratics) or a dense check set. Raises
    :class:`ConstraintViolation` (carrying the result) when the constraint does not hold. A
    KeyboardInterrupt after the first chunk of steps ends the search there: the result is the best
    so far, with ``interrupted`` set; before it, the interrupt propagates (nothing to keep).
    """
    require_x64("optimize_V")
    # reverse mode keeps every point of the training rule for every start alive
    check_memory(opts.train_rule, problem.domain.n, opts.starts, differentiated=True)
    t0 = time.perf_counter()
    param = parameterise(family, opts.kappa_max)
    log_limit = math.log(opts.kappa_max) if opts.kappa_max is not None else math.inf
    chunk, carry = _compiled(param, problem, opts, init, log_limit)
    checks = _CheckSets(problem.domain, opts.check_per_axis, opts.check_random, opts.seed)
    run = _Run(carry, best=np.full(opts.starts, np.inf))
    interrupted = False
    bar = tqdm(
        total=opts.steps,
        desc=f"optimize-V {family.name}",
        unit="step",
        delay=1.0,
        disable=progress is False or None,
    )
    try:
        while run.steps_run < opts.steps:
            n = min(CHUNK, opts.steps - run.steps_run)  # the last chunk runs what is left (one more compile)
            run.carry, outputs = chunk(run.carry, checks.draw(n))
            if _after_chunk(run, outputs, n, family, opts, log_limit, bar, on_chunk):
                break
    except KeyboardInterrupt:
        if run.initial_j is None:
            raise
        interrupted = True  # the carry is the last finished chunk's
    finally:
        bar.close()
    return _finish(param, problem, opts, run.carry, run.history, run.steps_run, run.initial_j, t0, interrupted)


def _compiled(param: Parameterisation, problem: Problem, opts: SearchOptions, init: Params | None, log_limit: float):
    """The compiled chunk of optimiser steps over every start (vmapped) and the first carry: the
    starts' initial thetas (``init``, default the family's example, then perturbations of it),
    their optimiser states, and no feasible iterate yet. ``log_limit``: log kappa_max (inf: none)."""
    loss = _objective(param, problem, opts)
    optimizer = _optimizer(opts)
    theta = initial_thetas(param, opts.starts, jax.random.PRNGKey(opts.seed), spread=opts.spread, init=init)
    # penalised families keep only iterates with some room below the bound on the training
    # check set, so that the final dense check (more points) still passes
    log_accept = log_limit + (0.0 if param.by_construction else math.log(ACCEPT_MARGIN))
    chunk = _make_chunk(loss, optimizer, opts.optimizer == "lbfgs", param.project, log_accept)
    # best_J of the carry's own dtype, not a weak type: the chunk's output must be its input's
    # type, else the second chunk compiles anew
    dtype = jax.tree_util.tree_leaves(theta)[0].dtype
    carry = _Carry(theta, jax.vmap(optimizer.init)(theta), theta, jnp.full(opts.starts, jnp.inf, dtype))
    return chunk, carry


@dataclass
class _Run:
    """The search so far: the carry of the last finished chunk, the history, each start's best
    loss, the steps since any start last improved, the steps run, and the objective at each
    start's initial point (None until the first chunk is done)."""

    carry: _Carry
    best: np.ndarray  # per start: a plateau means no start improves any more
    history: list[dict[str, Any]] = field(default_factory=list)
    since_best: int = 0
    steps_run: int = 0
    initial_j: np.ndarray | None = None


def _after_chunk(
    run: _Run, outputs, n: int, family: Family, opts: SearchOptions, log_limit: float, bar, on_chunk
) -> bool:
    """Record a chunk of ``n`` steps (history, plateau count, progress bar, ``on_chunk``); True
    when no start has improved by ``opts.tol`` in ``opts.patience`` steps. FloatingPointError
    when the loss became non-finite."""
    values, js, log_kappas = (np.asarray(a) for a in outputs)
    if run.initial_j is None:
        run.initial_j = js[:, 0]
    run.history += _history_rows(run.steps_run, values, js, log_kappas, opts.objective)
    run.steps_run += n
    ok = log_kappas[:, -1] <= log_limit + 1e-9
    if not np.isfinite(values).all():
        raise FloatingPointError(
            f"optimize-V {family.name}: the loss became non-finite at step {run.steps_run}"
        )
    current = values.min(axis=1)
    improved = current < run.best - opts.tol * np.abs(np.where(np.isfinite(run.best), run.best, 0.0))
    run.best = np.minimum(run.best, current)
    run.since_best = 0 if improved.any() else run.since_best + n
    bar.update(n)
    lead = int(np.argmin(np.where(ok, js[:, -1], np.inf))) if ok.any() else 0
    bar.set_postfix(
        **{"best_J" if opts.flow is None else "best_T": f"{js[lead, -1]:.5f}"},
        kappa=f"{np.exp(log_kappas[lead, -1]):.2f}",
        violation=f"{max(0.0, log_kappas[lead, -1] - log_limit):.2g}",
    )
    if on_chunk is not None:
        on_chunk(run.steps_run, float(run.best.min()))
    return run.since_best >= opts.patience


def _history_rows(first_step: int, values, js, log_kappas, objective: str = "J_train") -> list[dict[str, Any]]:
    """One row per step of a chunk and start: loss, the objective (J on the training rule, or
    the flow time), kappa."""
    starts, steps = values.shape
    return [
        {
            "step": first_step + k,
            "start": s,
            "loss": float(values[s, k]),
            objective: float(js[s, k]),
            "kappa": float(np.exp(log_kappas[s, k])),
        }
        for k in range(steps)
        for s in range(starts)
    ]


class _CheckSets:
    """Training check points: a fixed grid plus uniform random points drawn afresh at every step,
    so that a flexible V cannot hide a violation between fixed points."""

    def __init__(self, domain, per_axis: int, random: int, seed: int) -> None:
        self.grid = check_points(domain, per_axis)
        self.random = random
        self.lo, self.hi = np.asarray(domain.lo), np.asarray(domain.hi)
        self.rng = np.random.default_rng(seed + 1)

    def draw(self, steps: int) -> jax.Array:
        fresh = self.lo + (self.hi - self.lo) * self.rng.random((steps, self.random, len(self.lo)))
        grid = np.broadcast_to(self.grid, (steps, *self.grid.shape))
        return jnp.asarray(np.concatenate([grid, fresh], axis=1))


def _finish(param, problem, opts, carry: _Carry, history, steps_run, initial_j, t0, interrupted=False) -> SearchResult:
    """Keep the best feasible iterate of all starts (the last iterate where none was feasible),
    normalise it, check it on the dense set and score it with the reporting rule."""
    family = param.family
    limit = opts.kappa_max if opts.kappa_max is not None else math.inf
    best_J = np.asarray(carry.best_J)
    dense = jnp.asarray(check_points(problem.domain, opts.dense_per_axis, shell=2048))
    if np.isfinite(best_J).any():
        # the starts' kept iterates in order of J_train; the first that passes the dense check wins
        order = [int(s) for s in np.argsort(best_J) if np.isfinite(best_J[s])]
        thetas = carry.best_theta
    else:
        last = {row["start"]: row for row in history[-opts.starts :]}
        order = sorted(last, key=lambda s: last[s][opts.objective])
        thetas = carry.theta
    for best in order:
        params = param.to_params(jax.tree_util.tree_map(lambda a, b=best: a[b], thetas))
        cond = condition(family, params, dense)
        if float(cond.kappa) <= limit * (1 + 1e-9):
            break
    else:
        best = order[0]
        params = param.to_params(jax.tree_util.tree_map(lambda a, b=best: a[b], thetas))
    params = normalise(family, params, condition(family, params, dense))
    cond = condition(family, params, dense)
    params_np = {k: np.asarray(v, dtype=float) for k, v in params.items()}
    est = problem.score(family, {k: v[None] for k, v in params_np.items()}, progress=False)
    kappa = float(cond.kappa)
    method = constraint_method(family, opts.dense_per_axis, problem.domain.n)
    result = SearchResult(
        family=family,
        params=params_np,
        J=float(est.value[0]),
        J_err=float(est.error[0]),
        kappa=kappa,
        lower=float(cond.lower),
        upper=float(cond.upper),
        satisfied=kappa <= limit * (1 + 1e-9),
        best_start=int(best),
        steps_run=int(steps_run),
        seconds=time.perf_counter() - t0,
        initial_J=float(initial_j[best]),
        history=history,
        options=opts,
        constraint_method=method,
        interrupted=interrupted,
        flow_time=None if opts.flow is None else opts.flow.summary(family.V, params_np),
    )
    if not result.satisfied:
        raise ConstraintViolation(
            f"optimize-V {family.name}: the result violates the constraint: kappa = {kappa:.4g} > "
            f"kappa_max = {opts.kappa_max:g} ({method})",
            result,
        )
    return result

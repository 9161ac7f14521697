"""A gradient-based tuner: descend a smooth surrogate of the tune objective by differentiating
through the JAX simulator (docs/tune.md, "Gradient descent on a smooth surrogate").

The objective of ``lyapopt tune`` (effective times to the tolerance) is piecewise constant in the
parameters: a run's t_conv moves in whole controller periods, and the firmware's truncation and
wheel quantum make the motion itself piecewise constant. The surrogate replaces both:

    S(z) = mean over starts, robots and logged instants t_j of
           sqrt(x1^2 + x2^2 + delta^2) + (tol_position / tol_heading) sqrt(4 sin^2(x3 / 2) + delta^2)

over the objective's horizon with no stopping rule (the area under the distance-to-goal curve,
heading weighted by the ratio of the tolerances and counted modulo whole turns), under each of
the objective's robots made smooth (``smooth_profile``: no truncation, no wheel quantum; the
wheel clamp, the box, latencies and pose rate stay). Its gradient in the unit coordinates of
``Space`` comes from forward-mode differentiation through ``controllers.simulator.run_batch``
(``value_and_gradient``; tests check it against central finite differences), and optax's Adam
descends it in the unit box.
Every ``check_every`` steps the true objective scores the current point (eps rounded as ``Space.decode``
rounds it), and the best true value is what the tuner returns, so the two tuners are compared on the same number.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..laws import GradientGains
from ..profiles import RobotProfile
from ..simulator import run_batch
from .objective import Objective, evaluate
from .search import TuneOptions
from .space import Configs, Space, decode_unrounded

DELTA = 1e-3  # m: smooths the distance at the goal


def smooth_profile(robot: RobotProfile) -> RobotProfile:
    """``robot`` without its piecewise-constant parts (the driver's truncation, the wheel quantum)."""
    return robot.replace(name=f"{robot.name}+smooth", truncate=0.0, wheel_quantum=0.0)


def decode_jax(space: Space, z: jax.Array) -> tuple[dict[str, jax.Array], GradientGains]:
    """``Space.decode`` of one point as JAX arrays, without rounding eps (differentiable)."""
    v_params, gamma, k1, eps = decode_unrounded(z, space.kappa_max, jnp)
    return v_params, GradientGains(gamma, k1, 4.0 / k1, 2 * jnp.pi / eps)


def surrogate_fn(
    space: Space, objective: Objective, horizon: float | None = None
) -> Callable[[jax.Array], jax.Array]:
    """u (D,) in the unit box -> S (module docstring), continuous mode, jit-compatible."""
    starts = jnp.asarray(objective.starts.T)
    n = starts.shape[1]
    bounds = jnp.asarray(space.bounds())
    weight = objective.tol_position / objective.tol_heading
    keys = jax.random.split(jax.random.PRNGKey(objective.seed), n)
    # the objective's own settings (one mapping from Objective to Settings), logged, on smooth robots
    settings = [
        dataclasses.replace(objective.settings("continuous", smooth_profile(robot), horizon), log=True)
        for robot in objective.robots
    ]

    def value(u: jax.Array) -> jax.Array:
        z = bounds[:, 0] + jnp.clip(u, 0.0, 1.0) * (bounds[:, 1] - bounds[:, 0])
        v_one, g_one = decode_jax(space, z)
        g_one = g_one._replace(softening=jnp.asarray(objective.softening))
        v_params = {k: jnp.broadcast_to(v, (n,)) for k, v in v_one.items()}
        gains = GradientGains(*(jnp.broadcast_to(g, (n,)) for g in g_one))
        total = 0.0
        for st in settings:
            _, traj = run_batch(st, space.family.V, v_params, gains, starts, keys)
            x = traj.x  # (B, blocks, 3)
            distance = jnp.sqrt(x[..., 0] ** 2 + x[..., 1] ** 2 + DELTA**2)
            heading = jnp.sqrt(4.0 * jnp.sin(0.5 * x[..., 2]) ** 2 + DELTA**2)
            total = total + jnp.mean(distance + weight * heading)
        return total / len(settings)

    return value


def value_and_gradient(f: Callable[[jax.Array], jax.Array]) -> Callable[[jax.Array], tuple[jax.Array, jax.Array]]:
    """u -> (f(u), grad f(u)) by forward mode: one tangent per coordinate, batched.

    A space has at most 15 coordinates, and forward mode through the simulator's scan is cheaper
    to build than reverse mode (measured on the default objective, 2 cores: 24 s to trace and
    compile against 38 s, of which 13 s reverse mode's linearisation alone; 0.1 s a step both)
    and keeps no trajectory for the backward pass.
    """

    def value_and_slopes(u: jax.Array) -> tuple[jax.Array, jax.Array]:
        basis = jnp.eye(u.shape[0], dtype=u.dtype)
        return jax.vmap(lambda t: jax.jvp(f, (u,), (t,)), out_axes=(None, 0))(basis)

    return value_and_slopes


@dataclass(frozen=True)
class GradientOptions:
    """Budget (s), Adam's learning rate (unit-box coordinates per step), how often the true
    objective scores the current point, the starting point (as ``TuneOptions``) and the
    surrogate's horizon (default the objective's)."""

    budget_s: float = 60.0
    learning_rate: float = 0.02
    check_every: int = 5
    gamma0: float = TuneOptions.gamma0  # the CMA-ES search's starting point
    k10: float = TuneOptions.k10
    eps0: float = TuneOptions.eps0
    horizon: float | None = None
    max_steps: int | None = None
    z0: tuple[float, ...] | None = None  # a starting point of the space instead (e.g. a CMA-ES result)


@dataclass(frozen=True)
class GradientResult:
    """The best point by the true objective, its value, and one history row per step."""

    z: np.ndarray
    value: float
    configs: Configs
    history: list[dict[str, Any]]
    steps: int
    seconds: float


def gradient_tune(
    space: Space,
    objective: Objective,
    opts: GradientOptions = GradientOptions(),
    progress: Callable[[dict[str, Any]], None] | None = None,
    clock: Callable[[], float] = time.perf_counter,
) -> GradientResult:
    """Adam on the surrogate within ``opts.budget_s`` (continuous mode); the best true objective
    of the points it visited (checked every ``check_every`` steps and at the last)."""
    import optax

    t0 = clock()
    step_fn = jax.jit(value_and_gradient(surrogate_fn(space, objective, opts.horizon)))
    optimiser = optax.adam(opts.learning_rate)
    z0 = (
        space.encode(gamma=opts.gamma0, k1=opts.k10, eps=opts.eps0)
        if opts.z0 is None
        else np.asarray(opts.z0)
    )
    u = jnp.asarray(space.to_unit(z0))
    state = optimiser.init(u)
    best = {"value": math.inf, "z": None}
    history: list[dict[str, Any]] = []
    step = 0

    def check(u_now) -> float:
        z = space.from_unit(np.asarray(u_now))
        configs = space.decode(z[None], "continuous")
        value = float(evaluate(objective, configs, "continuous").value[0])
        if value < best["value"]:
            best.update(value=value, z=z, configs=configs)
        return value

    while True:
        elapsed = clock() - t0
        if step > 0 and (elapsed >= opts.budget_s or (opts.max_steps is not None and step >= opts.max_steps)):
            break
        value, grad = step_fn(u)
        if not (np.isfinite(float(value)) and np.all(np.isfinite(np.asarray(grad)))):
            raise FloatingPointError(f"gradient tuner: non-finite surrogate or gradient at step {step}")
        true = check(u) if step % opts.check_every == 0 else math.nan
        updates, state = optimiser.update(grad, state, u)
        u = jnp.clip(optax.apply_updates(u, updates), 0.0, 1.0)
        row = {
            "step": step,
            "seconds": clock() - t0,
            "surrogate": float(value),
            "objective": true,
            "best": best["value"],
        }
        history.append(row)
        if progress is not None:
            progress(row)
        step += 1
    check(u)
    return GradientResult(best["z"], best["value"], best["configs"], history, step, clock() - t0)

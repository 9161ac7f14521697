"""The gradient-flow-approximation law for any driftless system whose input fields and chosen
first brackets span R^n, and its closed loop on the ideal plant (docs/math.md section 7).

The system's extended matrix F(x) = (f_1, ..., f_m, [f_i, f_j], ...)(x)
(``ControlAffineSystem.extended_matrix``: brackets by ``jax.jacfwd`` or a closed form) must be
square and invertible on the states visited. The law is that of docs/math.md section 2 with one
oscillating pair per bracket, bracket k at the frequency K_k omega (K_k = 1, 3, 5, ...); for the
unicycle it is ``controllers.laws``' law (tested to 1e-12). The closed loop holds u between
controller updates (zero-order hold, as on a robot) and integrates dx/dt = sum_i u_i f_i(x) by
fixed-step RK4 inside each period: no robot profile, no saturation, no noise. Pure JAX; float64
needs ``lyapopt.configure()`` (the command line and the tests call it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lyapopt.errors import InputError
from lyapopt.oscillation import GradientGains, check_k1_k2, check_softening
from lyapopt.systems import ControlAffineSystem

MODES = ("sampling", "continuous")
SUBSTEPS = 4  # RK4 steps per controller period (docs/math.md section 7, "The ideal plant")
START_RADIUS = 1.0  # the default sphere of starts (docs/math.md section 7, "Starts")

# the defaults of ``lyapopt evaluate --system NAME`` for another system than the unicycle
# (docs/commands.md, "lyapopt evaluate"; docs/math.md section 7, "Gains")
DEFAULTS = {
    "gamma": 1.0, "eps": 0.1, "k1": 2.0, "mode": "sampling", "dt_ctrl": 1e-3, "substeps": SUBSTEPS, "tol": 0.05,
}  # fmt: skip

Potential = Callable[[Any, jax.Array], jax.Array]  # V(params, x) -> scalar


def frequency_multiples(count: int) -> tuple[int, ...]:
    """K_k = 1, 3, 5, ...: bracket k oscillates at K_k omega. Odd multiples: no sum or difference
    of two (even) equals a third (odd), nor does twice one, so no product of three of the
    oscillations has a nonzero mean (docs/math.md section 7, "Frequencies"); one bracket: K = 1,
    the unicycle's law."""
    return tuple(2 * k + 1 for k in range(count))


def check_system(system: ControlAffineSystem) -> None:
    """InputError unless F(x) is square: m inputs plus the chosen brackets make n columns."""
    columns = system.m + len(system.brackets)
    if columns != system.n:
        raise InputError(
            f"system {system.name}: its {system.m} input fields and {len(system.brackets)} brackets make "
            f"{columns} columns of F(x), the law needs n = {system.n} (docs/math.md section 7)"
        )


def coefficients(system: ControlAffineSystem, grad_v: jax.Array, x: jax.Array, gamma: Any) -> jax.Array:
    """a(x) = -gamma F(x)^-1 grad V(x)^T (docs/math.md sections 2 and 7), shape (n,): the first m
    entries drive the inputs, entry m + k the bracket k of ``system.brackets``."""
    return -gamma * jnp.linalg.solve(system.extended_matrix(x), grad_v)


def bracket_amplitudes(a_k: jax.Array, omega_k: jax.Array, gains: GradientGains) -> jax.Array:
    """(k1 A sign(a_k), k2 A), A = sqrt(omega_k) (sqrt(|a_k| + delta) - sqrt(delta)) (delta the
    softening; 0: A = sqrt(omega_k |a_k|)), computed as ``lyapopt.oscillation``'s amplitudes for
    the unicycle, the same operations in the same order; shape (2, #brackets)."""
    zero = a_k == 0
    delta = gains.softening
    size = jnp.where(zero, 1.0, jnp.abs(a_k))
    root = size / (jnp.sqrt(size + delta) + jnp.sqrt(delta))
    amp = jnp.where(zero, 0.0, jnp.sqrt(omega_k) * root)
    return jnp.stack([gains.k1 * amp * jnp.sign(a_k), gains.k2 * amp])


def oscillating_input(system: ControlAffineSystem, a: jax.Array, t: jax.Array, gains: GradientGains) -> jax.Array:
    """u (m,): u_i = a_i, and for bracket k = (i, j) at omega_k = K_k omega
    u_i += k1 A_k sign(a_k) cos(omega_k t), u_j += k2 A_k sin(omega_k t) (docs/math.md section 7)."""
    m = system.m
    multiples = jnp.asarray(frequency_multiples(len(system.brackets)), dtype=a.dtype)
    omega_k = multiples * gains.omega
    amps = bracket_amplitudes(a[m:], omega_k, gains)
    phase = omega_k * t
    cos, sin = jnp.cos(phase), jnp.sin(phase)
    u = a[:m]
    for k, (i, j) in enumerate(system.brackets):
        u = u.at[i].add(amps[0, k] * cos[k]).at[j].add(amps[1, k] * sin[k])
    return u


def control(
    system: ControlAffineSystem, V: Potential, params: Any, x: jax.Array, t: jax.Array, gains: GradientGains
) -> jax.Array:
    """The continuous-time law u(x, t), a re-evaluated at x."""
    grad_v = jax.grad(V, argnums=1)(params, x)
    return oscillating_input(system, coefficients(system, grad_v, x, gains.gamma), t, gains)


def averaged_coefficients(system: ControlAffineSystem, a: jax.Array, gains: GradientGains) -> jax.Array:
    """The coordinates in F(x) of the law's one-period mean velocity to second order (docs/math.md
    section 7, "The averaged motion"): a_i along f_i, and (k1 A_k)(k2 A_k) / (2 omega_k) sign(a_k)
    = (k1 k2 / 2) a_k along bracket k (without softening), which is 2 a_k under k1 k2 = 4."""
    m = system.m
    omega_k = jnp.asarray(frequency_multiples(len(system.brackets)), dtype=a.dtype) * gains.omega
    amps = bracket_amplitudes(a[m:], omega_k, gains)
    return jnp.concatenate([a[:m], amps[0] * amps[1] / (2.0 * omega_k)])


def rk4_held(system: ControlAffineSystem, u: jax.Array, x: jax.Array, h: float, steps: int) -> jax.Array:
    """``steps`` RK4 steps of length h of dx/dt = sum_i u_i f_i(x) with u constant."""

    def rate(y: jax.Array) -> jax.Array:
        return system.input_matrix(y) @ u

    def step(_, y: jax.Array) -> jax.Array:
        k1 = rate(y)
        k2 = rate(y + 0.5 * h * k1)
        k3 = rate(y + 0.5 * h * k2)
        k4 = rate(y + h * k3)
        return y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    return jax.lax.fori_loop(0, steps, step, x, unroll=steps <= 8)


def open_loop(
    system: ControlAffineSystem, a: jax.Array, x0: jax.Array, gains: GradientGains, duration: float, steps: int,
    t0: float = 0.0,
) -> jax.Array:  # fmt: skip
    """x(t0 + duration) under u(t) = ``oscillating_input(a, t)`` with a held and the oscillation in
    continuous time (no zero-order hold): the sampling mode's motion over one hold, by ``steps``
    RK4 steps. The measure of the averaged motion (tests/test_driftless.py)."""
    h = duration / steps

    def rate(y: jax.Array, t: jax.Array) -> jax.Array:
        return system.input_matrix(y) @ oscillating_input(system, a, t, gains)

    def step(i, y: jax.Array) -> jax.Array:
        t = t0 + i * h
        k1 = rate(y, t)
        k2 = rate(y + 0.5 * h * k1, t + 0.5 * h)
        k3 = rate(y + 0.5 * h * k2, t + 0.5 * h)
        k4 = rate(y + h * k3, t + h)
        return y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    return jax.lax.fori_loop(0, steps, step, x0)


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value < math.inf):
        raise InputError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Loop:
    """The closed loop on the ideal plant (docs/math.md section 7): the system, the law's gains
    (``omega`` = 2 pi / eps, the base frequency), the mode (sampling: a held on [j eps, (j+1) eps);
    continuous: a at every update), the controller period dt_ctrl (s; u held in between), RK4
    ``substeps`` per period, the horizon (s; sampling: rounded up to whole periods eps,
    continuous: to whole updates) and the tolerance on the Euclidean |x|. Checked once, when made;
    hashable, a static argument of the jitted loop."""

    system: ControlAffineSystem
    gains: GradientGains
    mode: str = "sampling"
    dt_ctrl: float = 1e-3
    substeps: int = SUBSTEPS
    horizon: float = 20.0
    tol: float = 0.05

    def __post_init__(self) -> None:
        check_system(self.system)
        g = self.gains
        gains = GradientGains(*(_positive(n, float(v)) for n, v in zip(("gamma", "k1", "k2", "omega"), g[:4])),
                              check_softening(float(g.softening)))  # fmt: skip
        check_k1_k2(gains.k1, gains.k2)
        object.__setattr__(self, "gains", gains)
        if self.mode not in MODES:
            raise InputError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        for name in ("dt_ctrl", "horizon", "tol"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or not 1 <= self.substeps <= 1024:
            raise InputError(f"substeps must be an integer in 1..1024, got {self.substeps!r}")
        if self.mode == "sampling":
            per = self.eps / self.dt_ctrl
            if per < 0.5 or abs(per - round(per)) > 1e-9 * per:
                raise InputError(
                    f"sampling mode: the controller period {self.dt_ctrl:g} s must divide eps = 2 pi / omega = "
                    f"{self.eps:g} s"
                )
        if self.updates > 10**8:
            raise InputError(f"horizon / dt_ctrl = {self.updates} updates: at most 1e8")

    @property
    def eps(self) -> float:
        """The period of the base oscillation, 2 pi / omega (s): the sampling mode's hold."""
        return 2.0 * math.pi / self.gains.omega

    @property
    def block(self) -> int:
        """Updates per hold of a: eps / dt_ctrl (sampling), 1 (continuous)."""
        return round(self.eps / self.dt_ctrl) if self.mode == "sampling" else 1

    @property
    def updates(self) -> int:
        """Controller updates in the horizon, a whole number of blocks."""
        return math.ceil(self.horizon / self.dt_ctrl / self.block - 1e-9) * self.block

    @property
    def horizon_run(self) -> float:
        """The horizon actually run: updates x dt_ctrl (s)."""
        return self.updates * self.dt_ctrl


class LoopResult(NamedTuple):
    """Per start (NumPy): ``t_conv`` the first update time after which |x| <= tol at every update
    to the horizon's end (inf: outside at the end, or never inside), ``final_norm`` |x| at the
    horizon, ``final_state`` (S, n), ``max_input`` (S, m) the largest |u_i| commanded."""

    t_conv: np.ndarray
    final_norm: np.ndarray
    final_state: np.ndarray
    max_input: np.ndarray


def _run_one(loop: Loop, V: Potential, params: Any, x0: jax.Array) -> tuple[jax.Array, ...]:
    """One start: an outer ``lax.scan`` over holds of a (sampling: eps; continuous: one update),
    an inner one over the updates of a hold. Returns (last outside update index, x, max |u|)."""
    system, gains, dt = loop.system, loop.gains, loop.dt_ctrl
    block, h = loop.block, loop.dt_ctrl / loop.substeps
    grad = jax.grad(V, argnums=1)

    def a_of(x: jax.Array) -> jax.Array:
        return coefficients(system, grad(params, x), x, gains.gamma)

    def update(carry, k):
        x, a, last_out, umax = carry
        last_out = jnp.where(jnp.sqrt(jnp.sum(x * x)) > loop.tol, k, last_out)
        u = oscillating_input(system, a, k * dt, gains)
        return (rk4_held(system, u, x, h, loop.substeps), a, last_out, jnp.maximum(umax, jnp.abs(u))), None

    def hold(carry, j):
        x, _, last_out, umax = carry
        ks = (j * block + jnp.arange(block)).astype(x.dtype)
        carry, _ = jax.lax.scan(update, (x, a_of(x), last_out, umax), ks)
        return carry, None

    init = (x0, jnp.zeros(system.n, x0.dtype), jnp.asarray(-1.0, x0.dtype), jnp.zeros(system.m, x0.dtype))
    (x, _, last_out, umax), _ = jax.lax.scan(hold, init, jnp.arange(loop.updates // block))
    n_updates = float(loop.updates)
    last_out = jnp.where(jnp.sqrt(jnp.sum(x * x)) > loop.tol, n_updates, last_out)
    return last_out, x, umax


_run_batch = jax.jit(jax.vmap(_run_one, in_axes=(None, None, None, 0)), static_argnums=(0, 1))


def simulate(loop: Loop, V: Potential, params: Any, starts: Any) -> LoopResult:
    """The closed loop from every start of ``starts`` (S, n), jitted and vmapped over the starts;
    ``V(params, x)`` the potential (``params`` shared by every start)."""
    x0 = jnp.asarray(np.asarray(starts, dtype=float))
    if x0.ndim != 2 or x0.shape[1] != loop.system.n or len(x0) == 0:
        raise InputError(f"starts must have shape (S, {loop.system.n}), got {tuple(x0.shape)}")
    last_out, x, umax = _run_batch(loop, V, params, x0)
    last_out, x = np.asarray(last_out), np.asarray(x)
    t_conv = np.where(last_out >= loop.updates, np.inf, (last_out + 1.0) * loop.dt_ctrl)
    return LoopResult(t_conv, np.linalg.norm(x, axis=1), x, np.asarray(umax))


def diagonal_potential(weights: Any) -> tuple[Potential, jax.Array]:
    """V(x) = sum_i c_i x_i^2 as (V, params) for :func:`simulate`; every c_i finite and > 0."""
    c = np.asarray(weights, dtype=float)
    if c.ndim != 1 or not np.all(np.isfinite(c)) or not np.all(c > 0):
        raise InputError(f"the diagonal weights must be finite numbers > 0, got {list(np.atleast_1d(c))}")
    return _diagonal_V, jnp.asarray(c)


def _diagonal_V(c: jax.Array, x: jax.Array) -> jax.Array:
    return jnp.sum(c * x * x)


def sphere_starts(n: int, count: int | None = None, radius: float = START_RADIUS, seed: int = 0) -> np.ndarray:
    """Starts on the sphere |x| = radius in R^n (docs/math.md section 7, "Starts"): the 2n points
    +-radius e_i first, then count - 2n directions drawn uniformly (normalised standard normals of
    ``numpy.random.default_rng(seed)``); count default 4n, at least 2n. Shape (count, n)."""
    count = 4 * n if count is None else count
    if not 2 * n <= count <= 100_000:
        raise InputError(f"the sphere of starts needs 2n = {2 * n} to 100000 points, got {count}")
    radius = _positive("the sphere's radius", radius)
    axes = np.concatenate([np.eye(n), -np.eye(n)])
    draws = np.random.default_rng(seed).standard_normal((count - 2 * n, n))
    draws /= np.linalg.norm(draws, axis=1, keepdims=True)
    return radius * np.concatenate([axes, draws])

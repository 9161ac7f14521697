"""Control laws: the gradient-flow-approximation controller (docs/math.md section 2) and the
baselines (docs/math.md section 6: two polar laws and the graceful law). Pure JAX functions of one state; the simulator and the robot
node both call these (batch with ``jax.vmap``). Then the law types the controller runs over a
batch: the :class:`Law` protocol, the shipped laws and their registry ``LAWS``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, Protocol

import jax
import jax.numpy as jnp

from lyapopt.errors import InputError
from lyapopt.oscillation import GradientGains as GradientGains
from lyapopt.oscillation import bracket_coefficients as bracket_coefficients
from lyapopt.oscillation import check_k1_k2, check_softening
from lyapopt.oscillation import oscillation_amplitudes as oscillation_amplitudes

GradV = Callable[[jax.Array], jax.Array]  # x (3,) -> grad V(x) (3,)


class AstolfiGains(NamedTuple):
    """k_rho > 0, k_alpha > k_rho, k_beta < 0 (docs/math.md section 6)."""

    k_rho: jax.Array
    k_alpha: jax.Array
    k_beta: jax.Array


class AicardiGains(NamedTuple):
    """g, k, h > 0 (docs/math.md section 6)."""

    g: jax.Array
    k: jax.Array
    h: jax.Array


class GracefulGains(NamedTuple):
    """The graceful law's constants (docs/math.md section 6; nav2_graceful_controller's names):
    k_phi, k_delta > 0 (the curvature law), beta > 0, lam > 0 (the slowdown with curvature),
    slowdown_radius > 0 (m), 0 < v_min <= v_max (m/s), w_max > 0 (rad/s), and the final rotation
    inside rotate_radius (m): w = rotate_gain * heading error * w_max, at least w_min_rotate."""

    k_phi: jax.Array
    k_delta: jax.Array
    beta: jax.Array
    lam: jax.Array
    slowdown_radius: jax.Array
    v_min: jax.Array
    v_max: jax.Array
    w_max: jax.Array
    rotate_radius: jax.Array
    rotate_gain: jax.Array
    w_min_rotate: jax.Array


# nav2_graceful_controller's parameter defaults (src/parameter_handler.cpp), but for the two that
# meet the goal: the final rotation starts inside rotate_radius (nav2: the goal checker's xy
# tolerance, 0.25 m by default), here inside the default stop rule's radius (5 mm tolerance less
# its 2.5 mm margin), where the stop can end it, and v_min (nav2 0.1 m/s)
NAV2_GRACEFUL_DEFAULTS = {
    "k_phi": 2.0, "k_delta": 1.0, "beta": 0.4, "lam": 2.0, "slowdown_radius": 1.5,
    "v_min": 0.1, "v_max": 0.5, "w_max": 1.0, "rotate_radius": 0.002, "rotate_gain": 0.5, "w_min_rotate": 0.25,
}  # fmt: skip


def combine(a: jax.Array, amplitudes: jax.Array, cos_sin: jax.Array) -> jax.Array:
    """u = (a_1, a_2) + amplitudes * (cos(omega t), sin(omega t)); the simulator passes a carried
    (cos, sin) pair, the robot node the direct one (docs/math.md section 2)."""
    return a[:2] + amplitudes * cos_sin


def oscillating_input(a: jax.Array, t: jax.Array, gains: GradientGains) -> jax.Array:
    """u_1 = a_1 + k1 sqrt(omega |a_12|) sign(a_12) cos(omega t),
    u_2 = a_2 + k2 sqrt(omega |a_12|) sin(omega t)  (docs/math.md section 2)."""
    phase = gains.omega * t
    return combine(a, oscillation_amplitudes(a, gains), jnp.stack([jnp.cos(phase), jnp.sin(phase)]))


def gradient_control(grad_v: GradV, x: jax.Array, t: jax.Array, gains: GradientGains) -> jax.Array:
    """The continuous-time law u(x, t) with a re-evaluated at x."""
    return oscillating_input(bracket_coefficients(grad_v(x), x, gains.gamma), t, gains)


def nearest_turn(angle: jax.Array, xp: Any = jnp) -> jax.Array:
    """angle - 2 pi round(angle / 2 pi), in [-pi, pi]: the heading error modulo whole turns, with
    no trigonometric function (the simulator calls it at every update). ``xp``: the array module
    (NumPy for the MuJoCo plant's metrics)."""
    return angle - 2.0 * xp.pi * xp.round(angle / (2.0 * xp.pi))


def law_heading(measured: jax.Array, previous: jax.Array, margin: float) -> jax.Array:
    """The heading error the law sees (docs/math.md section 2, "The heading the law sees"): the
    measured one on the branch nearest the heading the law saw last, so that it runs on through
    +-pi, and brought back by a whole turn once its size exceeds pi + margin. margin = inf: the
    heading unwound since the start; margin = 0: the wrapped heading of the pose."""
    h = previous + nearest_turn(measured - previous)
    return jnp.where(jnp.abs(h) > jnp.pi + margin, nearest_turn(h), h)


def reached(x: jax.Array, tol_position: float, tol_heading: float) -> jax.Array:
    """The stopping rule (docs/math.md section 5): x1^2 + x2^2 <= tol_position^2 and
    |x3| <= tol_heading, x3 modulo whole turns. x of shape (3,) or (3, B); the simulator, the node
    and compare use it."""
    return (x[0] ** 2 + x[1] ** 2 <= tol_position**2) & (jnp.abs(nearest_turn(x[2])) <= tol_heading)


def wrap(angle: jax.Array, xp: Any = jnp) -> jax.Array:
    """Angle wrapped to (-pi, pi]; ``xp=numpy`` for plain floats outside JAX (the node's pose
    callback, where a JAX dispatch would cost about 0.1 ms)."""
    return xp.arctan2(xp.sin(angle), xp.cos(angle))


def astolfi_control(x: jax.Array, gains: AstolfiGains) -> jax.Array:
    """Polar law u_1 = k_rho rho, u_2 = k_alpha alpha + k_beta beta, driving backwards when the
    goal is behind (|alpha| > pi/2) (docs/math.md section 6)."""
    rho = jnp.hypot(x[0], x[1])
    alpha = wrap(jnp.arctan2(-x[1], -x[0]) - x[2])
    backwards = jnp.abs(alpha) > jnp.pi / 2
    alpha = jnp.where(backwards, wrap(alpha + jnp.pi), alpha)
    beta = wrap(-x[2] - alpha)
    direction = jnp.where(backwards, -1.0, 1.0)
    return jnp.stack([direction * gains.k_rho * rho, gains.k_alpha * alpha + gains.k_beta * beta])


def aicardi_control(x: jax.Array, gains: AicardiGains) -> jax.Array:
    """Aicardi et al. 1995: e = rho, theta = atan2(-x2, -x1), a = wrap(theta - x3),
    u_1 = g e cos a, u_2 = k a + g cos(a) sinc(a) (a + h theta) (docs/math.md section 6)."""
    e = jnp.hypot(x[0], x[1])
    theta = jnp.arctan2(-x[1], -x[0])
    a = wrap(theta - x[2])
    sinc = jnp.sinc(a / jnp.pi)
    return jnp.stack(
        [gains.g * e * jnp.cos(a), gains.k * a + gains.g * jnp.cos(a) * sinc * (a + gains.h * theta)]
    )


def graceful_curvature(r: jax.Array, phi: jax.Array, delta: jax.Array, gains: GracefulGains) -> jax.Array:
    """Park and Kuipers' path curvature toward the goal, of the egocentric polar coordinates
    (docs/math.md section 6): kappa = -(k_delta (delta - atan(-k_phi phi))
    + (1 + k_phi / (1 + (k_phi phi)^2)) sin delta) / r."""
    steer = gains.k_delta * (delta - jnp.arctan(-gains.k_phi * phi))
    feedback = (1.0 + gains.k_phi / (1.0 + (gains.k_phi * phi) ** 2)) * jnp.sin(delta)
    return -(steer + feedback) / r


def graceful_control(x: jax.Array, gains: GracefulGains) -> jax.Array:
    """The graceful law as nav2's graceful controller runs it toward a goal pose (docs/math.md
    section 6): the curvature of :func:`graceful_curvature`, the speed v_max / (1 + beta |kappa|^lam)
    slowed to v_max r / slowdown_radius near the goal and clamped to [v_min, v_max], the turn rate
    kappa v within +-w_max (v then follows the curvature), and inside rotate_radius a rotation in
    place toward the goal heading."""
    r = jnp.hypot(x[0], x[1])
    bearing = jnp.arctan2(-x[1], -x[0])  # of the goal seen from the robot
    phi, delta = wrap(-bearing), wrap(x[2] - bearing)
    far = r >= gains.rotate_radius
    kappa = graceful_curvature(jnp.where(far, r, 1.0), phi, delta, gains)
    v = gains.v_max / (1.0 + gains.beta * jnp.abs(kappa) ** gains.lam)
    v = jnp.clip(jnp.minimum(gains.v_max * r / gains.slowdown_radius, v), gains.v_min, gains.v_max)
    w = jnp.clip(kappa * v, -gains.w_max, gains.w_max)
    v = jnp.where(kappa != 0.0, w / jnp.where(kappa != 0.0, kappa, 1.0), v)
    w_rotate = gains.rotate_gain * wrap(-x[2]) * gains.w_max
    w_rotate = jnp.copysign(jnp.maximum(jnp.abs(w_rotate), gains.w_min_rotate), w_rotate)
    return jnp.where(far, jnp.stack([v, w]), jnp.stack([jnp.zeros_like(v), w_rotate]))


def check_gradient_gains(gamma: float, k1: float, k2: float, omega: float, softening: float = 0.0) -> None:
    """Validate at the boundary; messages name the field and the allowed range."""
    for name, value in (("gamma", gamma), ("k1", k1), ("k2", k2), ("omega", omega)):
        if not (jnp.isfinite(value) and value > 0):
            raise InputError(f"{name} must be a finite number > 0, got {value}")
    check_k1_k2(k1, k2)
    check_softening(softening)


# --- the law types the controller runs (controllers.controller.Controller.law) ---------------


def _batched(f: Callable, in_axes: tuple) -> Callable:
    """vmap a law written for one state over the batch: parameters lead, states trail."""
    return jax.vmap(f, in_axes=in_axes, out_axes=-1)


class LawParams(NamedTuple):
    """The traced part of a controller: V's parameters and the gains, each leaf (B, ...)."""

    v_params: Any
    gains: Any


@dataclass(frozen=True)
class GradientLaw:
    """The gradient-flow-approximation law of V(params, x) (docs/math.md section 2)."""

    V: Callable[[Any, jax.Array], jax.Array]
    name = "gradient"
    gains_type = GradientGains
    oscillates = True

    @classmethod
    def of(cls, V: Callable | None) -> GradientLaw:
        """The law of V (a law type and a V make the law: ``settings.law_of``)."""
        return cls(V)

    def coefficients(self, params: LawParams, x: jax.Array) -> jax.Array:
        """a(x) (3, B) = -gamma F^-1(x) grad V(x)."""

        def one(prm, xx, gamma):
            return bracket_coefficients(jax.grad(self.V, argnums=1)(prm, xx), xx, gamma)

        return _batched(one, (0, 1, 0))(params.v_params, x, params.gains.gamma)


@dataclass(frozen=True)
class _PolarLaw:
    """A polar baseline: u = control(x, gains) at every update, no oscillation."""

    oscillates = False

    @classmethod
    def of(cls, V: Callable | None) -> _PolarLaw:
        """The law (it has no V)."""
        return cls()

    def command(self, params: LawParams, x: jax.Array, t: jax.Array) -> jax.Array:
        return _batched(self.control, (1, 0))(x, params.gains)

    @classmethod
    def checked_gains(cls, values: dict[str, Any], where: str, error: type[Exception] = InputError) -> Any:
        """The gains of a file's or a parameter set's numbers (``where.name``, docs/math.md section
        6): every field present, a finite number, each within the range its class's docstring
        gives; ``error`` names the first that is not."""
        for name in cls.gains_type._fields:
            value = values.get(name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise error(f"field '{where}.{name}' must be a finite number ({cls.name} gain), got {value!r}")
        gains = cls.gains_type(**{name: float(values[name]) for name in cls.gains_type._fields})
        wrong = cls.gain_rule(gains)
        if wrong:
            raise error(f"fields '{where}' ({cls.name} gains): {wrong}")
        return gains

    @staticmethod
    def gain_rule(gains: Any) -> str:
        """'' where the gains are admissible, else what is wrong (every gain > 0 by default)."""
        bad = [name for name, value in gains._asdict().items() if not value > 0]
        return f"{', '.join(bad)} must be > 0" if bad else ""


@dataclass(frozen=True)
class AstolfiLaw(_PolarLaw):
    """The polar baseline of Astolfi (docs/math.md section 6)."""

    name = "astolfi"
    gains_type = AstolfiGains
    control = staticmethod(astolfi_control)
    default_gains = AstolfiGains(3.0, 8.0, -1.5)  # the textbook example (docs/math.md section 6)

    @staticmethod
    def gain_rule(gains: AstolfiGains) -> str:
        if gains.k_rho > 0 and gains.k_alpha > gains.k_rho and gains.k_beta < 0:
            return ""
        return f"need k_rho > 0, k_alpha > k_rho and k_beta < 0, got {tuple(gains)}"


@dataclass(frozen=True)
class AicardiLaw(_PolarLaw):
    """The polar baseline of Aicardi et al. (docs/math.md section 6)."""

    name = "aicardi"
    gains_type = AicardiGains
    control = staticmethod(aicardi_control)
    default_gains = AicardiGains(1.0, 2.0, 1.0)  # docs/math.md section 6


@dataclass(frozen=True)
class GracefulLaw(_PolarLaw):
    """The graceful law of Park and Kuipers with nav2's speed rule and final rotation
    (docs/math.md section 6)."""

    name = "graceful"
    gains_type = GracefulGains
    control = staticmethod(graceful_control)
    default_gains = GracefulGains(**NAV2_GRACEFUL_DEFAULTS)

    @staticmethod
    def gain_rule(gains: GracefulGains) -> str:
        wrong = _PolarLaw.gain_rule(gains)
        if not wrong and gains.v_min > gains.v_max:
            wrong = f"v_min ({gains.v_min!r}) must be <= v_max ({gains.v_max!r})"
        return wrong


class Law(Protocol):
    """What the controller runs (docs/architecture.md, "Adding a law"): a hashable value (a frozen
    dataclass) with a ``name``, its ``gains_type`` (a NamedTuple of arrays), whether it
    ``oscillates`` and, made by ``of(V)``:

    - an oscillating law (the gradient-flow approximation) gives the coefficients a(x) (3, B)
      through ``coefficients(params, x)``; the controller adds the oscillation and holds a(x)
      over the period in sampling mode;
    - any other law gives its command u (2, B) through ``command(params, x, t)``.

    A law without V may carry ``default_gains`` (an instance of its gains type), which
    ``lyapopt simulate --controller NAME`` runs with.

    Register a law with :func:`register_law` to name it on the command line and in files."""

    name: str
    gains_type: type
    oscillates: bool

    @classmethod
    def of(cls, V: Callable | None) -> Law: ...


LAWS: dict[str, type] = {}


def register_law(law: type) -> type:
    """Add a law type to LAWS under its ``name`` (usable as a class decorator); refused, naming
    what is missing, unless it follows the :class:`Law` protocol."""
    check_law_type(law)
    LAWS[law.name] = law
    return law


def check_law_type(law: Any, error: type[Exception] = InputError) -> type:
    """``law`` if it is a type following the :class:`Law` protocol, else ``error`` naming the
    missing attribute."""
    if not isinstance(law, type):
        raise error(f"a law must be a class following controllers.controller.Law, got {law!r}")
    needs = ("name", "gains_type", "oscillates", "of")
    missing = [a for a in needs if not hasattr(law, a)]
    if not missing:
        missing = ["coefficients" if law.oscillates else "command"]
        missing = [a for a in missing if not callable(getattr(law, a, None))]
    if missing:
        raise error(f"law {law.__name__} lacks {', '.join(missing)} (controllers.controller.Law)")
    return law


for _law in (GradientLaw, AstolfiLaw, AicardiLaw, GracefulLaw):
    register_law(_law)


def law_type(value: Any, field: str = "controller", error: type[Exception] = InputError) -> type:
    """The law type that ``value`` is (any type following the Law protocol) or names (LAWS; the
    edges: CLI, V file, ROS parameters)."""
    if isinstance(value, type):
        return check_law_type(value, error)
    if isinstance(value, str) and value in LAWS:
        return LAWS[value]
    raise error(f"{field} must be one of {', '.join(LAWS)}, got {value!r}")

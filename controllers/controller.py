"""The controller: one specification and one update, called by the simulator (a batch of runs, in
a ``lax.scan``) and by the robot node (one run, jitted) alike (docs/architecture.md, docs/math.md
section 2).

A :class:`Controller` is what the node runs: the law (with V), its mode, how it saturates, the
heading rule, the pose estimate, the stop rule, the period and the robot profile the controller
*predicts and saturates with*. The plant (latency, pose model, firmware, wheels) is not in it: the
simulator's plant and the real robot are separate (``controllers.simulator``).

One update at time t with the pose z received (``fresh``: a new pose since the last update):

    w      = the believed wheel speeds: the last update's moved toward its command by at most
             a h, h the controller period (one period per update, as the timer keeps time), or
             through the wheel dynamics of the controller's profile where it has them
                                                             (controllers.stopping.believed_wheels)
    x      = z, or with estimator_gain the estimate corrected by a fresh z and carried ahead
             through the commands on their way                       (controllers.estimator)
    x_3    = law_heading(x_3, the heading of the last update, heading_margin)
    tau    = t, or under time scaling tau_prev + (t - t_prev) / s_prev
    a      = -gamma F^-1(x) grad V(x): sampling, at the first update of each period
             [j eps, (j+1) eps), j = floor(t / eps), held in between; continuous, every update
    stop   = stop_due(x, motion of w, fresh)                             (controllers.stopping)
    again  = with the rule's settle time S: settle S s at rest after the braking ramp, then the
             mean of the fresh poses of the next S s; outside the tolerance the law drives again,
             inside it the controller stays stopped for good (without S: stopped for good at once)
    u_raw  = a_1 + k1 A cos(omega tau), a_2 + k2 A sin(omega tau)   (the baselines: their law)
    u      = published(u_raw / s, profile), s the approach limit's (and time scaling's) factor;
             once stopped, the braking ramp from the motion of w

Arrays carry the batch last: a pose is (3, B), the node's B is 1. The law's parameters (V's and
the gains) carry it first, as ``jax.vmap`` over V wants them.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from lyapopt.errors import InputError
from lyapopt.stoprule import StopRule, check_stop_rule
from lyapopt.validate import number_in

from .estimator import ahead, check_gain, corrected, latency_updates, predicted_pose
from .laws import (
    LAWS,
    Law,
    LawParams,
    check_law_type,
    combine,
    law_heading,
    oscillating_input,
    oscillation_amplitudes,
    reached,
)
from .laws import AicardiLaw as AicardiLaw  # the law types, re-exported where the Controller is
from .laws import AstolfiLaw as AstolfiLaw
from .laws import GradientLaw as GradientLaw
from .laws import law_type as law_type
from .laws import register_law as register_law
from .profiles import BURGER, RobotProfile
from .robot import has_dynamics, published, time_scale
from .stopping import believed_motion, believed_wheels, braking_command, stop_and_approach


class Mode(enum.Enum):
    """When a(x) is evaluated (docs/math.md section 2): held over each period eps (the published
    pi_eps solutions) or at every update."""

    SAMPLING = "sampling"
    CONTINUOUS = "continuous"


class Saturation(enum.Enum):
    """How the command meets the profile's limits (docs/math.md section 2, "Saturation"): clipped
    as the firmware clips it, or the law's time slowed by the factor its command exceeds them."""

    CLIP = "clip"
    TIME_SCALE = "time_scale"


def named(kind: type[enum.Enum], value: Any, field: str, error: type[Exception] = InputError) -> Any:
    """The member of ``kind`` that ``value`` is or names (the edges: CLI, V file, ROS parameters)."""
    if isinstance(value, kind):
        return value
    try:
        return kind(value)
    except ValueError:
        allowed = " or ".join(m.value for m in kind)
        raise error(f"{field} must be {allowed}, got {value!r}") from None


def needs_continuous(oscillates: bool, mode: Any, saturation: Any, estimator_gain: Any) -> tuple[str, ...]:
    """The options asked for that need the gradient law in continuous mode (docs/math.md section 2:
    time scaling slows the law's own time, the pose estimate runs between fresh poses), by field
    name ("saturation", "estimator_gain"); () when every one applies. The one place this rule is
    written: the Controller, the V file's section, the command line and the node's parameters
    call it, each naming its own field, flag or parameter."""
    if oscillates and named(Mode, mode, "mode") is Mode.CONTINUOUS:
        return ()
    out = ("saturation",) if named(Saturation, saturation, "saturation") is Saturation.TIME_SCALE else ()
    return out + (("estimator_gain",) if estimator_gain is not None else ())


@dataclass(frozen=True)
class Controller:
    """What the robot node runs (static: one compile per distinct Controller). Checked once, here;
    the V file, the presets, the node's parameters and the command line all make one."""

    law: Law
    mode: Mode = Mode.SAMPLING
    saturation: Saturation = Saturation.CLIP
    profile: RobotProfile = BURGER  # the profile it saturates and predicts with (not the plant)
    period: float = 5e-4  # s
    tol_position: float = 0.005  # m
    tol_heading: float = 0.05  # rad
    heading_margin: float = math.inf  # rad (controllers.laws.law_heading; inf: the heading unwound)
    estimator_gain: float | None = None  # controllers.estimator; None: the law sees the pose received
    stop: StopRule = StopRule()  # controllers.stopping
    # sampling mode, s: None refreshes a(x) on the grid j eps (the published pi_eps solutions); a
    # number r >= 0 is a node's restart rule instead: a(x) refreshed at the first update at which
    # t - t_refresh >= eps + r, measured at the updates (r: how late its timer runs; 0: on time)
    sampling_restart: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.law, type) or not hasattr(self.law, "name"):
            raise InputError(f"law must be a law value (one of {', '.join(LAWS)}, or a Law), got {self.law!r}")
        check_law_type(type(self.law))
        object.__setattr__(self, "mode", named(Mode, self.mode, "mode"))
        object.__setattr__(self, "saturation", named(Saturation, self.saturation, "saturation"))
        if not isinstance(self.profile, RobotProfile):
            raise InputError(f"the controller's profile must be a RobotProfile, got {type(self.profile).__name__}")
        number_in(self.period, "period", 1e-6, 1.0, unit="s")
        number_in(self.tol_position, "tol_position", 0.0, open_lo=True, unit="m")
        number_in(self.tol_heading, "tol_heading", 0.0, open_lo=True, unit="rad")
        if not (self.heading_margin >= 0):  # inf allowed: the heading unwound
            raise InputError(f"heading_margin must be >= 0 rad (inf: never turned back), got {self.heading_margin}")
        check_gain(self.estimator_gain)
        wrong = needs_continuous(self.law.oscillates, self.mode, self.saturation, self.estimator_gain)
        if "saturation" in wrong:
            raise InputError("saturation time_scale needs the gradient controller in continuous mode")
        if wrong:
            raise InputError("estimator_gain needs the gradient controller in continuous mode")
        check_stop_rule(self.stop, self.tol_position, self.tol_heading, "stop")

    @property
    def sampling(self) -> bool:
        """a(x) held over each period eps (an oscillating law in sampling mode)."""
        return self.law.oscillates and self.mode is Mode.SAMPLING

    @property
    def in_flight(self) -> int:
        """Commands on their way to the robot at an update, as the estimator has it: the profile's
        command latency and half its motor period (the mean wait for the motor loop's next tick) in
        whole controller periods (0 without the estimator)."""
        if self.estimator_gain is None:
            return 0
        return latency_updates(self.profile.command_latency + 0.5 * self.profile.motor_period, self.period)

    @property
    def stop_rule(self) -> StopRule:
        """The stop rule as the update applies it: its latency allowance extended by the profile's
        motor period, the longest a command waits for the motor loop's next tick (docs/math.md
        section 2, "Stopping")."""
        if self.profile.motor_period == 0 or self.stop.immediate:
            return self.stop
        return self.stop._replace(latency=self.stop.latency + self.profile.motor_period)

    @property
    def pose_delay(self) -> int:
        """Updates a pose lags the robot by, as the estimator has it (0 without the estimator)."""
        if self.estimator_gain is None:
            return 0
        return latency_updates(self.profile.pose.latency, self.period)


class ControllerState(NamedTuple):
    """What the controller keeps between updates; every array has the batch last."""

    a: jax.Array  # (3, B) the bracket coefficients of the last update (held in sampling mode)
    amplitudes: jax.Array  # (2, B) their oscillation amplitudes
    period: jax.Array  # (B,) the sampling period j the held a belongs to (-1: none yet)
    done: jax.Array  # (B,) stopped (braking, at rest, or for good)
    final: jax.Array  # (B,) stopped for good (done, without the stop rule's settle time)
    rest_t: jax.Array  # (B,) when the braking ramp ended (-1: not at rest)
    rest_sum: jax.Array  # (3, B) the sum of the fresh poses of the look again at rest
    rest_n: jax.Array  # (B,) how many
    tau: jax.Array  # (B,) the law's own time at the last update (time scaling)
    t_prev: jax.Array  # () the time of the last update, shared by the batch (-1: none yet)
    scale: jax.Array  # (B,) the last update's time-scaling factor
    heading: jax.Array  # (B,) the heading the law saw at the last update
    estimate: jax.Array  # (3, B) the estimator's pose at the last update
    acting: jax.Array  # (2, B) the command acting on the robot since the last update (estimator)
    sent: jax.Array  # (in_flight, 2, B) the commands on their way, oldest first
    past: jax.Array  # (pose_delay, 3, B) the estimator's poses of the last updates, oldest first
    past_acting: jax.Array  # (pose_delay, 2, B) the commands that acted during them
    past_t: jax.Array  # (pose_delay,) their times
    wheels: jax.Array  # (2, B) the believed wheel speeds at the last update (right, left), m/s
    u: jax.Array  # (2, B) the command published at the last update


class Step(NamedTuple):
    """One update's output: a (3, B), the law's command and the published one (2, B), whether the
    controller stopped at this update (B,), and the pose the law used (3, B)."""

    a: jax.Array
    u_raw: jax.Array
    u: jax.Array
    stopped: jax.Array
    x: jax.Array


def init(ctrl: Controller, pose: jax.Array, dtype: Any = jnp.float64) -> ControllerState:
    """The state before the first update, for a batch of poses (3, B)."""
    batch = pose.shape[1:]
    zeros = lambda *shape: jnp.zeros(shape + batch, dtype)  # noqa: E731
    n, m = ctrl.in_flight, ctrl.pose_delay
    return ControllerState(
        a=zeros(3),
        amplitudes=zeros(2),
        period=jnp.full(batch, -1.0, jnp.float64),
        done=jnp.zeros(batch, bool),
        final=jnp.zeros(batch, bool),
        rest_t=jnp.full(batch, -1.0, jnp.float64),
        rest_sum=zeros(3),
        rest_n=jnp.zeros(batch, jnp.float64),
        tau=jnp.zeros(batch, jnp.float64),
        t_prev=jnp.array(-1.0, jnp.float64),
        scale=jnp.ones(batch, dtype),
        heading=jnp.asarray(pose[2], dtype),
        estimate=jnp.asarray(pose, dtype),
        acting=zeros(2),
        sent=zeros(n, 2),
        past=zeros(m, 3),
        past_acting=zeros(m, 2),
        past_t=jnp.zeros((m,), jnp.float64),
        wheels=zeros(2),
        u=zeros(2),
    )


def resumed(ctrl: Controller, state: ControllerState, pose: jax.Array) -> ControllerState:
    """The state after the robot was held at zero (stale poses): the estimate restarts at the pose
    (its heading on the branch of the law's last heading), nothing is on its way but zero, and the
    believed wheels stand still."""
    heading = law_heading(pose[2], state.heading, math.inf)  # its branch nearest the last heading
    estimate = jnp.concatenate([pose[:2], heading[None]]).astype(state.estimate.dtype)
    m = ctrl.pose_delay
    return state._replace(
        estimate=estimate,
        acting=jnp.zeros_like(state.acting),
        sent=jnp.zeros_like(state.sent),
        past=jnp.broadcast_to(estimate, state.past.shape),
        past_acting=jnp.zeros_like(state.past_acting),
        past_t=jnp.broadcast_to(state.t_prev, (m,)),
        wheels=jnp.zeros_like(state.wheels),
        u=jnp.zeros_like(state.u),
    )


def _estimate(ctrl: Controller, state: ControllerState, pose, t, elapsed, fresh, first):
    """(x_now, the pose the law uses): the estimate moved over the time since the last update,
    corrected by a fresh pose (of pose_delay updates back) and carried ahead through the commands on
    their way (controllers.estimator)."""
    prof, gain = ctrl.profile, ctrl.estimator_gain
    moved = predicted_pose(state.estimate, state.acting, prof, elapsed)
    if ctrl.pose_delay:
        # the pose measured the robot m updates back: correct the estimate of then and carry it
        # through the commands that acted since, each over its update's time
        fixed = corrected(state.past[0], pose, gain)
        times = jnp.concatenate([state.past_t, jnp.asarray(t, state.past_t.dtype)[None]])
        for j in range(ctrl.pose_delay):
            fixed = predicted_pose(fixed, state.past_acting[j], prof, times[j + 1] - times[j])
    else:
        fixed = corrected(moved, pose, gain)
    x_now = jnp.where(first, pose, jnp.where(fresh, fixed, moved))
    return x_now, ahead(x_now, [state.sent[j] for j in range(ctrl.in_flight)], prof, ctrl.period)


def _coefficients(ctrl, params, state, x, t):
    """(a, amplitudes, period index) of a sampling law: refreshed at the first update of a period
    (computed only when some run of the batch needs it), else held."""
    eps = 2.0 * jnp.pi / jnp.asarray(params.gains.omega, jnp.float64)
    if ctrl.sampling_restart is None:
        j = jnp.floor(t / eps + 1e-9)  # guard against rounding at t = j eps
        refresh = ~state.done & (j > state.period)
    else:  # the restart rule: state.period holds t_refresh, the time of the last refresh (-1: none)
        j = jnp.broadcast_to(jnp.asarray(t, jnp.float64), state.period.shape)
        refresh = ~state.done & ((state.period < 0) | (t - state.period >= eps + ctrl.sampling_restart))

    def fresh_a(_):
        a = jnp.where(refresh, ctrl.law.coefficients(params, x), state.a)
        return a, oscillation_amplitudes(a, params.gains)

    a, amplitudes = jax.lax.cond(jnp.any(refresh), fresh_a, lambda _: (state.a, state.amplitudes), None)
    return a, amplitudes, jnp.where(refresh, j, state.period)


def update(
    ctrl: Controller,
    params: LawParams,
    state: ControllerState,
    pose: jax.Array,
    t: jax.Array,
    fresh: jax.Array,
    phase: jax.Array | None = None,
    unwrapped: bool = False,
) -> tuple[ControllerState, Step]:
    """One controller update (the module docstring). pose (3, B) in the controller's dtype, t (s)
    shared by the batch, fresh () or (B,). ``phase``: (cos, sin) of omega t (2, B) when the caller
    carries it (the simulator rotates it, with no trigonometric function); else computed from t.
    ``unwrapped``: the pose's heading runs on continuously already (the simulator's true state), so
    that with an infinite heading margin the heading rule is the identity and is skipped."""
    prof, stop, sep, h = ctrl.profile, ctrl.stop_rule, ctrl.profile.separation, ctrl.period
    first = state.t_prev < 0
    elapsed = jnp.maximum(t - state.t_prev, 0.0)
    believed = believed_motion(state.wheels, sep)
    x_now = None
    if ctrl.estimator_gain is not None:
        x_now, x = _estimate(ctrl, state, pose, t, elapsed, fresh, first)
    else:
        x = pose
    if unwrapped and not math.isfinite(ctrl.heading_margin):
        heading = x[2]
    else:
        heading = jnp.where(first, x[2], law_heading(x[2], state.heading, ctrl.heading_margin))
        x = x.at[2].set(heading)
    scaled = ctrl.saturation is Saturation.TIME_SCALE
    tau = jnp.where(first, t, state.tau + elapsed / state.scale) if scaled else t
    rest = _look_again(ctrl, state, x, t, fresh) if stop.settle > 0 else None
    if rest is not None:  # driving again: this update's law command, no stop before a fresh pose
        state = state._replace(done=state.done & ~rest.again)
    a, amplitudes, period, u_law = _law_command(ctrl, params, state, x, t, tau, phase)
    lag = prof.wheel_time_constant  # the wheels of the controller's profile run on by lag (v, omega)
    hit, approach = stop_and_approach(x, u_law, believed, fresh, stop, ctrl.tol_position, ctrl.tol_heading, sep, lag)
    if rest is not None:
        hit = hit & ~rest.again
    done = state.done | hit
    u_raw = jnp.where(done, 0.0, u_law)
    # the law's time runs 1 / s as fast while its command exceeds the limits by s: the robot follows
    # the unsaturated law's path, slower, instead of a clipped one
    scale = jnp.maximum(time_scale(u_raw, prof), approach) if scaled else approach
    u = published(u_raw / scale, prof)
    if not stop.immediate:  # stopped: the braking ramp down from the believed motion
        u = jnp.where(done, _braking(ctrl, state, believed, t), u)
    new = state._replace(
        a=a,
        amplitudes=amplitudes,
        period=period,
        done=done,
        tau=tau if scaled else state.tau,
        t_prev=jnp.asarray(t, state.t_prev.dtype),
        scale=scale.astype(state.scale.dtype) if scaled else state.scale,
        heading=heading.astype(state.heading.dtype),
        wheels=believed_wheels(state.wheels, u, stop, prof, h),
        u=u,
        final=done,
    )
    if rest is not None:
        new = _rested(ctrl, new, state, rest, t)
    if ctrl.estimator_gain is not None:
        new = _remember(ctrl, new, state, x_now, u, t, first)
    return new, Step(a, u_raw, u, hit & ~state.done, x)  # state.done: before this update, less a drive again


class _Rest(NamedTuple):
    """The look again at rest of one update: the poses' sum and count so far, whether the law
    drives again, and whether the controller stays stopped for good (each (B,), the sum (3, B))."""

    total: jax.Array
    count: jax.Array
    again: jax.Array
    good: jax.Array


def _look_again(ctrl: Controller, state: ControllerState, x, t, fresh) -> _Rest:
    """The stop rule's look again at rest (docs/math.md section 2, "Stopping"): from ``settle`` s
    after the braking ramp ended, each fresh pose x is summed; at the first fresh pose ``2 settle``
    s after it, their mean decides: outside the tolerance the law drives again, inside it the
    controller stays stopped for good."""
    settle = ctrl.stop.settle
    waiting = state.done & ~state.final & (state.rest_t >= 0)
    take = waiting & fresh & (t >= state.rest_t + settle)
    total = state.rest_sum + jnp.where(take, x, 0.0)
    count = state.rest_n + take
    decide = take & (t >= state.rest_t + 2.0 * settle)
    inside = reached(total / jnp.maximum(count, 1.0), ctrl.tol_position, ctrl.tol_heading)
    return _Rest(total, count, decide & ~inside, decide & inside)


def _rested(ctrl: Controller, new: ControllerState, state: ControllerState, rest: _Rest, t) -> ControllerState:
    """The state's look again at rest after an update: the time the braking ramp ended (once the
    command and the believed wheels are zero; the command alone where the controller's profile has
    a wheel lag, whose believed speeds only decay toward zero: the settle time covers them), the
    poses summed since, and stopped for good once their mean was inside the tolerance; all of it
    cleared when the law drives again."""
    still = new.done & jnp.all(new.u == 0, axis=0)
    if ctrl.profile.wheel_time_constant == 0:  # rate limits bring the believed speeds to zero exactly
        still = still & jnp.all(new.wheels == 0, axis=0)
    began = jnp.where(state.rest_t >= 0, state.rest_t, jnp.where(still, jnp.asarray(t, state.rest_t.dtype), -1.0))
    resting = new.done & ~rest.again
    return new._replace(
        final=state.final | rest.good,
        rest_t=jnp.where(resting, began, -1.0),
        rest_sum=jnp.where(resting, rest.total, 0.0).astype(state.rest_sum.dtype),
        rest_n=jnp.where(resting, rest.count, 0.0),
    )


def _law_command(ctrl: Controller, params: LawParams, state: ControllerState, x, t, tau, phase):
    """The law's coefficients a(x) (held over the period in sampling mode, with their amplitudes
    and the period they belong to) and its command at the law's time tau (docs/math.md section 2):
    (a, amplitudes, period, u_law)."""
    a, amplitudes, period = state.a, state.amplitudes, state.period
    if ctrl.sampling:
        a, amplitudes, period = _coefficients(ctrl, params, state, x, t)
        if phase is None:
            omega_t = params.gains.omega * tau
            phase = jnp.stack([jnp.cos(omega_t), jnp.sin(omega_t)])
        u_law = combine(a, amplitudes, phase)
    elif ctrl.law.oscillates:
        a = ctrl.law.coefficients(params, x)
        u_law = oscillating_input(a, tau, params.gains)
    else:
        u_law = ctrl.law.command(params, x, tau)
    return a, amplitudes, period, u_law


def _braking(ctrl: Controller, state: ControllerState, believed, t):
    """The braking ramp's command once stopped, down from the believed motion (docs/math.md
    section 2, "Stopping")."""
    prof, stop, sep, h = ctrl.profile, ctrl.stop_rule, ctrl.profile.separation, ctrl.period
    ramp = believed
    if has_dynamics(prof):  # lagging wheels trail the ramp: it runs on from its own last command
        ramp = jnp.where(state.done, state.u, believed)
    brake = braking_command(ramp, stop, sep, h)
    motor = prof.motor_period
    if motor > h:
        # the motors take one goal per motor period: the ramp steps once per period of the
        # controller's clock, by a period's worth, and holds in between, so that each step is a
        # goal the motors get (their phase unknown, each is seen for one tick)
        slot = jnp.floor(t / motor + 1e-9) > jnp.floor(state.t_prev / motor + 1e-9)
        brake = jnp.where(slot | ~state.done, braking_command(ramp, stop, sep, motor), state.u)
    if prof.servo_limit is not None:  # the ramp too is a command the servo must accept
        brake = published(brake, prof)
    return brake


def _remember(ctrl, new, state, x_now, u, t, first):
    """The estimator's bookkeeping after an update: the command that acts on the robot now (the
    one published in_flight updates ago), the commands on their way, and the past poses."""
    n, m = ctrl.in_flight, ctrl.pose_delay
    acting = state.sent[0] if n else u
    sent = jnp.concatenate([state.sent[1:], u[None]]) if n else state.sent
    past, past_acting, past_t = state.past, state.past_acting, state.past_t
    if m:
        t_b = jnp.asarray(t, past_t.dtype)
        # before the first update there is no past: m entries of this pose, no command
        past = jnp.where(first, jnp.broadcast_to(x_now, past.shape), past)
        past_acting = jnp.where(first, 0.0, past_acting)
        past_t = jnp.where(first, jnp.broadcast_to(t_b, past_t.shape), past_t)
        past = jnp.concatenate([past[1:], x_now[None]])
        past_acting = jnp.concatenate([past_acting[1:], acting[None]])
        past_t = jnp.concatenate([past_t[1:], t_b[None]])
    return new._replace(
        estimate=x_now.astype(new.estimate.dtype),
        acting=acting,
        sent=sent,
        past=past,
        past_acting=past_acting,
        past_t=past_t,
    )

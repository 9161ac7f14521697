"""The control law as the robot runs it: one jitted update of the gradient-flow-approximation
controller (docs/math.md section 2), built from the functions the simulator uses
(``controllers.laws.bracket_coefficients``, ``oscillating_input``, ``controllers.robot.published``).

One update at trial time t (s) with the pose x (3,) in goal coordinates:

    j      = floor(t / eps)                                  eps = 2 pi / omega
    x      = the estimator's pose (``controllers.estimator``) when estimator_gain is set: the estimate
             corrected by a fresh pose and carried ahead through the commands on their way
    x_3    = law_heading(x_3, the heading of the last update, heading_margin)   (the pose's own
             heading at the first update: on through +-pi, a whole turn back beyond pi + margin)
    a      = -gamma F^-1(x) grad V(x)    sampling: only when j changed (held on [j eps, (j+1) eps))
                                          continuous: at every update
    w      = the believed wheel speeds: those of the last update moved toward the last command's
             by at most a (t - t_prev) (``controllers.stopping.believed_wheels``)
    stop   = ``controllers.stopping.stop_due(x, motion of w, fresh, ...)``   (then it brakes, for good)
    u_raw  = a_1 + k1 sqrt(omega |a_12|) sign(a_12) cos(omega t), a_2 + k2 sqrt(omega |a_12|) sin(omega t)
    u      = published(u_raw / s, robot)    s: the approach limit's (and time scaling's) factor; the
             box, then each wheel clipped as the firmware does; once stopped, the braking ramp
             from the motion of w (``controllers.stopping.braking_command``)

These are the simulator's rules (``controllers.simulator``): the same stop rule before the
command, the same refresh at the first update of each sampling period, counted from the trial start.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from controllers.estimator import ahead, check_gain, corrected, latency_updates, predicted_pose
from controllers.laws import (
    GradientGains,
    bracket_coefficients,
    law_heading,
    nearest_turn,
    oscillating_input,
)
from controllers.profiles import RobotProfile
from controllers.robot import applied, published, time_scale
from controllers.stopping import believed_motion, believed_wheels, braking_command, stop_and_approach
from lyapopt import require_x64
from lyapopt.oscillation import SATURATIONS
from lyapopt.stoprule import StopRule, check_stop_rule

MODES = ("sampling", "continuous")


class Law(NamedTuple):
    """Everything the update needs: V(params, x) and its parameters, gains, mode, the robot profile
    whose saturation the published command gets (docs/robot-profile.md), tolerances."""

    V: Callable[[Any, jax.Array], jax.Array]
    v_params: dict[str, np.ndarray]
    gains: GradientGains
    mode: str
    robot: RobotProfile
    tol_position: float  # m
    tol_heading: float  # rad
    saturation: str = "clip"  # or time_scale: the law's time slows while its command is too large
    heading_margin: float = math.inf  # rad (controllers.laws.law_heading; inf: the heading unwound)
    estimator_gain: float | None = None  # controllers.estimator; None: the law sees the pose received
    period: float | None = None  # s, the controller period the estimator and the braking ramp step over
    # (None: the estimator needs none; the ramp steps over the time since the last update)
    stop: StopRule = StopRule()  # controllers.stopping: when the law stops and how it brakes

    @property
    def in_flight(self) -> int:
        """Commands on their way to the robot at an update: the profile's command latency in
        whole controller periods (0 without the estimator)."""
        if self.estimator_gain is None:
            return 0
        return latency_updates(self.robot.command_latency, self.period)

    @property
    def pose_delay(self) -> int:
        """Updates a pose lags the robot by: the profile's pose latency in whole controller periods
        (0 without the estimator); the estimate of that many updates back is what a pose corrects."""
        if self.estimator_gain is None:
            return 0
        return latency_updates(self.robot.pose.latency, self.period)


class LawState(NamedTuple):
    """Held bracket coefficients a (3,), the index j of the sampling period they belong to
    (-1 before the first update), whether the goal tolerance has been reached, and for time
    scaling the law's own time tau at the last update, that update's time and its factor s, and
    the heading the law saw at the last update (``law_heading``)."""

    a: tuple[float, float, float] = (0.0, 0.0, 0.0)
    period: int = -1
    done: bool = False
    tau: float = 0.0
    t_prev: float = -1.0  # < 0: no update yet
    scale: float = 1.0
    heading: float = 0.0  # used from the second update on (t_prev >= 0)
    estimate: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the estimator's pose at the last update
    acting: tuple[float, float] = (0.0, 0.0)  # the command acting on the robot since the last update
    sent: tuple[float, ...] = ()  # the last Law.in_flight published commands, oldest first (u1, u2, ...)
    # the last Law.pose_delay updates, oldest first: (estimate (3), acting command (2), time) each
    history: tuple[float, ...] = ()
    wheels: tuple[float, float] = (0.0, 0.0)  # the stop rule's believed wheel speeds at the last update
    u: tuple[float, float] = (0.0, 0.0)  # the command published at the last update


class Update(NamedTuple):
    """One controller update: a (3,), the raw and the saturated (published) command (2,) (m/s,
    rad/s), V(x), whether the tolerance was reached at this update (the first time), and the
    motion the robot profile predicts for the published command (its firmware path)."""

    a: tuple[float, float, float]
    u_raw: tuple[float, float]
    u: tuple[float, float]
    V: float
    reached: bool
    u_applied: tuple[float, float]
    x_law: tuple[float, float, float]  # the pose the law used (the estimator's, heading as the law saw it)


def resumed(state: LawState, x) -> LawState:
    """The state after the robot was held at zero (stale poses): the estimate restarts at the pose
    x (its heading on the branch of the law's last heading) and no command is on its way but zero."""
    heading = state.heading + float(nearest_turn(x[2] - state.heading))  # law_heading's first step
    estimate = (float(x[0]), float(x[1]), heading)
    return state._replace(
        estimate=estimate,
        acting=(0.0, 0.0),
        sent=(0.0,) * len(state.sent),
        history=(*estimate, 0.0, 0.0, state.t_prev) * (len(state.history) // 6),
        wheels=(0.0, 0.0),  # the robot was held at zero: the stop rule's wheels stand still
        u=(0.0, 0.0),
    )


def _core(law: Law) -> Callable:
    """The jitted update on one packed float64 vector (one transfer each way, which is most of the
    cost of a call): in [x (3), t, a_held (3), period_held, done_before, tau_prev, t_prev,
    scale_prev, heading_prev, fresh, estimate (3), acting (2), sent (2 n), history (6 m), wheels_prev (2),
    u_prev (2)], out [a (3), u_raw (2), u (2), V, period, done, reached, u_applied (2), tau, scale,
    heading, estimate (3), acting (2), sent (2 n), x_law (3), history (6 m), wheels (2)].

    The estimate of the last update moves by the command that acted since, over the time that has
    passed (t - t_prev: the controller period when the timer keeps time, so that it equals the
    simulator's step); the commands on their way move it one controller period each. With a pose
    latency of m updates a fresh pose corrects the estimate of m updates back, which the commands
    that acted since then carry to now, each over its own update's time.

    Time scaling (the simulator's ``saturation="time_scale"``): the law runs on its own time tau,
    tau_k = tau_(k-1) + (t_k - t_(k-1)) / s_(k-1), and publishes u_raw / s_k with s_k =
    ``controllers.robot.time_scale(u_raw)``."""
    eps = 2.0 * math.pi / float(law.gains.omega)
    sampling = law.mode == "sampling"
    scaled = law.saturation == "time_scale"
    n, m = law.in_flight, law.pose_delay
    stop, separation = law.stop, law.robot.separation

    def core(v_params, packed):
        x, t, a_held, period_held = packed[0:3], packed[3], packed[4:7], packed[7]
        done_before = packed[8] > 0.5
        tau_prev, t_prev, scale_prev = packed[9], packed[10], packed[11]
        fresh, estimate, acting = packed[13] > 0.5, packed[14:17], packed[17:19]
        sent = packed[19 : 19 + 2 * n].reshape(n, 2)
        history = packed[19 + 2 * n : 19 + 2 * n + 6 * m].reshape(m, 6)
        tail_in = 19 + 2 * n + 6 * m
        wheels_prev, u_prev = packed[tail_in : tail_in + 2], packed[tail_in + 2 : tail_in + 4]
        # the believed wheels now: the last update's, moved by the command published since
        elapsed = jnp.maximum(t - t_prev, 0.0)
        wheels = jnp.where(t_prev < 0, 0.0, believed_wheels(wheels_prev, u_prev, stop, separation, elapsed))
        believed = believed_motion(wheels, separation)
        if law.estimator_gain is not None:
            moved = predicted_pose(estimate, acting, law.robot, t - t_prev)
            if m:
                # the pose measured the robot m updates back: correct the estimate of then and
                # carry it through the commands that acted since, each over its update's time
                fixed = corrected(history[0, :3], x, law.estimator_gain)
                times = jnp.concatenate([history[:, 5], t[None]])
                for j in range(m):
                    fixed = predicted_pose(fixed, history[j, 3:5], law.robot, times[j + 1] - times[j])
            else:
                fixed = corrected(moved, x, law.estimator_gain)
            x_now = jnp.where(t_prev < 0, x, jnp.where(fresh, fixed, moved))
            x = ahead(x_now, list(sent), law.robot, law.period)
        heading = jnp.where(t_prev < 0, x[2], law_heading(x[2], packed[12], law.heading_margin))
        x = x.at[2].set(heading)
        tau = jnp.where(t_prev < 0, t, tau_prev + (t - t_prev) / scale_prev) if scaled else t
        period = jnp.floor(t / eps + 1e-9)  # the simulator's guard against rounding at t = j eps
        grad_v = jax.grad(law.V, argnums=1)(v_params, x)
        refresh = ~done_before & ((period > period_held) if sampling else True)
        a = jnp.where(refresh, bracket_coefficients(grad_v, x, law.gains.gamma), a_held)
        u_law = oscillating_input(a, tau, law.gains)
        tol = (law.tol_position, law.tol_heading)
        hit, approach = stop_and_approach(x, u_law, believed, fresh, stop, *tol, separation)
        done = done_before | hit
        u_raw = jnp.where(done, 0.0, u_law)
        scale = jnp.maximum(time_scale(u_raw, law.robot), approach) if scaled else approach
        u = published(u_raw / scale, law.robot)
        if not stop.immediate:  # stopped: the braking ramp down from the believed motion
            # one step of the ramp over the controller period (else over the time since the last update)
            ramp_step = law.period if law.period else elapsed
            u = jnp.where(done, braking_command(believed, stop, separation, ramp_step), u)
        flags = jnp.stack([period, done, hit & ~done_before]).astype(x.dtype)
        tail = jnp.stack([tau, scale, heading]).astype(x.dtype)
        if law.estimator_gain is not None:
            # the command that acts on the robot during this period: published n updates ago
            estimate, acting = x_now, sent[0] if n else u
            sent = jnp.concatenate([sent[1:], u[None]]) if n else sent
            if m:
                # before the first update there is no past: m entries of this pose, no command
                filler = jnp.tile(jnp.concatenate([x_now, jnp.zeros(2), t[None]]), (m, 1))
                history = jnp.where(t_prev < 0, filler, history)
                history = jnp.concatenate([history[1:], jnp.concatenate([x_now, acting, t[None]])[None]])
        out = [a, u_raw, u, law.V(v_params, x)[None], flags, applied(u, law.robot), tail]
        return jnp.concatenate([*out, estimate, acting, sent.ravel(), x, history.ravel(), wheels])

    return jax.jit(core)


def make_update(law: Law) -> Callable[[LawState, np.ndarray, float], tuple[LawState, Update]]:
    """``update(state, x, t) -> (state, Update)``; compiled once, here, so that the first control
    tick is as fast as the others. Raises FloatingPointError rather than return a NaN command."""
    if law.mode not in MODES:
        raise ValueError(f"mode must be sampling or continuous, got {law.mode!r}")
    if law.saturation not in SATURATIONS or (law.saturation == "time_scale" and law.mode != "continuous"):
        raise ValueError(f"saturation must be clip, or time_scale in continuous mode, got {law.saturation!r}")
    check_gain(law.estimator_gain)
    if law.estimator_gain is not None:
        if law.mode != "continuous":
            raise ValueError("estimator_gain needs mode continuous")
        if not (law.period is not None and law.period > 0):
            raise ValueError(f"the estimator needs the controller period > 0 s, got {law.period}")
    check_stop_rule(law.stop, law.tol_position, law.tol_heading, "stop", ValueError)
    require_x64("the robot node's control law")
    core = _core(law)
    params = jax.device_put({k: jnp.asarray(v, jnp.float64) for k, v in law.v_params.items()})

    n, m = law.in_flight, law.pose_delay

    def update(state: LawState, x, t: float, fresh: bool = True) -> tuple[LawState, Update]:
        """fresh: the pose x arrived since the last update (the estimator's correction)."""
        sent = state.sent if len(state.sent) == 2 * n else (0.0,) * (2 * n)
        history = state.history if len(state.history) == 6 * m else (0.0,) * (6 * m)
        packed = np.array(
            (*x, t, *state.a, state.period, state.done, state.tau, state.t_prev, state.scale, state.heading,
             fresh, *state.estimate, *state.acting, *sent, *history, *state.wheels, *state.u),
            dtype=np.float64,
        )  # fmt: skip
        out = np.asarray(core(params, packed))
        if not np.isfinite(out).all():
            raise FloatingPointError(f"control law gave a non-finite value at x = {list(x)}, t = {t}: {out}")
        v = out.tolist()
        a, u_raw, u = (v[0], v[1], v[2]), (v[3], v[4]), (v[5], v[6])
        new = LawState(
            a, int(v[8]), v[9] > 0.5, v[13], float(t), v[14], v[15], (v[16], v[17], v[18]), (v[19], v[20]),
            tuple(v[21 : 21 + 2 * n]), tuple(v[24 + 2 * n : 24 + 2 * n + 6 * m]),
            (v[24 + 2 * n + 6 * m], v[25 + 2 * n + 6 * m]), u,
        )  # fmt: skip
        return new, Update(a, u_raw, u, v[7], v[10] > 0.5, (v[11], v[12]), tuple(v[21 + 2 * n : 24 + 2 * n]))

    update(LawState(), (0.0, 0.0, 0.0), 0.0)  # compile now
    return update

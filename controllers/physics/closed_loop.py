"""The closed loop on the MuJoCo Burger (docs/physics-plant.md): B runs of the controller's own
update (``controllers.controller.update``, jitted once for the batch, batch last), between two
updates each run's ``MjData`` stepped through the controller period with the motor loop and the
servos (:mod:`controllers.physics.burger`); the metrics of ``controllers.metrics.Metrics``' names;
a V file's controller on it (``vfile_law``: benchmarks/physics_plant.py, ``lyapopt simulate``)."""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from lyapopt import require_x64
from lyapopt.errors import InputError
from lyapopt.validate import number_in

from ..controller import Controller, LawParams, init, update
from ..laws import reached, wrap
from ..metrics import (
    INSIDE,
    MOVED,
    NEWLY_STOPPED,
    RUNNING,
    SATURATED,
    Tally,
    final_metrics,
    initial_tally,
    reduce_block,
)
from ..profiles import BURGER, RobotProfile
from ..robot import wheel_commands
from ..servo import XL430_12V, Servo, Wheels
from ..settings import block_for, controller_of, controller_settings
from ..spec import file_spec
from .burger import (
    _check_finite,
    _drive,
    _motion,
    _wheel_speeds,
    burger_model,
    placed,
    steps_per_period,
    yaw_of,
)

REST_SPEED = (1e-6, 1e-5)  # m/s, rad/s: below both, with every run stopped, the loop ends early
MOVING_SPEED = (1e-4, 1e-3)  # m/s, rad/s: a period with more counts as motion (t_rest)


def _checked_params(params: Any, batch: int) -> LawParams:
    """LawParams whose every leaf has the leading axis B (as the simulator's); InputError naming
    the leaf otherwise."""
    if not isinstance(params, LawParams):
        raise InputError(f"params must be a controllers.controller.LawParams, got {type(params).__name__}")
    leaves = jax.tree_util.tree_flatten_with_path(params)[0]
    for path, leaf in leaves:
        shape = np.shape(leaf)
        if not shape or shape[0] != batch:
            name = "params" + jax.tree_util.keystr(path)
            raise InputError(f"{name} must have the leading batch axis of x0 ({batch}), got shape {shape}")
    return jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), params)


def batched(params: LawParams, batch: int) -> LawParams:
    """One run's LawParams (scalars, V's parameter arrays) repeated over a batch of B."""
    return jax.tree.map(lambda a: np.repeat(np.asarray(a, np.float64)[None], batch, axis=0), params)


def _checked_inputs(controller, x0, horizon, firmware, timestep, command_delay, pose_noise, heading_noise):
    if not isinstance(controller, Controller):
        raise InputError(f"controller must be a controllers.controller.Controller, got {type(controller).__name__}")
    if not isinstance(firmware, RobotProfile):
        raise InputError(f"firmware must be a RobotProfile, got {type(firmware).__name__}")
    x0 = np.asarray(x0, np.float64)
    if x0.ndim != 2 or x0.shape[1] != 3 or x0.shape[0] < 1:
        raise InputError(f"x0 must have shape (B, 3) with B >= 1 (m, m, rad), got {x0.shape}")
    if not np.all(np.isfinite(x0)):
        raise InputError("x0 must be finite")
    number_in(horizon, "horizon", 0.0, 1e5, open_lo=True, unit="s")
    if not (isinstance(command_delay, int) and not isinstance(command_delay, bool) and 0 <= command_delay <= 1000):
        raise InputError(f"command_delay must be an integer in [0, 1000] controller periods, got {command_delay!r}")
    number_in(pose_noise, "pose_noise", 0.0, 1.0, unit="m")
    number_in(heading_noise, "heading_noise", 0.0, math.pi, unit="rad")
    return x0, steps_per_period(controller.period, timestep)


def _controller_step(ctrl: Controller, firmware: RobotProfile):
    """The jitted update of the batch: (params, state, observed pose, true pose, t) -> (state,
    rows): rows (10, B) = u_raw (2), u published (2), the firmware's wheel speeds (2, m/s),
    stopped, done, the true pose within the tolerance at the update's start, and whether the
    saturation changed the command."""

    def step(params, state, observed, true, t):
        state, out = update(ctrl, params, state, observed, t, jnp.asarray(True), unwrapped=True)
        wheels = wheel_commands(out.u, firmware)
        inside = reached(true, ctrl.tol_position, ctrl.tol_heading)
        clipped = (out.u[0] != out.u_raw[0]) | (out.u[1] != out.u_raw[1])
        flags = jnp.stack([out.stopped, state.done, inside, clipped, state.final]).astype(jnp.float64)
        return state, jnp.concatenate([out.u_raw, out.u, wheels, flags])

    return jax.jit(step)


def _tallied(m: Tally, k: int, h: float, rows: np.ndarray, motion: np.ndarray, done_before) -> Tally:
    """The tally after update k, at k h (rows of ``_controller_step``) and the period's measured
    base motion (v, omega) (2, B): the simulator's reducer (``controllers.metrics``) over a block
    of one update, a period counting as motion above MOVING_SPEED."""
    stopped, inside, clipped = rows[6] > 0.5, rows[8] > 0.5, rows[9] > 0.5
    running = ~(rows[7] > 0.5)
    moving = (np.abs(motion[0]) > MOVING_SPEED[0]) | (np.abs(motion[1]) > MOVING_SPEED[1])
    flags = (
        SATURATED * (clipped & running)
        + RUNNING * running
        + NEWLY_STOPPED * (stopped & ~done_before)
        + INSIDE * inside
        + MOVED * moving
    )
    return reduce_block(m, k, h, motion[None], flags[None], xp=np)


def _final(m: Tally, pose: np.ndarray, done: np.ndarray, inside_now: np.ndarray, h: float) -> dict:
    """The metrics of the runs (docs/physics-plant.md, "Metrics"): the simulator's
    (``controllers.metrics.final_metrics``; t_conv where the run ends within the tolerance) and
    ``stopped``."""
    return final_metrics(m, pose, done, inside_now, h, xp=np)._asdict() | {"stopped": done.copy()}


def _poses(datas, headings: np.ndarray) -> np.ndarray:
    """The true poses (3, B): the axle centre's (x, y) and the yaw unwrapped from ``headings``."""
    q = np.array([d.qpos[0:7] for d in datas]).T
    yaw = yaw_of(q[3:7])
    return np.stack([q[0], q[1], headings + wrap(yaw - headings, np)])



def _at_rest(datas) -> bool:
    return all(
        np.max(np.abs(d.qvel[0:3])) < REST_SPEED[0] and np.max(np.abs(d.qvel[3:6])) < REST_SPEED[1] for d in datas
    )


def _advance(model, datas, wheels: Wheels, n_sub: int, t: float, timestep: float, pose: np.ndarray, h: float):
    """One controller period [t, t + h) of every run: n_sub physics steps, each with the motor loop
    (``wheels.send``) and the servos; (the poses after, the base's (v, omega) over the period)."""
    for j in range(n_sub):
        wheels.send(t + j * timestep, timestep)
        _drive(datas, wheels, model, timestep)
    after = _poses(datas, pose[2])
    return after, _motion(pose, after, h)


def motor_phases(firmware: RobotProfile, batch: int, seed: int) -> np.ndarray:
    """The motor loop's phase of each run (B,): the profile's ``motor_phase``, or where it is None
    one drawn uniformly in [0, motor_period) from a generator of ``seed`` (not the pose noise's)."""
    if firmware.motor_phase is not None or firmware.motor_period == 0:
        return np.full(batch, firmware.motor_phase or 0.0)
    return firmware.motor_period * np.random.default_rng([seed, 0x50]).random(batch)


def _settled(datas, t: float, done: np.ndarray, quiet: bool, settle_early: bool) -> bool:
    """At a block's end: the state checked finite, and whether the loop may end (every run
    stopped for good, nothing commanded, on its way or held by a servo: ``quiet``; every base at rest)."""
    _check_finite(datas, t)
    return settle_early and done.all() and quiet and _at_rest(datas)


class _Runs:
    """The B runs of ``simulate_physics`` between its updates: their MjData, the board and servos,
    the controller's state, the commands on their way, the true poses, the tally and the log."""

    def __init__(self, controller, params, x0, firmware, seed, servo, timestep, n_sub, command_delay, noise):
        batch = x0.shape[0]
        self.controller, self.params, self.h = controller, params, controller.period
        self.timestep, self.n_sub = timestep, n_sub
        self.model, rest = burger_model(servo, timestep)
        self.datas = [placed(self.model, rest, x0[i]) for i in range(batch)]
        self.wheels = Wheels(servo, firmware, motor_phases(firmware, batch, seed), rest[1])
        self.step = _controller_step(controller, firmware)
        self.state = init(controller, jnp.asarray(x0.T))
        self.rng = np.random.default_rng(seed)
        self.noisy = noise[0] or noise[1]
        self.noise_scale = np.array([noise[0], noise[0], noise[1]])[:, None]
        self.in_flight = [np.zeros((2, batch))] * command_delay  # the board's goals of commands on their way
        self.pose = x0.T.copy()
        self.tally, self.done = initial_tally(batch, np.float64, np.float64, xp=np), np.zeros(batch, bool)
        self.final = self.done
        self.samples: list[tuple] = []

    def update(self, k: int, sample: bool) -> bool:
        """The update at t = k h and the period after it (logged if ``sample``); whether nothing is
        commanded, on its way or held by a servo (quiet)."""
        t, h, pose, batch = k * self.h, self.h, self.pose, self.pose.shape[1]
        observed = pose + self.noise_scale * self.rng.standard_normal((3, batch)) if self.noisy else pose
        self.state, out = self.step(self.params, self.state, jnp.asarray(observed), jnp.asarray(pose), t)
        rows = np.asarray(out)
        if not np.all(np.isfinite(rows[:6])):
            raise FloatingPointError(f"MuJoCo plant: the controller's command became non-finite at t = {t:.4f} s")
        self.in_flight.append(rows[4:6])
        self.wheels.receive(self.in_flight.pop(0))
        after, motion = _advance(self.model, self.datas, self.wheels, self.n_sub, t, self.timestep, pose, h)
        if sample:
            self.samples.append((t, pose.copy(), rows[0:2], rows[2:4], motion, _wheel_speeds(self.datas)))
        self.tally = _tallied(self.tally, k, h, rows, motion, self.done)
        self.done, self.final, self.pose = rows[7] > 0.5, rows[10] > 0.5, after
        return not (np.any(rows[2:4]) or np.any(self.wheels.goals) or any(np.any(c) for c in self.in_flight))

    def run(self, horizon: float, log: bool, settle_early: bool):
        """The updates up to the horizon (or until ``_settled`` at a block's end): (metrics,
        trajectories or None)."""
        h = self.h
        steps, block = int(math.ceil(round(horizon / h, 6))), block_for(h)
        k = 0
        for k in range(steps):
            quiet = self.update(k, log and k % block == 0)
            if (k + 1) % block == 0 and _settled(self.datas, (k + 1) * h, self.final, quiet, settle_early):
                break
        _check_finite(self.datas, (k + 1) * h)
        ctrl = self.controller
        inside_now = np.asarray(reached(jnp.asarray(self.pose), ctrl.tol_position, ctrl.tol_heading))
        metrics = _final(self.tally, self.pose, self.done, inside_now, h)
        return metrics, (_trajectories(self.samples) if log else None)


def simulate_physics(
    controller: Controller,
    params: LawParams,
    x0: np.ndarray,
    horizon: float,
    firmware: RobotProfile = BURGER,
    seed: int = 0,
    log: bool = False,
    *,
    servo: Servo = XL430_12V,
    timestep: float = 5e-4,
    command_delay: int = 0,
    pose_noise: float = 0.0,
    heading_noise: float = 0.0,
    settle_early: bool = True,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray] | None]:
    """B closed loops of ``controller`` on the MuJoCo Burger (docs/physics-plant.md).

    Args:
        controller: the controller (``controllers.settings.controller_of``); its period is the
            update interval, its tolerances those of t_conv.
        params: its LawParams, every leaf with the leading axis B (``batched`` repeats one run's).
        x0: start poses (B, 3) in goal coordinates (goal at the origin, heading 0), m, m, rad.
        horizon: s.
        firmware: the profile whose ``wheel_commands`` (truncation, body constraint, per-wheel
            clamp, quantum, dead zone) turn the published command into the board's goals, which
            its motor loop sends every ``motor_period`` (phase: ``motor_phases``) and each servo
            refuses beyond ``servo_limit`` (it keeps its previous goal).
        seed: of the pose noise and of a drawn motor phase.
        log: also return one sample per 10 ms block (``block_for``).
        servo: the XL430 at a supply voltage (XL430_12V, XL430_11V1).
        timestep: physics step, s; must divide the controller period.
        command_delay: whole controller periods between publishing and the firmware.
        pose_noise, heading_noise: standard deviations of Gaussian noise on the pose the
            controller receives (m on x and y, rad on the heading).
        settle_early: end once every run has stopped, nothing is on its way and every base is at
            rest (REST_SPEED); the metrics are then those at that time.

    Returns:
        (metrics, trajectories): metrics of ``controllers.metrics.Metrics``' names plus
        ``stopped``, arrays (B,); t_conv is the first update time from which the true pose is
        within the tolerance up to the end (inf if it is not inside at the end). With ``log``:
        t (B, n), x (B, n, 3) the true pose, u_raw and u (B, n, 2) the law's and the published
        command, motion (B, n, 2) the base's measured (v, omega), wheels (B, n, 2) the measured
        wheel speeds (right, left), m/s.
    """
    require_x64("controllers.physics.simulate_physics")
    x0, n_sub = _checked_inputs(controller, x0, horizon, firmware, timestep, command_delay, pose_noise, heading_noise)
    params = _checked_params(params, x0.shape[0])
    noise = (pose_noise, heading_noise)
    runs = _Runs(controller, params, x0, firmware, seed, servo, timestep, n_sub, command_delay, noise)
    return runs.run(horizon, log, settle_early)


def _trajectories(samples: list[tuple]) -> dict[str, np.ndarray]:
    """The logged samples, batch first: t (B, n), the rest (B, n, k)."""
    t = np.array([s[0] for s in samples])
    names = ("x", "u_raw", "u", "motion", "wheels")
    out = {name: np.moveaxis(np.array([s[j + 1] for s in samples]), -1, 0) for j, name in enumerate(names)}
    batch = out["x"].shape[0]
    return {"t": np.broadcast_to(t, (batch, t.size)).copy(), **out}


# --- a V file's controller on the physics plant (benchmarks/physics_plant.py, lyapopt simulate) ----


def vfile_law(vf: Any, batch: int, horizon: float, robot: RobotProfile = BURGER) -> tuple[Controller, LawParams]:
    """The controller of a V file's ``controller`` section as the node deploys it on ``robot``
    (``controller_settings`` + ``controller_of``) and its parameters repeated over ``batch`` runs."""
    spec = file_spec(vf)
    controller = controller_of(controller_settings(spec, robot, horizon), vf.family.V)
    return controller, batched(spec.law_params(vf.params), batch)

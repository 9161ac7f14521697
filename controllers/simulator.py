"""The jitted, vectorised closed-loop simulator (docs/math.md section 2, docs/robot-profile.md).

One run: the unicycle integrated exactly under zero-order hold at the controller period
``dt_ctrl``; at every update the controller sees the pose as the robot profile's pose model gives
it (at its rate, delayed, noisy), computes u and publishes it saturated as the robot node does
(:func:`controllers.robot.published`); after the command latency the profile's firmware path
(truncation, per-wheel clamp, quantisation, dead zone, wheel acceleration, scales) turns it into
the robot's motion, held until the next update. ``lax.scan`` runs blocks of ``block`` updates (the logging interval);
``vmap`` runs a batch of (candidate, initial condition, gains) triples in one call. Metrics are
accumulated in the scan, trajectories are returned only when asked for, one sample per block.
Without a trajectory the blocks stop early once every run of a chunk has stopped, no command is on
its way and the wheels stand still; the metrics are then those of the full horizon, bit for bit.

Sampling mode (pi_eps solutions, docs/math.md section 2): a(x) is evaluated at t_j = j eps and held on
[j eps, (j+1) eps) while the oscillations run on; continuous mode re-evaluates a at every update.
The stop rule (``controllers.stopping``, the node's too) decides when the controller stops and
brakes the robot to rest; the metrics say where the robot really rests and since when its true
pose is within the tolerance.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lyapopt import require_x64
from lyapopt.errors import InputError
from lyapopt.stoprule import StopRule
from lyapopt.validate import number_in

from .controller import LAWS, Controller, ControllerState, GradientLaw, Law, LawParams
from .controller import init as controller_init
from .controller import update as controller_update
from .estimator import latency_updates
from .laws import AicardiGains, AstolfiGains, GradientGains, nearest_turn, reached
from .profiles import BURGER, RobotProfile
from .robot import drive, max_turn_rate, unicycle_step_carried
from .stopping import controller_stop

CONTROLLERS = tuple(LAWS)
PRECISIONS = ("float64", "float32")
LOG_INTERVAL = 0.01  # s, the default block: one logged sample and one metrics reduction per 10 ms


def block_for(dt_ctrl: float) -> int:
    """Controller updates per block: LOG_INTERVAL of updates (at least one), the block that
    ``lyapopt simulate``, ``tune`` and ``compare`` use, so that their numbers agree."""
    return max(1, int(round(LOG_INTERVAL / dt_ctrl)))


class RoundedToPeriod(UserWarning):
    """A latency or pose rate of the robot profile that the simulator rounds to whole controller
    periods by more than 1 % of its value."""


@dataclass(frozen=True)
class Settings:
    """Static options of a simulation (one compile per distinct Settings)."""

    controller: str = "gradient"
    mode: str = "sampling"
    dt_ctrl: float = 5e-4  # s, controller period
    horizon: float = 60.0  # s
    robot: RobotProfile = BURGER
    saturation: str = "clip"  # clip: the firmware's per-wheel clip; time_scale: slow the law's time
    heading_margin: float = math.inf  # rad: the law's heading turns back by 2 pi beyond pi + this
    estimator_gain: float | None = None  # None: the law sees the pose received; else controllers.estimator
    # the profile the controller saturates and predicts with, as the node does (None: the plant ``robot``)
    controller_profile: RobotProfile | None = None
    tol_position: float = 0.005  # m
    tol_heading: float = 0.05  # rad
    stop: StopRule = StopRule()  # when the controller stops and how it brakes (controllers.stopping)
    block: int = 20  # controller updates per scan block (= logging interval)
    log: bool = False  # return one trajectory sample per block
    precision: str = "float64"  # of the control law and the step increments (the state is float64)
    chunk: int = 128  # runs simulated in lock step; 128 keeps the loop state in L1 (benchmarks/README.md)
    # without log: a chunk stops once nothing moves (same result); False: every block of the horizon
    # (a lax.scan, as reverse-mode differentiation needs; log=True runs it too)
    stop_settled: bool = True

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise InputError(f"controller must be one of {', '.join(CONTROLLERS)}, got {self.controller!r}")
        if not isinstance(self.robot, RobotProfile):
            raise InputError(f"robot must be a RobotProfile, got {type(self.robot).__name__}")
        number_in(self.dt_ctrl, "dt_ctrl", 1e-6, 1.0, unit="s")
        number_in(self.horizon, "horizon", 1e-3, 1e5, unit="s")
        if self.controller_profile is not None and not isinstance(self.controller_profile, RobotProfile):
            raise InputError(f"controller_profile must be a RobotProfile, got {type(self.controller_profile).__name__}")
        controller_of(self, None)  # the controller's own checks (mode, saturation, estimator, stop rule)
        if self.precision not in PRECISIONS:
            raise InputError(f"precision must be float64 or float32, got {self.precision!r}")
        for name, value in (
            ("pose.latency", self.robot.pose.latency),
            ("command_latency", self.robot.command_latency),
        ):
            if value > 0 and self.delay_steps(value) == 0:
                raise InputError(
                    f"robot profile: {name} = {value:g} s rounds to 0 controller periods; it must be 0 or "
                    f">= dt_ctrl / 2 = {self.dt_ctrl / 2:g} s"
                )
            simulated = self.delay_steps(value) * self.dt_ctrl
            if abs(simulated - value) > 0.01 * value:
                warnings.warn(
                    f"robot profile: {name} = {value:g} s is simulated as {self.delay_steps(value)} controller "
                    f"periods = {simulated:g} s (dt_ctrl = {self.dt_ctrl:g} s)",
                    RoundedToPeriod,
                    stacklevel=3,
                )
        rate = self.robot.pose.rate_hz
        if rate is not None and abs(1.0 / (self.pose_every * self.dt_ctrl) - rate) > 0.01 * rate:
            warnings.warn(
                f"robot profile: pose.rate_hz = {rate:g} Hz is simulated as a pose every {self.pose_every} "
                f"controller periods = {1.0 / (self.pose_every * self.dt_ctrl):g} Hz (dt_ctrl = {self.dt_ctrl:g} s)",
                RoundedToPeriod,
                stacklevel=3,
            )
        if not isinstance(self.stop_settled, bool):
            raise InputError(f"stop_settled must be True or False, got {self.stop_settled!r}")
        for name in ("block", "chunk"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise InputError(f"{name} must be an integer >= 1, got {value}")

    @property
    def steps(self) -> int:
        return self.blocks * self.block

    @property
    def blocks(self) -> int:
        return int(math.ceil(round(self.horizon / self.dt_ctrl, 6) / self.block))

    def delay_steps(self, seconds: float) -> int:
        """A latency in whole controller periods, rounded half up."""
        return latency_updates(seconds, self.dt_ctrl)

    @property
    def pose_every(self) -> int:
        """Controller updates per pose of the profile's pose model (>= 1; 1: a pose every update)."""
        rate = self.robot.pose.rate_hz
        return 1 if rate is None else max(1, int(math.floor(1.0 / (rate * self.dt_ctrl) + 0.5 + 1e-9)))


def controller_settings(controller: dict[str, Any], robot: RobotProfile, horizon: float, **overrides: Any) -> Settings:
    """The Settings a V file's ``controller`` section (docs/vfile.md) runs under on ``robot``: its
    mode, period, tolerances, saturation, heading rule and pose estimate, the estimate predicting
    with the section's own profile (as the robot node does, whatever ``robot`` is), the logging
    block of ``block_for``. ``overrides`` replace any field (a shorter period, log=True, ...)."""
    from .profiles import controller_profile

    c = controller
    continuous = c["mode"] == "continuous"
    margin = c.get("heading_margin")
    fields: dict[str, Any] = dict(
        controller="gradient",
        mode=c["mode"],
        dt_ctrl=c["period"],
        horizon=horizon,
        robot=robot,
        saturation=c.get("saturation", "clip") if continuous else "clip",
        heading_margin=math.inf if margin is None else margin,
        estimator_gain=c.get("estimator_gain") if continuous else None,
        tol_position=c["tol_position"],
        tol_heading=c["tol_heading"],
        stop=controller_stop(c),
        block=block_for(c["period"]),
    )
    if "controller_profile" not in overrides:
        fields["controller_profile"] = controller_profile(c)
    unknown = set(overrides) - set(Settings.__dataclass_fields__)
    if unknown:
        raise InputError(f"controller_settings: unknown Settings field(s) {', '.join(sorted(unknown))}")
    return Settings(**(fields | overrides))


class Metrics(NamedTuple):
    """Per run. t_conv: the time from which the true pose is within the tolerance for good, the run
    having stopped there (inf if it ends outside or never stops), s. t_stop: the controller's stop
    decision (inf if never), s. t_rest: the time the robot comes to rest after the stop (the end of
    its last motion), s. final_error: true distance to the goal at the end (at rest once stopped:
    after the commands in flight and the wheels' run-down), m; final_heading: |x3| at the end
    modulo whole turns, rad. path_length: integral of |u_1|, m. effort: integral of u_1^2 + u_2^2.
    chattering: total variation of the applied u_1 per second of motion, m/s^2. max_u1, max_u2:
    largest applied |u|. saturated_fraction: share of the updates before the stop where
    saturation changed the command."""

    t_conv: jax.Array
    t_stop: jax.Array
    t_rest: jax.Array
    final_error: jax.Array
    final_heading: jax.Array
    path_length: jax.Array
    effort: jax.Array
    chattering: jax.Array
    max_u1: jax.Array
    max_u2: jax.Array
    saturated_fraction: jax.Array


class Trajectory(NamedTuple):
    """One sample per block: time (s), true state x, the raw command and the applied one."""

    t: jax.Array
    x: jax.Array
    u_raw: jax.Array
    u: jax.Array


class _Plant(NamedTuple):
    """The plant's part of the carry (the robot and its pose source); batch last."""

    x: jax.Array  # (3, B) true state
    pose_buf: jax.Array  # (pose delay + 1, 3, B)
    hold: jax.Array  # (3, B) the last pose the controller received (pose rate)
    cmd_buf: jax.Array  # (command delay + 1, 2, B): published commands on their way
    wheels: jax.Array  # (2, B) wheel speeds (right, left), m/s (wheel acceleration)


class _Metrics(NamedTuple):
    """The metrics' part of the carry, reduced once per block."""

    t_stop: jax.Array
    t_in: jax.Array  # (B,) since when the true pose has been within the tolerance (inf: outside)
    t_rest: jax.Array  # (B,) the end of the last update in which the robot moved
    path: jax.Array
    effort: jax.Array
    tv: jax.Array
    u_prev: jax.Array  # (2, B)
    max_u: jax.Array  # (2, B)
    saturated: jax.Array  # (B,) int32
    active: jax.Array  # (B,) int32


class _State(NamedTuple):
    """The scan carry: the update index (shared by the batch), the plant, the controller, the
    metrics and one PRNG key per run (B, 2)."""

    k: jax.Array
    plant: _Plant
    ctrl: ControllerState
    metrics: _Metrics
    key: jax.Array


class _Step(NamedTuple):
    """The carry of one controller update: the state's k, plant and controller, with the true
    heading's (cos, sin) and the oscillation's (cos, sin), which restart exactly at every block."""

    k: jax.Array
    plant: _Plant
    ctrl: ControllerState
    cs: jax.Array
    phase: jax.Array


def rotate(cos_sin: jax.Array, by: jax.Array) -> jax.Array:
    """(cos(p + d), sin(p + d)) from (cos p, sin p) and (cos d, sin d)."""
    c, s = cos_sin
    return jnp.stack([c * by[0] - s * by[1], s * by[0] + c * by[1]])


def law_of(settings: Settings, V: Callable | None) -> Law:
    """The control law a Settings names (the edge where the name becomes a type)."""
    return GradientLaw(V) if settings.controller == "gradient" else LAWS[settings.controller]()


def controller_of(settings: Settings, V: Callable | None) -> Controller:
    """The controller a Settings runs: its own profile (``controller_profile``, else the plant's)
    saturates and predicts; the plant is ``settings.robot``."""
    return Controller(
        law=law_of(settings, V),
        mode=settings.mode,
        saturation=settings.saturation,
        profile=settings.controller_profile or settings.robot,
        period=settings.dt_ctrl,
        tol_position=settings.tol_position,
        tol_heading=settings.tol_heading,
        heading_margin=settings.heading_margin,
        estimator_gain=settings.estimator_gain,
        stop=settings.stop,
    )


def _observe(settings: Settings, plant: _Plant, k, noise, noise_scale) -> tuple[_Plant, jax.Array, jax.Array]:
    """The pose the controller receives at update k as the profile's pose model gives it: the true
    state pose-latency updates ago, with noise, refreshed every ``pose_every`` updates and held in
    between; and whether it is fresh."""
    n_pose = settings.delay_steps(settings.robot.pose.latency)
    if n_pose:
        plant = plant._replace(pose_buf=plant.pose_buf.at[k % (n_pose + 1)].set(plant.x))
        pose = plant.pose_buf[(k + 1) % (n_pose + 1)]
    else:
        pose = plant.x
    if noise is not None:
        pose = pose + noise_scale * noise
    fresh = (k - n_pose) % settings.pose_every == 0
    if settings.pose_every > 1:
        pose = jnp.where(fresh, pose, plant.hold)
        plant = plant._replace(hold=pose)
    return plant, pose, fresh


def _reduce_block(m: _Metrics, t0, h, u, flags) -> _Metrics:
    """The metrics after a block of updates: u (block, 2, B) applied, flags (block, B) as
    ``step`` sets them."""
    newly = (flags & 4) > 0
    first_hit = jnp.argmax(newly, axis=0)
    u1 = u[:, 0]
    n_block = flags.shape[0]
    # the last update of the block at which the true pose was outside (the robot moved), if any
    outside, moved = (flags & 8) == 0, (flags & 16) > 0
    last_out = n_block - 1 - jnp.argmax(outside[::-1], axis=0)
    last_moved = n_block - 1 - jnp.argmax(moved[::-1], axis=0)
    t_in = jnp.where(
        jnp.any(outside, axis=0),
        jnp.where(outside[-1], jnp.inf, t0 + (last_out + 1) * h),
        jnp.minimum(m.t_in, t0),
    )
    return _Metrics(
        t_stop=jnp.where(jnp.any(newly, axis=0), t0 + first_hit * h, m.t_stop),
        t_in=t_in,
        t_rest=jnp.where(jnp.any(moved, axis=0), t0 + (last_moved + 1) * h, m.t_rest),
        path=m.path + jnp.sum(jnp.abs(u1), axis=0) * h,
        effort=m.effort + jnp.sum(u[:, 0] ** 2 + u[:, 1] ** 2, axis=0) * h,
        tv=m.tv + jnp.abs(u1[0] - m.u_prev[0]) + jnp.sum(jnp.abs(jnp.diff(u1, axis=0)), axis=0),
        u_prev=u[-1],
        max_u=jnp.maximum(m.max_u, jnp.max(jnp.abs(u), axis=0)),
        saturated=m.saturated + jnp.sum((flags & 1) > 0, axis=0, dtype=jnp.int32),
        active=m.active + jnp.sum((flags & 2) > 0, axis=0, dtype=jnp.int32),
    )


def _final_metrics(settings: Settings, s: _State) -> Metrics:
    m, x, h = s.metrics, s.plant.x, settings.dt_ctrl
    done = s.ctrl.done
    active_time = jnp.maximum(m.active * h, h)
    at_rest = done & reached(x, settings.tol_position, settings.tol_heading)
    return Metrics(
        t_conv=jnp.where(at_rest, m.t_in, jnp.inf),
        t_stop=m.t_stop,
        t_rest=jnp.where(done, m.t_rest, jnp.inf),
        final_error=jnp.hypot(x[0], x[1]),
        final_heading=jnp.abs(nearest_turn(x[2])),  # modulo whole turns, as the stopping rule
        path_length=m.path,
        effort=m.effort,
        chattering=m.tv / active_time,
        max_u1=m.max_u[0],
        max_u2=m.max_u[1],
        saturated_fraction=m.saturated.astype(x.dtype) / jnp.maximum(m.active, 1).astype(x.dtype),
    )


def _initial_state(settings: Settings, ctrl: Controller, x0, key, dtype) -> _State:
    batch = x0.shape[1]
    zero = jnp.zeros((batch,), x0.dtype)
    n_pose = settings.delay_steps(settings.robot.pose.latency)
    n_cmd = settings.delay_steps(settings.robot.command_latency)
    return _State(
        k=jnp.zeros((), jnp.int32),
        plant=_Plant(
            x=x0,
            pose_buf=jnp.broadcast_to(x0, (n_pose + 1, 3, batch)),
            hold=x0,
            cmd_buf=jnp.zeros((n_cmd + 1, 2, batch), dtype),
            wheels=jnp.zeros((2, batch), dtype),
        ),
        ctrl=controller_init(ctrl, x0.astype(dtype), dtype),
        metrics=_Metrics(
            t_stop=jnp.full((batch,), jnp.inf, x0.dtype),
            t_in=jnp.full((batch,), jnp.inf, x0.dtype),
            t_rest=zero,
            path=zero,
            effort=zero,
            tv=zero,
            u_prev=jnp.zeros((2, batch), dtype),
            max_u=jnp.zeros((2, batch), x0.dtype),
            saturated=jnp.zeros((batch,), jnp.int32),
            active=jnp.zeros((batch,), jnp.int32),
        ),
        key=key,
    )


def run_batch(settings: Settings, V: Callable | None, v_params: Any, gains: Any, x0: jax.Array, key):
    """Simulate B closed loops in lock step; x0 (3, B). Returns (Metrics (B,), Trajectory or None)
    with the batch last inside; the Trajectory is returned batch first: fields (B, blocks, ...).
    Each update: the plant's pose model, ``controllers.controller.update`` (the node's step), the
    command's latency, the firmware path and the wheels (``controllers.robot.drive``), the exact
    unicycle step."""
    h = settings.dt_ctrl
    robot, pose_model = settings.robot, settings.robot.pose
    ctrl = controller_of(settings, V)
    dtype = jnp.dtype(settings.precision)  # of the controller and the increments; x stays float64
    batch = x0.shape[1]
    n_cmd = settings.delay_steps(robot.command_latency)
    accelerating = robot.wheel_acceleration is not None
    noisy = pose_model.noise > 0 or pose_model.heading_noise > 0
    noise_scale = jnp.array([pose_model.noise, pose_model.noise, pose_model.heading_noise], dtype)[:, None]
    exact_gains = gains  # float64: the sampling schedule and the oscillation phase
    params = LawParams(v_params, type(gains)(*(g.astype(dtype) for g in gains)))
    series = 0.5 * max_turn_rate(robot) * h <= 0.01
    carry_phase = ctrl.sampling  # the oscillation's (cos, sin) rotated per update, exact per block
    if carry_phase:
        step_angle = exact_gains.omega * h
        step_rotation = jnp.stack([jnp.cos(step_angle), jnp.sin(step_angle)]).astype(dtype)
    tol = (settings.tol_position, settings.tol_heading)

    def step(s: _Step, noise):
        t = s.k * h
        plant, pose, fresh = _observe(settings, s.plant, s.k, noise if noisy else None, noise_scale)
        c, out = controller_update(
            ctrl, params, s.ctrl, pose.astype(dtype), t, fresh, s.phase if carry_phase else None, unwrapped=True
        )
        u_sat = out.u
        if n_cmd:
            cmd_buf = plant.cmd_buf.at[s.k % (n_cmd + 1)].set(u_sat)
            u_arrived = cmd_buf[(s.k + 1) % (n_cmd + 1)]
        else:
            cmd_buf, u_arrived = plant.cmd_buf, u_sat
        u, wheels = drive(u_arrived, plant.wheels, robot, h)
        # materialise u once for the fused loops below, which would each recompute it (+10%, measured)
        u = jax.lax.optimization_barrier(u)
        x, cs = unicycle_step_carried(plant.x, s.cs, u, h, series)
        phase = rotate(s.phase, step_rotation) if carry_phase else s.phase
        clipped = (u_sat[0] != out.u_raw[0]) | (u_sat[1] != out.u_raw[1])
        inside = reached(plant.x, *tol)
        moved = (u[0] != 0) | (u[1] != 0)
        # per-update flags for the block's metrics: 1 saturated, 2 running, 4 newly stopped,
        # 8 the true pose within the tolerance at the update's start, 16 the robot moved
        flags = (
            (clipped & ~c.done).astype(jnp.int8)
            + 2 * (~c.done).astype(jnp.int8)
            + 4 * out.stopped.astype(jnp.int8)
            + 8 * inside.astype(jnp.int8)
            + 16 * moved.astype(jnp.int8)
        )
        plant = plant._replace(x=x, cmd_buf=cmd_buf, wheels=wheels if accelerating else plant.wheels)
        new = _Step(k=s.k + 1, plant=plant, ctrl=c, cs=cs, phase=phase)
        return new, (u, flags, out.u_raw) if settings.log else (u, flags)

    def block(s: _State, _):
        t0, x_start = s.k * h, s.plant.x
        # the carried trigonometric pairs restart from their exact values at every block
        cs = jnp.stack([jnp.cos(x_start[2]), jnp.sin(x_start[2])]).astype(dtype)
        if carry_phase:
            angle = exact_gains.omega * t0
            phase = jnp.stack([jnp.cos(angle), jnp.sin(angle)]).astype(dtype)
        else:
            phase = jnp.zeros((2, batch), dtype)
        if noisy:
            # one key per run, so a run's noise does not depend on the rest of the batch
            split = jax.vmap(jax.random.split)(s.key)
            noise = jax.vmap(lambda k: jax.random.normal(k, (settings.block, 3), dtype))(split[:, 1])
            noise = jnp.moveaxis(noise, 0, -1)
            s = s._replace(key=split[:, 0])
        else:
            noise = jnp.zeros((settings.block, 0), dtype)
        loop, out = jax.lax.scan(step, _Step(s.k, s.plant, s.ctrl, cs, phase), noise)
        s = s._replace(
            k=loop.k, plant=loop.plant, ctrl=loop.ctrl, metrics=_reduce_block(s.metrics, t0, h, out[0], out[1])
        )
        traj = Trajectory(t0, x_start, out[2][0], out[0][0]) if settings.log else None
        return s, traj

    init = _initial_state(settings, ctrl, x0, key, dtype)
    if settings.log or not settings.stop_settled:
        s, traj = jax.lax.scan(block, init, None, length=settings.blocks)
    else:
        # without a trajectory the blocks stop once nothing can change any more: every run has
        # stopped, no command is on its way and the wheels stand still (x, and so every metric, is
        # then fixed: the result equals the full horizon's bit for bit, tested)
        def moving(s: _State):
            c = s.ctrl
            still = jnp.all(s.plant.cmd_buf == 0) & jnp.all(s.plant.wheels == 0)
            believed_still = jnp.all(c.wheels == 0) & jnp.all(c.u == 0)
            settled = jnp.all(c.done) & still & believed_still
            return (s.k < settings.steps) & ~settled

        s, traj = jax.lax.while_loop(moving, lambda s: block(s, None)[0], init), None
    metrics = _final_metrics(settings, s)
    if traj is not None:
        # (blocks, ..., B) -> (B, blocks, ...)
        traj = Trajectory(
            jnp.broadcast_to(traj.t, (batch, settings.blocks)),
            *(jnp.moveaxis(a, -1, 0) for a in traj[1:]),
        )
    return metrics, traj


def _simulate(settings: Settings, V: Callable, v_params: Any, gains: Any, x0: jax.Array, key: jax.Array):
    """Runs in chunks of ``settings.chunk`` (lax.map), each chunk in lock step, batch last."""
    batch = x0.shape[0]
    chunk = min(batch, settings.chunk)
    if batch <= chunk:
        return run_batch(settings, V, v_params, gains, x0.T, key)
    pad = (-batch) % chunk
    inputs = (v_params, gains, x0, key)
    if pad:
        inputs = jax.tree.map(lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]), inputs)
    chunks = jax.tree.map(lambda a: a.reshape((-1, chunk) + a.shape[1:]), inputs)

    def one(c):
        prm, g, x, k = c
        return run_batch(settings, V, prm, g, x.T, k)

    out = jax.lax.map(one, chunks)
    return jax.tree.map(lambda a: a.reshape((-1,) + a.shape[2:])[:batch], out)


_simulate_jit = jax.jit(_simulate, static_argnums=(0, 1))


def _mesh() -> Any:
    from jax.sharding import Mesh

    return Mesh(np.array(jax.devices()), ("batch",))


def shard_batch(tree: Any, batch: int, mesh: Any) -> Any:
    """Pad every leaf's leading (batch) axis to a multiple of the device count, repeating the last
    row, and place it with a NamedSharding that splits that axis over the mesh."""
    from jax.sharding import NamedSharding, PartitionSpec

    pad = (-batch) % mesh.size

    def place(a):
        a = jnp.asarray(a)
        if pad:
            a = jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)])
        spec = PartitionSpec("batch", *([None] * (a.ndim - 1)))
        return jax.device_put(a, NamedSharding(mesh, spec))

    return jax.tree.map(place, tree)


@functools.lru_cache(maxsize=64)
def _sharded_simulate(settings: Settings, V: Callable | None, mesh: Any) -> Callable:
    """_simulate on each device's share of the batch (shard_map), so that every device runs its
    own chunks; a plain jit of the chunked loop would run the chunks one after another."""
    from jax.sharding import PartitionSpec

    local = functools.partial(_simulate, settings, V)
    return jax.jit(
        # no collectives: each device simulates its own runs (check_vma off for the zeros in the carry)
        jax.shard_map(
            local,
            mesh=mesh,
            in_specs=PartitionSpec("batch"),
            out_specs=PartitionSpec("batch"),
            check_vma=False,
        )
    )


# state-steps (runs x controller updates) one call may ask for: a day at 1e8 state-steps/s
MAX_STATE_STEPS = 8.64e12
TRAJECTORY_BYTES = 8 * 8  # per logged sample and run: t, x (3), u_raw (2), u (2)


def check_resources(settings: Settings, batch: int) -> None:
    """Refuse a batch whose time (runs x updates) or logged trajectory would exceed the machine."""
    from lyapopt.resources import check_memory, check_work

    check_work(
        float(batch) * settings.steps,
        MAX_STATE_STEPS,
        f"simulating {batch} runs x {settings.steps} updates",
        "state-steps",
        1e8,
        "state-steps/s",
    )
    if settings.log:
        check_memory(
            float(batch) * settings.blocks * TRAJECTORY_BYTES,
            f"logging {batch} runs x {settings.blocks} samples",
        )


def simulate(
    settings: Settings,
    x0: np.ndarray,
    *,
    V: Callable | None = None,
    v_params: Any = None,
    gains: GradientGains | AstolfiGains | AicardiGains,
    seed: int = 0,
    shard: bool = True,
) -> tuple[Metrics, Trajectory | None]:
    """Simulate a batch of closed loops.

    Args:
        settings: static options (controller, mode, controller period, horizon, limits,
            tolerances, realism, logging).
        x0: initial states, shape (B, 3).
        V, v_params: the candidate V(params, x) and its parameters with a leading axis B
            (gradient controller only).
        gains: the law's gains, each of shape (B,).
        seed: seed of the pose noise.
        shard: split the batch over all JAX devices (``jax.sharding.NamedSharding`` on a 1-D
            mesh, ``shard_map`` so that each device runs its own chunks); the batch is padded to
            a multiple of the device count and the padding dropped. Runs are independent, so the
            result equals the unsharded one (tested bit for bit). On by default: on a CPU
            lyapopt makes one device per core.

    Returns:
        Metrics with arrays of shape (B,), and the Trajectory (B, blocks, ...) when settings.log.
    """
    require_x64("controllers.simulate")
    x0 = jnp.asarray(x0, dtype=jnp.float64)
    if x0.ndim != 2 or x0.shape[1] != 3:
        raise InputError(f"x0 must have shape (B, 3), got {x0.shape}")
    batch = x0.shape[0]
    check_resources(settings, batch)
    dtype = jnp.dtype(settings.precision)
    gains = type(gains)(*(jnp.broadcast_to(jnp.asarray(g, jnp.float64), (batch,)) for g in gains))
    if settings.controller == "gradient":
        if V is None:
            raise InputError("the gradient controller needs V and v_params")
        if settings.mode == "sampling":
            period = 2 * np.pi / np.asarray(gains.omega)
            ratio = period / settings.dt_ctrl
            if np.any(np.abs(ratio - np.round(ratio)) > 1e-6 * ratio):
                raise InputError(
                    f"sampling mode: the period 2 pi / omega must be a whole number of controller periods "
                    f"(dt_ctrl = {settings.dt_ctrl:g} s), got {ratio.ravel()[0]:g}"
                )
            if np.any(np.round(ratio).astype(int) % settings.block):
                raise InputError(
                    f"sampling mode: the period ({int(round(ratio.ravel()[0]))} updates) must be a multiple "
                    f"of the block ({settings.block} updates)"
                )
    else:
        V, v_params = None, jnp.zeros((batch,), x0.dtype)
    keys = jax.random.split(jax.random.PRNGKey(seed), batch)
    v_params = jax.tree.map(lambda a: jnp.asarray(a, dtype), v_params)
    args = (v_params, gains, x0, keys)
    if shard and jax.device_count() > 1:
        mesh = _mesh()
        metrics, traj = _sharded_simulate(settings, V, mesh)(*shard_batch(args, batch, mesh))
    else:
        metrics, traj = _simulate_jit(settings, V, *args)
    if shard:
        if jax.process_count() > 1:
            # multi-host (jax.distributed): every process gets the whole result
            from jax.experimental import multihost_utils

            metrics, traj = multihost_utils.process_allgather((metrics, traj), tiled=True)
        metrics, traj = jax.tree.map(lambda a: a[:batch], (metrics, traj))
    if not all(np.all(np.isfinite(np.asarray(m)) | np.isinf(np.asarray(m))) for m in metrics):
        raise FloatingPointError("simulation produced NaN: check V, the gains and the initial states")
    return metrics, traj

"""The simulated robot (the plant), apart from the controller that drives it: the pose source the
robot profile describes (rate, latency, noise), the command's latency, the firmware path and the
wheels (``controllers.robot.drive``), and the exact unicycle step (docs/robot-profile.md). The
simulator's loop calls these around ``controllers.controller.update``; the plant's profile is
``settings.robot`` and never reaches the controller.

Numbers traced, structure static (docs/architecture.md, "Compiles"): a plant is a
:class:`PlantStructure`, what keys the compile (which parts of the firmware path and the pose model
it has, the latency lines' lengths, the pose rate), and its numbers, which enter the compiled loop
as arrays (:func:`split`), so that plants that differ only in their numbers (a latency within the
lines' length, an acceleration, a scale, a limit, a noise) share one compile.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from .estimator import latency_updates
from .profiles import PoseModel, RobotProfile
from .robot import (
    drive,
    has_dynamics,
    holds_goals,
    is_zero,
    max_turn_rate,
    motor_tick,
    rest_wheels,
    unicycle_step_carried,
)

# fields of a profile that, at 0, mean "none of it" and change the structure (their code is left out)
_ZERO_IS_NONE = ("truncate", "motor_period", "wheel_quantum", "wheel_time_constant", "dead_zone")
# the wheel separation is structure too: the robot's geometry, which no plant family varies, and
# traced it changes the last bit of the wheel round trip (measured against the numbers compiled in)
_PROFILE_NUMBERS = tuple(
    f.name for f in dataclasses.fields(RobotProfile) if f.name not in ("name", "pose", "separation")
)
_POSE_NUMBERS = ("latency", "noise", "heading_noise")  # rate_hz is structure (the pose's hold)


class Traced:
    """The placeholder of a traced number in a :class:`PlantStructure`'s profile."""

    def __repr__(self) -> str:
        return "<traced>"


TRACED = Traced()


@dataclasses.dataclass(frozen=True)
class PlantStructure:
    """What of a plant keys the compile: its profile with every traced number replaced by
    ``TRACED`` (and no name), the controller period, the latency lines' lengths (a latency of
    n periods needs n + 1 slots), the pose's period in updates, whether the pose is noisy and
    whether the unicycle step may use its small-angle series."""

    robot: RobotProfile
    period: float
    pose_slots: int
    command_slots: int
    pose_every: int
    noisy: bool
    series: bool


class Plant(NamedTuple):
    """A plant inside the loop: the structure's profile with its numbers (traced or not), the
    latencies in controller periods, and the structure's static facts."""

    robot: RobotProfile
    period: float
    pose_delay: Any  # int, or a traced int32
    command_delay: Any
    pose_slots: int
    command_slots: int
    pose_every: int
    noisy: bool
    series: bool


def unchecked(cls, base, **changes):
    """A copy of the frozen dataclass ``base`` with ``changes`` (base None: every field given),
    without its checks, which compare numbers that may be traced or placeholders: made inside a
    compiled loop from values checked outside it."""
    out = object.__new__(cls)
    for f in dataclasses.fields(cls):
        object.__setattr__(out, f.name, changes[f.name] if f.name in changes else getattr(base, f.name))
    return out


def _traced(name: str, value: Any) -> bool:
    return value is not None and not (name in _ZERO_IS_NONE and value == 0.0)


def pose_every(robot: RobotProfile, period: float) -> int:
    """Controller updates per pose of the profile's pose model (>= 1; 1: a pose every update)."""
    rate = robot.pose.rate_hz
    return 1 if rate is None else max(1, int(math.floor(1.0 / (rate * period) + 0.5 + 1e-9)))


def latency_slots(robots, period: float) -> int:
    """The latency lines' length that holds every latency of ``robots`` (pose and command)."""
    return 1 + max(
        latency_updates(value, period) for r in robots for value in (r.pose.latency, r.command_latency)
    )


def split(robot: RobotProfile, period: float, slots: int | None = None) -> tuple[PlantStructure, dict]:
    """The plant ``robot`` at controller period ``period`` as (structure, numbers): the numbers a
    dict of Python numbers (weakly typed under jit, so that a float32 loop stays float32).
    ``slots``: the latency lines' length (None: each latency's own, n + 1); a line of a plant
    without that latency is left out either way."""
    numbers: dict[str, Any] = {}
    fields: dict[str, Any] = {"name": ""}
    for name in _PROFILE_NUMBERS:
        value = getattr(robot, name)
        if _traced(name, value):
            numbers[name], fields[name] = value, TRACED
    pose_fields: dict[str, Any] = {}
    for name in _POSE_NUMBERS:
        value = getattr(robot.pose, name)
        if value != 0.0:
            numbers["pose_" + name], pose_fields[name] = value, TRACED
    fields["pose"] = unchecked(PoseModel, robot.pose, **pose_fields)
    delays = latency_updates(robot.pose.latency, period), latency_updates(robot.command_latency, period)
    for name, delay in zip(("pose_delay", "command_delay"), delays):
        numbers[name] = delay
    if slots is not None and slots < 1 + max(delays):
        raise ValueError(f"latency lines of {slots} slots cannot hold {max(delays)} periods")
    pose_slots, command_slots = (1 if d == 0 else (slots or d + 1) for d in delays)
    structure = PlantStructure(
        robot=unchecked(RobotProfile, robot, **fields),
        period=period,
        pose_slots=pose_slots,
        command_slots=command_slots,
        pose_every=pose_every(robot, period),
        noisy=robot.pose.noise > 0 or robot.pose.heading_noise > 0,
        series=0.5 * max_turn_rate(robot) * period <= 0.01,
    )
    return structure, numbers


def join(structure: PlantStructure, numbers: dict) -> Plant:
    """The :class:`Plant` of a structure and its numbers (:func:`split`'s inverse)."""
    fields = {k: v for k, v in numbers.items() if k in _PROFILE_NUMBERS}
    pose = {k[5:]: v for k, v in numbers.items() if k.startswith("pose_") and k[5:] in _POSE_NUMBERS}
    robot = unchecked(
        RobotProfile, structure.robot, **fields, pose=unchecked(PoseModel, structure.robot.pose, **pose)
    )
    return Plant(
        robot,
        structure.period,
        numbers["pose_delay"],
        numbers["command_delay"],
        structure.pose_slots,
        structure.command_slots,
        structure.pose_every,
        structure.noisy,
        structure.series,
    )


def plant_of(robot: RobotProfile, period: float) -> Plant:
    """The plant ``robot`` with its numbers as they are (outside a compiled loop, or compiled in)."""
    return join(*split(robot, period))


class PlantState(NamedTuple):
    """The plant's part of the carry (the robot and its pose source); batch last."""

    x: jax.Array  # (3, B) true state
    pose_buf: jax.Array  # (pose slots, 3, B): the true states on their way to the controller
    hold: jax.Array  # (3, B) the last pose the controller received (pose rate)
    cmd_buf: jax.Array  # (command slots, 2, B): published commands on their way
    wheels: jax.Array  # (4, B) wheel speeds (right, left), m/s, and the servos' goals (controllers.robot.drive)
    motor_phase: jax.Array  # (B,) s, the board's motor loop's offset from the controller's clock


def motor_phases(robot: RobotProfile, keys: jax.Array) -> jax.Array:
    """The motor loop's phase of each run (B,): the plant profile's ``motor_phase``, or where it is
    None (the field: the controller cannot know it) one drawn uniformly in [0, motor_period) from
    each run's key (folded, so that the pose noise drawn from the key is unchanged)."""
    batch = keys.shape[0]
    period, phase = robot.motor_period, robot.motor_phase
    if phase is not None or is_zero(period):
        return jnp.full((batch,), 0.0 if phase is None else phase)
    draw = jax.vmap(lambda k: jax.random.uniform(jax.random.fold_in(k, 0x50), (), jnp.float64))
    return period * draw(keys)


def plant_init(plant: Plant, x0: jax.Array, dtype, keys: jax.Array | None = None) -> PlantState:
    """The plant at rest at x0 (3, B), its pose source primed with x0; ``keys`` (B, 2) the runs'
    keys, from which a drawn motor phase comes."""
    batch = x0.shape[1]
    if keys is None:
        keys = jax.random.split(jax.random.PRNGKey(0), batch)
    return PlantState(
        x=x0,
        pose_buf=jnp.broadcast_to(x0, (plant.pose_slots, 3, batch)),
        hold=x0,
        cmd_buf=jnp.zeros((plant.command_slots, 2, batch), dtype),
        wheels=rest_wheels((batch,), dtype),
        motor_phase=motor_phases(plant.robot, keys),
    )


def _delayed(buf: jax.Array, slots: int, delay, k, value: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A latency line: ``value`` written at update k, the one written ``delay`` updates ago read
    (the line primed with what stands for "before the start")."""
    buf = buf.at[k % slots].set(value)
    return buf, buf[(k - delay) % slots]


def observe(plant: Plant, state: PlantState, k, noise, noise_scale) -> tuple[PlantState, jax.Array, jax.Array]:
    """The pose the controller receives at update k as the profile's pose model gives it: the true
    state pose-latency updates ago, with noise, refreshed every ``pose_every`` updates and held in
    between; and whether it is fresh."""
    if plant.pose_slots > 1:
        pose_buf, pose = _delayed(state.pose_buf, plant.pose_slots, plant.pose_delay, k, state.x)
        state = state._replace(pose_buf=pose_buf)
    else:
        pose = state.x
    if noise is not None:
        pose = pose + noise_scale * noise
    fresh = (k - plant.pose_delay) % plant.pose_every == 0
    if plant.pose_every > 1:
        pose = jnp.where(fresh, pose, state.hold)
        state = state._replace(hold=pose)
    return state, pose, fresh


def plant_step(plant: Plant, state: PlantState, k, u_sat: jax.Array, cs: jax.Array):
    """The published command through the plant over one period: its latency, the firmware path
    and the wheels, the exact unicycle step (the small-angle series where the structure allows).
    Returns (plant state, the applied u, the heading's cs)."""
    h, robot = plant.period, plant.robot
    if plant.command_slots > 1:
        cmd_buf, u_arrived = _delayed(state.cmd_buf, plant.command_slots, plant.command_delay, k, u_sat)
    else:
        cmd_buf, u_arrived = state.cmd_buf, u_sat
    tick = motor_tick(k * h, h, state.motor_phase, robot)
    u, wheels = drive(u_arrived, state.wheels, robot, h, tick)
    # materialise u once for the fused loops below, which would each recompute it (+10%, measured)
    u = jax.lax.optimization_barrier(u)
    x, cs = unicycle_step_carried(state.x, cs, u, h, plant.series)
    dynamic = has_dynamics(robot) or holds_goals(robot)
    return state._replace(x=x, cmd_buf=cmd_buf, wheels=wheels if dynamic else state.wheels), u, cs

"""The jitted, vectorised closed-loop simulator (docs/math.md section 2, docs/robot-profile.md).

One run: at every update the plant (``controllers.plant``) gives the pose as the robot profile's
pose model has it (at its rate, delayed, noisy); the controller, the robot node's own update
(``controllers.controller.update``, saturating and predicting with the controller's profile),
publishes a command; after the command latency the plant's firmware path (truncation, per-wheel
clamp, quantisation, dead zone, wheel acceleration, scales) turns it into the robot's motion, held
until the next update, and the unicycle is integrated exactly under zero-order hold.
``lax.scan`` runs blocks of ``block`` updates (the logging interval); a batch of (candidate,
initial condition, gains) triples runs in lock step, batch last. Metrics are accumulated in the
scan, trajectories are returned only when asked for, one sample per block. Without a trajectory
the blocks stop early once every run of a chunk has stopped, no command is on its way and the
wheels stand still; the metrics are then those of the full horizon, bit for bit.

The stop rule (``controllers.stopping``, in the controller) decides when the controller stops and
brakes the robot to rest; the metrics say where the robot really rests and since when its true
pose is within the tolerance.
"""
from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lyapopt import require_x64
from lyapopt.errors import InputError

from .controller import Controller, ControllerState, LawParams, Mode
from .controller import init as controller_init
from .controller import update as controller_update
from .laws import AicardiGains, AstolfiGains, GradientGains, reached
from .metrics import (
    INSIDE,
    MOVED,
    NEWLY_STOPPED,
    RUNNING,
    SATURATED,
    Metrics,
    Tally,
    final_metrics,
    initial_tally,
    reduce_block,
)
from .plant import (
    TRACED,
    Plant,
    PlantState,
    PlantStructure,
    join,
    observe,
    plant_init,
    plant_step,
    split,
    unchecked,
)
from .settings import LOG_INTERVAL as LOG_INTERVAL
from .settings import PRECISIONS as PRECISIONS
from .settings import RoundedToPeriod as RoundedToPeriod
from .settings import Settings as Settings
from .settings import block_for as block_for
from .settings import controller_of as controller_of
from .settings import controller_settings as controller_settings
from .settings import law_of as law_of
from .sharding import check_resources, mesh, shard_batch


class Trajectory(NamedTuple):
    """One sample per block: time (s), true state x, the raw command, the applied one (after the
    latency, the firmware path and the wheels) and the published one (what the node would send)."""

    t: jax.Array
    x: jax.Array
    u_raw: jax.Array
    u: jax.Array
    u_published: jax.Array


class _State(NamedTuple):
    """The scan carry: the update index (shared by the batch), the plant, the controller, the
    metrics and one PRNG key per run (B, 2)."""

    k: jax.Array
    plant: PlantState
    ctrl: ControllerState
    metrics: Tally
    key: jax.Array


class _Step(NamedTuple):
    """The carry of one controller update: the state's k, plant and controller, with the true
    heading's (cos, sin) and the oscillation's (cos, sin), which restart exactly at every block."""

    k: jax.Array
    plant: PlantState
    ctrl: ControllerState
    cs: jax.Array
    phase: jax.Array


def rotate(cos_sin: jax.Array, by: jax.Array) -> jax.Array:
    """(cos(p + d), sin(p + d)) from (cos p, sin p) and (cos d, sin d)."""
    c, s = cos_sin
    return jnp.stack([c * by[0] - s * by[1], s * by[0] + c * by[1]])


def _final_metrics(settings: Settings, s: _State) -> Metrics:
    x, done = s.plant.x, s.ctrl.done
    at_rest = done & reached(x, settings.tol_position, settings.tol_heading)
    return final_metrics(s.metrics, x, done, at_rest, settings.dt_ctrl)


def _initial_state(plant: Plant, ctrl: Controller, x0, key, dtype) -> _State:
    return _State(
        k=jnp.zeros((), jnp.int32),
        plant=plant_init(plant, x0, dtype, key),
        ctrl=controller_init(ctrl, x0.astype(dtype), dtype),
        metrics=initial_tally(x0.shape[1], x0.dtype, dtype),
        key=key,
    )


class _Loop(NamedTuple):
    """What every update of a run_batch call shares (static, or traced constants)."""

    settings: Settings  # its robot the plant's structure (controllers.plant.split)
    plant: Plant
    steps: Any  # the horizon in updates (traced where the loop may stop early)
    ctrl: Controller
    params: LawParams  # in the controller's dtype
    dtype: Any
    noise_scale: jax.Array  # (3, 1)
    omega: jax.Array | None  # (B,) float64 (sampling): the carried phase restarts from it per block
    step_rotation: jax.Array | None  # (cos, sin) of omega h: the carried phase's step (sampling)

    @property
    def noisy(self) -> bool:
        return self.plant.noisy


def _loop_of(settings: Settings, plant: Plant, steps, V: Callable | None, v_params: Any, gains: Any) -> _Loop:
    h, pose = settings.dt_ctrl, plant.robot.pose
    ctrl = controller_of(settings, V, checked=False)
    dtype = jnp.dtype(settings.precision)  # of the controller and the increments; x stays float64
    rotation = None
    if ctrl.sampling:  # the oscillation's (cos, sin) rotated per update, exact per block
        angle = gains.omega * h
        rotation = jnp.stack([jnp.cos(angle), jnp.sin(angle)]).astype(dtype)
    return _Loop(
        settings=settings,
        plant=plant,
        steps=steps,
        ctrl=ctrl,
        params=LawParams(v_params, type(gains)(*(g.astype(dtype) for g in gains))),
        dtype=dtype,
        noise_scale=jnp.array([pose.noise, pose.noise, pose.heading_noise], dtype)[:, None],
        omega=gains.omega if ctrl.sampling else None,
        step_rotation=rotation,
    )


def _step(loop: _Loop, s: _Step, noise):
    """One controller update of the closed loop: the pose model, the controller, the plant; with
    the per-update flags the block's metrics need."""
    settings, sampling = loop.settings, loop.step_rotation is not None
    plant, pose, fresh = observe(loop.plant, s.plant, s.k, noise if loop.noisy else None, loop.noise_scale)
    phase = s.phase if sampling else None
    c, out = controller_update(
        loop.ctrl, loop.params, s.ctrl, pose.astype(loop.dtype), s.k * settings.dt_ctrl, fresh, phase, unwrapped=True
    )
    plant_after, u, cs = plant_step(loop.plant, plant, s.k, out.u, s.cs)
    clipped = (out.u[0] != out.u_raw[0]) | (out.u[1] != out.u_raw[1])
    inside = reached(plant.x, settings.tol_position, settings.tol_heading)
    moved = (u[0] != 0) | (u[1] != 0)
    # per-update flags for the block's metrics (controllers.metrics)
    flags = (
        SATURATED * (clipped & ~c.done).astype(jnp.int8)
        + RUNNING * (~c.done).astype(jnp.int8)
        + NEWLY_STOPPED * out.stopped.astype(jnp.int8)
        + INSIDE * inside.astype(jnp.int8)
        + MOVED * moved.astype(jnp.int8)
    )
    phase = rotate(s.phase, loop.step_rotation) if sampling else s.phase
    new = _Step(k=s.k + 1, plant=plant_after, ctrl=c, cs=cs, phase=phase)
    return new, (u, flags, out.u_raw, out.u) if settings.log else (u, flags)


def _block(loop: _Loop, s: _State):
    """One block of ``settings.block`` updates (a lax.scan), its metrics reduced, and its logged
    sample."""
    settings, h, dtype = loop.settings, loop.settings.dt_ctrl, loop.dtype
    batch = s.plant.x.shape[1]
    t0, x_start = s.k * h, s.plant.x
    # the carried trigonometric pairs restart from their exact values at every block
    cs = jnp.stack([jnp.cos(x_start[2]), jnp.sin(x_start[2])]).astype(dtype)
    if loop.step_rotation is not None:
        angle = loop.omega * t0
        phase = jnp.stack([jnp.cos(angle), jnp.sin(angle)]).astype(dtype)
    else:
        phase = jnp.zeros((2, batch), dtype)
    if loop.noisy:
        # one key per run, so a run's noise does not depend on the rest of the batch
        split = jax.vmap(jax.random.split)(s.key)
        noise = jax.vmap(lambda k: jax.random.normal(k, (settings.block, 3), dtype))(split[:, 1])
        noise = jnp.moveaxis(noise, 0, -1)
        s = s._replace(key=split[:, 0])
    else:
        noise = jnp.zeros((settings.block, 0), dtype)
    loop_step = functools.partial(_step, loop)
    end, out = jax.lax.scan(loop_step, _Step(s.k, s.plant, s.ctrl, cs, phase), noise)
    metrics = reduce_block(s.metrics, s.k, h, out[0], out[1])
    s = s._replace(k=end.k, plant=end.plant, ctrl=end.ctrl, metrics=metrics)
    return s, Trajectory(t0, x_start, out[2][0], out[0][0], out[3][0]) if settings.log else None


def _settled(settings: Settings, s: _State) -> jax.Array:
    """Whether nothing can change any more: every run has stopped for good, no command is on its
    way, the wheels stand still and so do the wheels the stop rule believes."""
    c = s.ctrl
    still = jnp.all(s.plant.cmd_buf == 0) & jnp.all(s.plant.wheels == 0)
    return jnp.all(c.final) & still & jnp.all(c.wheels == 0) & jnp.all(c.u == 0)


def split_settings(settings: Settings) -> tuple[Settings, PlantStructure, dict]:
    """(static settings, plant structure, numbers): what keys the compile and what enters it as
    arrays (docs/architecture.md, "Compiles"). The static settings' robot is the plant's structure,
    its controller profile the one the controller predicts with (the plant's where it has none of
    its own: a controller that knows the plant exactly); the numbers are the plant's and, where the
    loop may stop early, the horizon in updates, and the tolerances."""
    structure, plant_numbers = split(settings.robot, settings.dt_ctrl, settings.latency_slots)
    early = settings.stop_settled and not settings.log
    static = unchecked(
        Settings,
        settings,
        robot=structure.robot,
        controller_profile=settings.controller_profile or settings.robot,
        horizon=TRACED if early else settings.horizon,
        tol_position=TRACED,
        tol_heading=TRACED,
    )
    numbers = {
        "plant": plant_numbers,
        "steps": settings.steps,
        "tol_position": settings.tol_position,
        "tol_heading": settings.tol_heading,
    }
    return static, structure, numbers


def run_batch(settings: Settings, V: Callable | None, v_params: Any, gains: Any, x0: jax.Array, key):
    """Simulate B closed loops in lock step; x0 (3, B). Returns (Metrics (B,), Trajectory or None)
    with the batch last inside; the Trajectory is returned batch first: fields (B, blocks, ...).
    Each update: the plant's pose model, ``controllers.controller.update`` (the node's step), the
    command's latency, the firmware path and the wheels (``controllers.robot.drive``), the exact
    unicycle step. The numbers of ``settings`` enter as they are (compiled in under a caller's
    jit); the simulator's own jit traces them (:func:`split_settings`)."""
    return _run_batch(*split_settings(settings), V, v_params, gains, x0, key)


def _run_batch(
    settings: Settings, structure: PlantStructure, numbers: dict, V: Callable | None, v_params, gains, x0, key
):
    plant = join(structure, numbers["plant"])
    settings = unchecked(Settings, settings, tol_position=numbers["tol_position"], tol_heading=numbers["tol_heading"])
    loop = _loop_of(settings, plant, numbers["steps"], V, v_params, gains)
    init = _initial_state(plant, loop.ctrl, x0, key, loop.dtype)
    block = functools.partial(_block, loop)
    if settings.log or not settings.stop_settled:
        s, traj = jax.lax.scan(lambda s, _: block(s), init, None, length=settings.blocks)
    else:
        # without a trajectory the blocks stop once nothing can change any more (x, and so every
        # metric, is then fixed: the result equals the full horizon's bit for bit, tested)
        def moving(s: _State):
            return (s.k < loop.steps) & ~_settled(settings, s)

        s, traj = jax.lax.while_loop(moving, lambda s: block(s)[0], init), None
    metrics = _final_metrics(settings, s)
    if traj is not None:
        # (blocks, ..., B) -> (B, blocks, ...)
        batch = x0.shape[1]
        traj = Trajectory(
            jnp.broadcast_to(traj.t, (batch, settings.blocks)),
            *(jnp.moveaxis(a, -1, 0) for a in traj[1:]),
        )
    return metrics, traj


def _simulate(
    settings: Settings, structure: PlantStructure, V: Callable, numbers: dict, v_params, gains, x0, key
):
    """Runs in chunks of ``settings.chunk`` (lax.map), each chunk in lock step, batch last;
    ``settings``, ``structure`` and ``numbers`` as :func:`split_settings` gives them."""
    batch = x0.shape[0]
    chunk = min(batch, settings.chunk)
    if batch <= chunk:
        return _run_batch(settings, structure, numbers, V, v_params, gains, x0.T, key)
    pad = (-batch) % chunk
    inputs = (v_params, gains, x0, key)
    if pad:
        inputs = jax.tree.map(lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]), inputs)
    chunks = jax.tree.map(lambda a: a.reshape((-1, chunk) + a.shape[1:]), inputs)

    def one(c):
        prm, g, x, k = c
        return _run_batch(settings, structure, numbers, V, prm, g, x.T, k)

    out = jax.lax.map(one, chunks)
    return jax.tree.map(lambda a: a.reshape((-1,) + a.shape[2:])[:batch], out)


_simulate_jit = jax.jit(_simulate, static_argnums=(0, 1, 2))


@functools.lru_cache(maxsize=64)
def _sharded_simulate(settings: Settings, structure: PlantStructure, V: Callable | None, devices: Any) -> Callable:
    """_simulate on each device's share of the batch (shard_map), so that every device runs its
    own chunks; a plain jit of the chunked loop would run the chunks one after another. The
    numbers (the first argument) are the same on every device."""
    from jax.sharding import PartitionSpec

    def local(numbers, *args):
        return _simulate(settings, structure, V, numbers, *args)

    batch = PartitionSpec("batch")
    return jax.jit(
        # no collectives: each device simulates its own runs (check_vma off for the zeros in the carry)
        jax.shard_map(
            local,
            mesh=devices,
            in_specs=(PartitionSpec(), batch, batch, batch, batch),
            out_specs=batch,
            check_vma=False,
        )
    )



def _check_sampling_grid(settings: Settings, gains: GradientGains) -> None:
    """Sampling mode: the period 2 pi / omega must be a whole number of controller periods and of
    blocks (the held a(x) refreshes on the grid j eps, docs/math.md section 2)."""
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


def _run_keys(keys: Any, seed: int, batch: int) -> jax.Array:
    """Each run's PRNG key (B, 2): the given ``keys``, checked, else the split of ``seed``."""
    if keys is None:
        return jax.random.split(jax.random.PRNGKey(seed), batch)
    keys = jnp.asarray(keys, jnp.uint32)
    if keys.shape != (batch, 2):
        raise InputError(f"keys must have shape ({batch}, 2), one PRNG key per run, got {keys.shape}")
    return keys


def _run(settings: Settings, V: Callable | None, args: tuple, shard: bool):
    """The compiled loop over the batch ``args`` = (v_params, gains, x0, keys): sharded over the
    devices (every process of a multi-host run gets the whole result) or in one jit."""
    batch = args[2].shape[0]
    static, structure, numbers = split_settings(settings)
    if shard and jax.device_count() > 1:
        devices = mesh()
        metrics, traj = _sharded_simulate(static, structure, V, devices)(numbers, *shard_batch(args, batch, devices))
    else:
        metrics, traj = _simulate_jit(static, structure, V, numbers, *args)
    if shard:
        if jax.process_count() > 1:
            # multi-host (jax.distributed): every process gets the whole result
            from jax.experimental import multihost_utils

            metrics, traj = multihost_utils.process_allgather((metrics, traj), tiled=True)
        metrics, traj = jax.tree.map(lambda a: a[:batch], (metrics, traj))
    return metrics, traj


def simulate(
    settings: Settings,
    x0: np.ndarray,
    *,
    V: Callable | None = None,
    v_params: Any = None,
    gains: GradientGains | AstolfiGains | AicardiGains,
    seed: int = 0,
    keys: Any = None,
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
        seed: seed of the pose noise: run i gets the i-th key of ``jax.random.split`` of it.
        keys: instead of ``seed``, each run's key, shape (B, 2) uint32 (``jax.random.PRNGKey``'s):
            its pose noise, pose phase and motor phase, whatever its place in the batch (common
            random numbers, controllers.tune.objective.run_keys).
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
    if settings.controller.oscillates:
        if V is None:
            raise InputError("the gradient controller needs V and v_params")
        if settings.mode is Mode.SAMPLING:
            _check_sampling_grid(settings, gains)
    else:
        V, v_params = None, jnp.zeros((batch,), x0.dtype)
    keys = _run_keys(keys, seed, batch)
    v_params = jax.tree.map(lambda a: jnp.asarray(a, dtype), v_params)
    metrics, traj = _run(settings, V, (v_params, gains, x0, keys), shard)
    if not all(np.all(np.isfinite(np.asarray(m)) | np.isinf(np.asarray(m))) for m in metrics):
        raise FloatingPointError("simulation produced NaN: check V, the gains and the initial states")
    return metrics, traj

"""The observed runs of the published experiments (docs/paper.md): ``simulate_observed``, the
simulator's loop with a marker ahead of the axle or a jittered command link, two effects of the
published setup that the simulator has no option for (``studies.paper`` re-exports it).

The loop's parts are functions of one ``_Loop`` (what the jitted loop closes over): the setup
(``_loop_of``), one update (``_one_update``, the jittered link in ``_arrived``, the metrics in
``_tallied``), one block (``_one_block``), the whole scan (``_run``) and the results
(``_results``)."""

from __future__ import annotations

import functools
import math
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lyapopt.errors import InputError


def _marked(x: jax.Array, marker: float) -> jax.Array:
    """The pose (3, B) of a marker ``marker`` m ahead of the axle on the robot's axis."""
    if marker == 0:
        return x
    return jnp.stack([x[0] + marker * jnp.cos(x[2]), x[1] + marker * jnp.sin(x[2]), x[2]])


def jitter_slots(latency: float, jitter: float, h: float) -> int:
    """Commands the jittered link keeps (:func:`simulate_observed`): enough that the one which
    arrived last is among them. A command published at t - (L + J) has arrived by t, at
    t - 2 J or later; one published N h ago arrives by t - N h + L + J, earlier than that when
    N h > L + 3 J."""
    return int(math.ceil((latency + 3.0 * jitter) / h)) + 2


class _Loop(NamedTuple):
    """What the jitted loop of one ``simulate_observed`` closes over."""

    settings: Any
    plant_settings: Any  # the plant's Settings: without its command latency where the link jitters
    ctrl: Any
    params: Any  # LawParams in the Settings' precision
    gains: Any  # the gains broadcast over the batch, float64
    dtype: Any
    batch: int
    h: float
    block: int
    latency: float
    marker: float
    jitter: float
    sampling: bool
    rotation: Any  # the oscillation's phase rotation per update (sampling mode), else None
    slots: int
    tol: tuple[float, float]


def _loop_of(settings, x0, V: Callable, v_params: Any, gains: Any, marker: float, jitter: float):
    """The checked inputs of ``simulate_observed``: its ``_Loop`` and x0 batch last (3, B)."""
    import dataclasses

    from controllers.controller import LawParams
    from controllers.settings import controller_of

    robot, h, block = settings.robot, settings.dt_ctrl, settings.block
    if robot.pose.noise > 0 or robot.pose.heading_noise > 0:
        raise InputError("simulate_observed runs noise-free plants only")
    latency = robot.command_latency
    if not (0 <= jitter <= latency):
        raise InputError(f"jitter must be in [0, command_latency = {latency:g} s], got {jitter!r}")
    plant_settings = (
        dataclasses.replace(settings, robot=robot.replace(command_latency=0.0)) if jitter else settings
    )
    ctrl = controller_of(settings, V)
    dtype = jnp.dtype(settings.precision)
    x0 = jnp.asarray(x0, jnp.float64).T
    batch = x0.shape[1]
    gains = type(gains)(*(jnp.broadcast_to(jnp.asarray(g, jnp.float64), (batch,)) for g in gains))
    params = LawParams(
        jax.tree.map(lambda a: jnp.asarray(a, dtype), v_params),
        type(gains)(*(g.astype(dtype) for g in gains)),
    )
    sampling = ctrl.sampling
    rotation = (
        jnp.stack([jnp.cos(gains.omega * h), jnp.sin(gains.omega * h)]).astype(dtype) if sampling else None
    )
    slots = jitter_slots(latency, jitter, h) if jitter else 1
    tol = (settings.tol_position, settings.tol_heading)
    loop = _Loop(
        settings, plant_settings, ctrl, params, gains, dtype, batch, h, block, latency, marker, jitter,
        sampling, rotation, slots, tol,
    )  # fmt: skip
    return loop, x0


def _arrived(loop: _Loop, k, t, u, buf_u, buf_a, draw):
    """The jittered link at update k: the command ``u`` published now kept in its slot with its
    arrival time (``draw`` uniform in [0, 1)), and the command that arrived last (0 before any);
    (that command, the slots' commands, their arrival times)."""
    slot = k % loop.slots
    buf_u = buf_u.at[slot].set(u)
    buf_a = buf_a.at[slot].set(t + loop.latency - loop.jitter + 2.0 * loop.jitter * draw)
    arrived = jnp.isfinite(buf_a) & (buf_a <= t + 1e-12)  # -inf: a slot not written yet
    last = jnp.argmax(jnp.where(arrived, buf_a, -jnp.inf), axis=0)
    u_in = jnp.where(jnp.any(arrived, axis=0), jnp.take_along_axis(buf_u, last[None, None], axis=0)[0], 0.0)
    return u_in, buf_u, buf_a


def _tallied(met: tuple, t, inside, out, u, running) -> tuple:
    """The metrics after the update at t (``out`` the controller's output, ``u`` the robot's
    input, ``inside`` the marker within the tolerance at the update's start)."""
    clipped = (out.u[0] != out.u_raw[0]) | (out.u[1] != out.u_raw[1])
    t_in, t_stop, tv, u_prev, max_u, saturated, active = met
    return (
        jnp.where(inside, jnp.minimum(t_in, t), jnp.inf),
        jnp.where(out.stopped, t, t_stop),
        tv + jnp.abs(u[0] - u_prev[0]),
        u,
        jnp.maximum(max_u, jnp.abs(u)),
        saturated + (clipped & running),
        active + running,
    )


def _one_update(loop: _Loop, carry, draw):
    """One controller update of the batch and the plant's period after it (a ``lax.scan`` step)."""
    from controllers.controller import update as controller_update
    from controllers.laws import reached
    from controllers.plant import observe, plant_of, plant_step
    from controllers.simulator import rotate

    k, plant, c, cs, phase, buf_u, buf_a, met = carry
    t = k * loop.h
    plant, pose, fresh = observe(plant_of(loop.settings.robot, loop.h), plant, k, None, None)
    c, out = controller_update(
        loop.ctrl,
        loop.params,
        c,
        _marked(pose, loop.marker).astype(loop.dtype),
        t,
        fresh,
        phase if loop.sampling else None,
        unwrapped=True,
    )
    u_in = out.u
    if loop.jitter:  # the command published now, and the one that arrived last
        u_in, buf_u, buf_a = _arrived(loop, k, t, out.u, buf_u, buf_a, draw)
    plant_after, u, cs = plant_step(plant_of(loop.plant_settings.robot, loop.h), plant, k, u_in, cs)
    inside = reached(_marked(plant.x, loop.marker), *loop.tol)
    met = _tallied(met, t, inside, out, u, ~c.done)
    phase = rotate(phase, loop.rotation) if loop.sampling else phase
    return (k + 1, plant_after, c, cs, phase, buf_u, buf_a, met), (out.u_raw, u, out.u)


def _one_block(loop: _Loop, carry, key):
    """One block of updates from the carried trigonometric pairs of its start; its log sample."""
    k, plant = carry[0], carry[1]
    t0, x_start = k * loop.h, plant.x
    cs = jnp.stack([jnp.cos(x_start[2]), jnp.sin(x_start[2])]).astype(loop.dtype)
    omega = loop.gains.omega
    phase = (
        jnp.stack([jnp.cos(omega * t0), jnp.sin(omega * t0)]).astype(loop.dtype) if loop.sampling else carry[4]
    )
    draws = jax.random.uniform(key, (loop.block, loop.batch), jnp.float64)
    step = functools.partial(_one_update, loop)
    carry, (u_raw, u, u_pub) = jax.lax.scan(step, carry[:3] + (cs, phase) + carry[5:], draws)
    return carry, (t0, _marked(x_start, loop.marker), u_raw[0], u[0], u_pub[0])


def _run(loop: _Loop, x0, key):
    """Every block from x0 (3, B): the final poses, done, the metrics' carry and the log."""
    from controllers.controller import init as controller_init
    from controllers.plant import plant_init, plant_of

    batch, dtype, slots = loop.batch, loop.dtype, loop.slots
    zeros = jnp.zeros((batch,), jnp.float64)
    inf = jnp.full((batch,), jnp.inf)
    met = (
        inf,
        inf,
        zeros,
        jnp.zeros((2, batch), dtype),
        jnp.zeros((2, batch)),
        zeros.astype(jnp.int32),
        zeros.astype(jnp.int32),
    )
    carry = (
        jnp.zeros((), jnp.int32), plant_init(plant_of(loop.settings.robot, loop.h), x0, dtype, jax.random.split(key, batch)),
        controller_init(loop.ctrl, _marked(x0, loop.marker).astype(dtype), dtype), jnp.zeros((2, batch), dtype),
        jnp.zeros((2, batch), dtype), jnp.zeros((slots, 2, batch), dtype), jnp.full((slots, batch), -jnp.inf), met,
    )  # fmt: skip
    keys = jax.random.split(jax.random.fold_in(key, 0x4A), loop.settings.blocks)
    carry, log = jax.lax.scan(functools.partial(_one_block, loop), carry, keys)
    return carry[1].x, carry[2].done, carry[7], log


def _results(loop: _Loop, x_end, done, met, log) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The metrics and the trajectory (batch first) of ``simulate_observed``."""
    from controllers.laws import reached

    h, batch = loop.h, loop.batch
    t_in, t_stop, tv, _, max_u, saturated, active = met
    end = _marked(x_end, loop.marker)
    at_rest = done & reached(end, *loop.tol)
    metrics = {
        "t_conv": jnp.where(at_rest, t_in, jnp.inf), "t_stop": t_stop,
        "chattering": tv / jnp.maximum(active * h, h), "max_u1": max_u[0], "max_u2": max_u[1],
        "final_error": jnp.hypot(end[0], end[1]),
        "saturated_fraction": saturated.astype(jnp.float64) / jnp.maximum(active, 1).astype(jnp.float64),
    }  # fmt: skip
    t, x, u_raw, u, u_pub = log
    trajectory = {
        "t": np.broadcast_to(np.asarray(t), (batch, len(t))),
        **{
            name: np.moveaxis(np.asarray(a), -1, 0)
            for name, a in (("x", x), ("u_raw", u_raw), ("u", u), ("u_published", u_pub))
        },
    }
    return {k: np.asarray(v) for k, v in metrics.items()}, trajectory


def simulate_observed(
    settings,
    x0,
    *,
    V: Callable,
    v_params: Any,
    gains: Any,
    marker: float = 0.0,
    jitter: float = 0.0,
    seed: int = 0,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """A batch of closed loops as ``controllers.simulator.simulate`` runs them (the same plant
    and controller functions, the same carried trigonometric pairs, noise-free), with two effects
    of the published setup that the simulator has no option for:

    * ``marker`` (m): the pose is measured at a marker that far ahead of the axle on the robot's
      axis (a motion-capture marker): the controller sees, stops on and is judged at that point
      (t_conv, final_error and the logged x are the marker's);
    * ``jitter`` (s): each command reaches the robot after its own delay, drawn uniformly from
      [L - jitter, L + jitter] (L the plant's command_latency, >= jitter; seeded), and the robot
      acts on the command that arrived last, as a subscriber applies each message on arrival.

    With neither it is the simulator's loop (tests/test_paper.py holds them equal). x0 (B, 3);
    the gains as ``simulate`` takes them. Returns (metrics: t_conv, t_stop, chattering, max_u1,
    max_u2, final_error, saturated_fraction, each (B,); trajectory: t, x, u_raw, u, u_published,
    batch first, one sample per block)."""
    loop, x0 = _loop_of(settings, x0, V, v_params, gains, marker, jitter)
    x_end, done, met, log = jax.jit(functools.partial(_run, loop))(x0, jax.random.PRNGKey(seed))
    return _results(loop, x_end, done, met, log)

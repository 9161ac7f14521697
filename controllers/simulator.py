"""The jitted, vectorised closed-loop simulator (issue: simulator).

One run: the unicycle integrated exactly under zero-order hold at the controller period
``dt_ctrl``; at every update the controller sees the (optionally delayed, noisy) pose, computes u,
which is saturated, optionally truncated and passed through a dead zone and a command delay, and
held until the next update. ``lax.scan`` runs blocks of ``block`` updates (the logging interval);
``vmap`` runs a batch of (candidate, initial condition, gains) triples in one call. Metrics are
accumulated in the scan, trajectories are returned only when asked for, one sample per block.

Sampling mode (pi_eps solutions, MATH.md section 2): a(x) is evaluated at t_j = j eps and held on
[j eps, (j+1) eps) while the oscillations run on; continuous mode re-evaluates a at every update.
Once the pose is within the tolerance the robot holds still for the rest of the run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .laws import (
    AicardiGains,
    AstolfiGains,
    GradientGains,
    aicardi_control,
    astolfi_control,
    bracket_coefficients,
    oscillating_input,
)
from .robot import Limits, dead_zone, saturate, truncate_command, unicycle_step

CONTROLLERS = ("gradient", "astolfi", "aicardi")
MODES = ("sampling", "continuous")


@dataclass(frozen=True)
class Realism:
    """Robot imperfections, each off by default (ROBOT.md)."""

    truncate: bool = False  # commands truncated to 0.01 steps
    pose_latency: float = 0.0  # s, age of the pose the controller sees
    command_latency: float = 0.0  # s, delay before a command reaches the wheels
    pose_noise: float = 0.0  # m, standard deviation on x and y ...
    heading_noise: float = 0.0  # rad, ... and on the heading
    dead_zone: float = 0.0  # m/s, wheel speeds below this do not turn the wheel

    def __post_init__(self) -> None:
        for name in ("pose_latency", "command_latency", "pose_noise", "heading_noise", "dead_zone"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"realism: {name} must be a finite number >= 0, got {value}")


@dataclass(frozen=True)
class Settings:
    """Static options of a simulation (one compile per distinct Settings)."""

    controller: str = "gradient"
    mode: str = "sampling"
    dt_ctrl: float = 5e-4  # s, controller period
    horizon: float = 60.0  # s
    limits: Limits = Limits()
    tol_position: float = 0.005  # m
    tol_heading: float = 0.05  # rad
    realism: Realism = field(default_factory=Realism)
    block: int = 20  # controller updates per scan block (= logging interval)
    log: bool = False  # return one trajectory sample per block

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {self.controller!r}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be sampling or continuous, got {self.mode!r}")
        checks = (("dt_ctrl", self.dt_ctrl, 1e-6, 1.0), ("horizon", self.horizon, 1e-3, 1e5))
        for name, value, lo, hi in checks:
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"{name} must be in [{lo:g}, {hi:g}] s, got {value}")
        for name in ("tol_position", "tol_heading"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not (isinstance(self.block, int) and self.block >= 1):
            raise ValueError(f"block must be an integer >= 1, got {self.block}")

    @property
    def steps(self) -> int:
        return self.blocks * self.block

    @property
    def blocks(self) -> int:
        return int(math.ceil(round(self.horizon / self.dt_ctrl, 6) / self.block))

    def delay_steps(self, seconds: float) -> int:
        return int(round(seconds / self.dt_ctrl))


class Metrics(NamedTuple):
    """Per run. t_conv: first time within the tolerance (inf if never), s. final_error: distance
    to the goal at the end, m; final_heading: |x3| at the end, rad. path_length: integral of
    |u_1|, m. effort: integral of u_1^2 + u_2^2. chattering: total variation of the applied u_1
    per second of motion, m/s^2. max_u1, max_u2: largest applied |u|. saturated_fraction: share of
    the updates before convergence where saturation changed the command."""

    t_conv: jax.Array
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


class _State(NamedTuple):
    x: jax.Array
    a: jax.Array  # held bracket coefficients (sampling mode)
    k: jax.Array  # update index
    done: jax.Array
    t_conv: jax.Array
    path: jax.Array
    effort: jax.Array
    tv: jax.Array
    u_prev: jax.Array
    max_u: jax.Array
    saturated: jax.Array
    active: jax.Array
    pose_buf: jax.Array  # (pose delay + 1, 3)
    cmd_buf: jax.Array  # (command delay + 1, 2)
    key: jax.Array


def _policy(settings: Settings, grad_v: Callable, gains: Any) -> tuple[Callable, Callable]:
    """(refresh(a, x_meas, k), command(a, x_meas, t)) for the chosen law and mode."""
    if settings.controller == "astolfi":
        return (lambda a, x, k: a), (lambda a, x, t: astolfi_control(x, gains))
    if settings.controller == "aicardi":
        return (lambda a, x, k: a), (lambda a, x, t: aicardi_control(x, gains))
    if settings.mode == "continuous":
        return (lambda a, x, k: a), (
            lambda a, x, t: oscillating_input(bracket_coefficients(grad_v(x), x, gains.gamma), t, gains)
        )

    def refresh(a, x, k):
        period = 2 * jnp.pi / gains.omega
        # update index at which the current sampling period started
        start = jnp.floor(k * settings.dt_ctrl / period + 1e-9)
        due = jnp.floor((k - 1) * settings.dt_ctrl / period + 1e-9) < start
        return jnp.where(due, bracket_coefficients(grad_v(x), x, gains.gamma), a)

    return refresh, (lambda a, x, t: oscillating_input(a, t, gains))


def run_one(settings: Settings, grad_v: Callable, gains: Any, x0: jax.Array, key: jax.Array):
    """Simulate one closed loop; returns (Metrics, Trajectory or None)."""
    h = settings.dt_ctrl
    real = settings.realism
    dtype = x0.dtype
    n_pose, n_cmd = settings.delay_steps(real.pose_latency), settings.delay_steps(real.command_latency)
    noisy = real.pose_noise > 0 or real.heading_noise > 0
    noise_scale = jnp.array([real.pose_noise, real.pose_noise, real.heading_noise], dtype)
    refresh, command = _policy(settings, grad_v, gains)
    sampling = settings.controller == "gradient" and settings.mode == "sampling"

    def step(s: _State, noise):
        t = s.k * h
        if n_pose:
            pose_buf = s.pose_buf.at[s.k % (n_pose + 1)].set(s.x)
            x_meas = pose_buf[(s.k + 1) % (n_pose + 1)]
        else:
            pose_buf, x_meas = s.pose_buf, s.x
        if noisy:
            x_meas = x_meas + noise_scale * noise
        reached = (jnp.hypot(x_meas[0], x_meas[1]) <= settings.tol_position) & (
            jnp.abs(x_meas[2]) <= settings.tol_heading
        )
        newly = reached & ~s.done
        done = s.done | reached
        a = s.a  # sampling mode: refreshed once per block, at the block's first update
        u_raw = jnp.where(done, 0.0, command(a, x_meas, t))
        u_sat = saturate(u_raw, settings.limits)
        u_out = truncate_command(u_sat) if real.truncate else u_sat
        if real.dead_zone > 0:
            u_out = dead_zone(u_out, real.dead_zone, settings.limits.separation)
        if n_cmd:
            cmd_buf = s.cmd_buf.at[s.k % (n_cmd + 1)].set(u_out)
            u = cmd_buf[(s.k + 1) % (n_cmd + 1)]
        else:
            cmd_buf, u = s.cmd_buf, u_out
        x = unicycle_step(s.x, u, h)
        moving = ~done
        new = _State(
            x=x,
            a=a,
            k=s.k + 1,
            done=done,
            t_conv=jnp.where(newly, t, s.t_conv),
            path=s.path + jnp.abs(u[0]) * h,
            effort=s.effort + (u[0] ** 2 + u[1] ** 2) * h,
            tv=s.tv + jnp.abs(u[0] - s.u_prev[0]),
            u_prev=u,
            max_u=jnp.maximum(s.max_u, jnp.abs(u)),
            saturated=s.saturated + (moving & jnp.any(jnp.abs(u_sat - u_raw) > 1e-12)),
            active=s.active + moving,
            pose_buf=pose_buf,
            cmd_buf=cmd_buf,
            key=s.key,
        )
        return new, (u_raw, u)

    def block(s: _State, _):
        t0, x_start = s.k * h, s.x
        if noisy:
            key, sub = jax.random.split(s.key)
            noise = jax.random.normal(sub, (settings.block, 3), dtype)
            s = s._replace(key=key)
        else:
            noise = jnp.zeros((settings.block, 0), dtype)
        if sampling:
            # the pose the first update of this block sees (same delay and noise as in step)
            x_meas = s.pose_buf[(s.k + 1) % (n_pose + 1)] if n_pose else s.x
            if noisy:
                x_meas = x_meas + noise_scale * noise[0]
            s = s._replace(a=jnp.where(s.done, s.a, refresh(s.a, x_meas, s.k)))
        s, (u_raw, u) = jax.lax.scan(step, s, noise)
        out = Trajectory(t0, x_start, u_raw[0], u[0]) if settings.log else None
        return s, out

    zero = jnp.zeros((), dtype)
    init = _State(
        x=x0,
        a=jnp.zeros(3, dtype),
        k=jnp.zeros((), jnp.int32),
        done=jnp.zeros((), bool),
        t_conv=jnp.full((), jnp.inf, dtype),
        path=zero,
        effort=zero,
        tv=zero,
        u_prev=jnp.zeros(2, dtype),
        max_u=jnp.zeros(2, dtype),
        saturated=jnp.zeros((), jnp.int32),
        active=jnp.zeros((), jnp.int32),
        pose_buf=jnp.broadcast_to(x0, (n_pose + 1, 3)),
        cmd_buf=jnp.zeros((n_cmd + 1, 2), dtype),
        key=key,
    )
    s, traj = jax.lax.scan(block, init, None, length=settings.blocks)
    active_time = jnp.maximum(s.active * h, h)
    metrics = Metrics(
        t_conv=s.t_conv,
        final_error=jnp.hypot(s.x[0], s.x[1]),
        final_heading=jnp.abs(s.x[2]),
        path_length=s.path,
        effort=s.effort,
        chattering=s.tv / active_time,
        max_u1=s.max_u[0],
        max_u2=s.max_u[1],
        saturated_fraction=s.saturated / jnp.maximum(s.active, 1),
    )
    return metrics, traj


def _simulate(settings: Settings, V: Callable, v_params: Any, gains: Any, x0: jax.Array, keys: jax.Array):
    def one(prm, g, x, key):
        grad_v = (lambda xx: jax.grad(V, argnums=1)(prm, xx)) if V is not None else None
        return run_one(settings, grad_v, g, x, key)

    return jax.vmap(one)(v_params, gains, x0, keys)


_simulate_jit = jax.jit(_simulate, static_argnums=(0, 1))


def shard_batch(tree: Any, batch: int) -> Any:
    """Pad every leaf's leading (batch) axis to a multiple of the device count, repeating the last
    row, and place it with a NamedSharding that splits that axis over all devices."""
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    devices = np.array(jax.devices())
    pad = (-batch) % len(devices)
    mesh = Mesh(devices, ("batch",))

    def place(a):
        a = jnp.asarray(a)
        if pad:
            a = jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)])
        spec = PartitionSpec("batch", *([None] * (a.ndim - 1)))
        return jax.device_put(a, NamedSharding(mesh, spec))

    return jax.tree.map(place, tree)


def simulate(
    settings: Settings,
    x0: np.ndarray,
    *,
    V: Callable | None = None,
    v_params: Any = None,
    gains: GradientGains | AstolfiGains | AicardiGains,
    seed: int = 0,
    shard: bool = False,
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
            mesh); the batch is padded to a multiple of the device count and the padding dropped.
            Runs are independent, so the result equals the unsharded one.

    Returns:
        Metrics with arrays of shape (B,), and the Trajectory (B, blocks, ...) when settings.log.
    """
    x0 = jnp.asarray(x0, dtype=jnp.result_type(float))
    if x0.ndim != 2 or x0.shape[1] != 3:
        raise ValueError(f"x0 must have shape (B, 3), got {x0.shape}")
    batch = x0.shape[0]
    gains = type(gains)(*(jnp.broadcast_to(jnp.asarray(g, x0.dtype), (batch,)) for g in gains))
    if settings.controller == "gradient":
        if V is None:
            raise ValueError("the gradient controller needs V and v_params")
        if settings.mode == "sampling":
            period = 2 * np.pi / np.asarray(gains.omega)
            ratio = period / settings.dt_ctrl
            if np.any(np.abs(ratio - np.round(ratio)) > 1e-6 * ratio):
                raise ValueError(
                    f"sampling mode: the period 2 pi / omega must be a whole number of controller periods "
                    f"(dt_ctrl = {settings.dt_ctrl:g} s), got {ratio.ravel()[0]:g}"
                )
            if np.any(np.round(ratio).astype(int) % settings.block):
                raise ValueError(
                    f"sampling mode: the period ({int(round(ratio.ravel()[0]))} updates) must be a multiple "
                    f"of the block ({settings.block} updates)"
                )
    else:
        V, v_params = None, jnp.zeros((batch,), x0.dtype)
    keys = jax.random.split(jax.random.PRNGKey(seed), batch)
    args = (v_params, gains, x0, keys)
    if shard and jax.device_count() > 1:
        args = shard_batch(args, batch)
    metrics, traj = _simulate_jit(settings, V, *args)
    if shard:
        metrics, traj = jax.tree.map(lambda a: a[:batch], (metrics, traj))
    if not all(np.all(np.isfinite(np.asarray(m)) | np.isinf(np.asarray(m))) for m in metrics):
        raise FloatingPointError("simulation produced NaN: check V, the gains and the initial states")
    return metrics, traj

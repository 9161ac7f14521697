"""Splitting a batch of runs over the JAX devices, and the checks that refuse a batch the
machine cannot run (time and logged memory)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .settings import Settings


def mesh() -> Any:
    """A 1-D mesh over every device, its axis named "batch"."""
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

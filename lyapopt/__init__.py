"""lyapopt: Lyapunov function candidates for nonholonomic robots.

Importing lyapopt enables float64 in JAX (``jax_enable_x64``): J_X is reported to 10 digits and
float32 is selected per call with ``dtype=jnp.float32``.

When lyapopt is imported before JAX, it also asks XLA for one CPU device per core (at most 8), so
that sharded closed-loop batches (``controllers.simulate(shard=True)``, ``lyapopt tune``, ``score
--closed-loop``) use every core: a single XLA CPU device runs such a loop on one core (measured
x1.9 on 2 cores, benchmarks/tune.py). Unsharded work runs on the first device as before. Set
``LYAPOPT_CPU_DEVICES=1`` to opt out, or set the count in ``XLA_FLAGS`` yourself.
"""

import os
import sys


def _one_cpu_device_per_core() -> None:
    flag = "--xla_force_host_platform_device_count"
    if "jax" in sys.modules or flag in os.environ.get("XLA_FLAGS", ""):
        return
    count = os.environ.get("LYAPOPT_CPU_DEVICES") or str(min(os.cpu_count() or 1, 8))
    if not count.isdigit() or int(count) < 1:
        raise ValueError(f"LYAPOPT_CPU_DEVICES must be an integer >= 1, got {count!r}")
    if int(count) > 1:
        os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {flag}={count}".strip()


_one_cpu_device_per_core()

import jax

jax.config.update("jax_enable_x64", True)

from .domain import Box as Box
from .functional import Estimate as Estimate
from .functional import admissibility as admissibility
from .functional import admissibility_batch as admissibility_batch
from .inputs import BoxInputs as BoxInputs
from .inputs import DiffDrive as DiffDrive
from .inputs import Unbounded as Unbounded
from .quadrature import GaussLegendre as GaussLegendre
from .quadrature import MidpointGrid as MidpointGrid
from .quadrature import MonteCarlo as MonteCarlo
from .quadrature import Sobol as Sobol

__version__ = "0.1.0"

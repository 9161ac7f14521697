"""lyapopt: Lyapunov function candidates for nonholonomic robots.

Importing lyapopt enables float64 in JAX (``jax_enable_x64``): J_X is reported to 10 digits and
float32 is selected per call with ``dtype=jnp.float32``.
"""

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

"""lyapopt: Lyapunov function candidates for nonholonomic robots.

Importing lyapopt enables float64 in JAX (``jax_enable_x64``): J_X is reported to 10 digits and
float32 is selected per call with ``dtype=jnp.float32``.
"""

import jax

jax.config.update("jax_enable_x64", True)

from .admissibility import Estimate as Estimate  # noqa: E402
from .admissibility import admissibility as admissibility  # noqa: E402
from .admissibility import admissibility_batch as admissibility_batch  # noqa: E402
from .domain import Box as Box  # noqa: E402
from .inputs import BoxInputs as BoxInputs  # noqa: E402
from .inputs import DiffDrive as DiffDrive  # noqa: E402
from .inputs import Unbounded as Unbounded  # noqa: E402
from .quadrature import GaussLegendre as GaussLegendre  # noqa: E402
from .quadrature import MidpointGrid as MidpointGrid  # noqa: E402
from .quadrature import MonteCarlo as MonteCarlo  # noqa: E402
from .quadrature import Sobol as Sobol  # noqa: E402

__version__ = "0.1.0"

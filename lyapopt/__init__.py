"""lyapopt: Lyapunov function candidates for nonholonomic robots.

Importing lyapopt has no global side effects: it changes neither ``XLA_FLAGS`` nor JAX's
configuration. Programs call :func:`lyapopt.configure` once at their start (float64 on, one CPU
device per core); computations that need float64 raise :class:`lyapopt.errors.ConfigurationError`
when it is off (:func:`lyapopt.require_x64`). float32 is selected per call with
``dtype=jnp.float32``.
"""

from ._config import configure as configure
from ._config import require_x64 as require_x64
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

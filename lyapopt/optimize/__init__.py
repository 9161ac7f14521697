"""Well-posed search over positive-definite candidate families (docs/math.md section 4)."""

from .parameterisation import Parameterisation as Parameterisation
from .parameterisation import parameterise as parameterise
from .regularity import Condition as Condition
from .regularity import check_points as check_points
from .regularity import condition as condition
from .regularity import measured_constraint as measured_constraint
from .search import ConstraintViolation as ConstraintViolation
from .search import SearchOptions as SearchOptions
from .search import SearchResult as SearchResult
from .search import optimize_V as optimize_V

"""Candidate families and their registry (docs/math.md sections 3 and 4)."""

from ._family import FAMILIES as FAMILIES
from ._family import Family as Family
from ._family import Params as Params
from ._family import ParamSpec as ParamSpec
from ._family import callable_family as callable_family
from ._family import get_family as get_family
from ._family import register_factory as register_factory
from ._family import register_family as register_family
from .polynomial import sos_family as sos_family
from .polynomial import sosnet_family as sosnet_family
from .quadratic import DIAG as DIAG
from .quadratic import LATERAL as LATERAL
from .quadratic import QUADRATIC as QUADRATIC
from .quadratic import VALPHA as VALPHA
from .quadratic import diag_family as diag_family
from .quadratic import quadratic_family as quadratic_family
from .quadratic import rotation as rotation

# diag and quadratic follow the state dimension (option n; n = 3 is DIAG and QUADRATIC themselves)
register_factory("diag", diag_family)
register_family(VALPHA)
register_factory("quadratic", quadratic_family)
register_family(LATERAL)
register_factory("sos", sos_family)
register_factory("sosnet", sosnet_family)

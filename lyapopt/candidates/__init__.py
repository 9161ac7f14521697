"""Candidate families and their registry (MATH.md sections 3 and 4)."""

from ._family import FAMILIES as FAMILIES
from ._family import Family as Family
from ._family import Params as Params
from ._family import ParamSpec as ParamSpec
from ._family import callable_family as callable_family
from ._family import get_family as get_family
from ._family import register_family as register_family
from .quadratic import DIAG as DIAG
from .quadratic import QUADRATIC as QUADRATIC
from .quadratic import VALPHA as VALPHA
from .quadratic import rotation as rotation

for _f in (DIAG, VALPHA, QUADRATIC):
    register_family(_f)

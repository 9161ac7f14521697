"""Driftless control-affine systems and their registry (docs/math.md section 1)."""

from ..errors import InputError
from ._base import ControlAffineSystem as ControlAffineSystem
from ._base import lie_bracket as lie_bracket
from ._base import make_system as make_system
from .others import BROCKETT as BROCKETT
from .others import BROCKETT3 as BROCKETT3
from .others import KINEMATIC_CAR as KINEMATIC_CAR
from .unicycle import UNICYCLE as UNICYCLE
from .unicycle import Unicycle as Unicycle

SYSTEMS: dict[str, ControlAffineSystem] = {
    s.name: s for s in (UNICYCLE, BROCKETT, BROCKETT3, KINEMATIC_CAR)
}


def get_system(name: str) -> ControlAffineSystem:
    """Look a system up by name; the error lists the known names."""
    try:
        return SYSTEMS[name]
    except KeyError:
        raise InputError(f"unknown system {name!r}; known: {', '.join(sorted(SYSTEMS))}") from None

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


def register_system(system: ControlAffineSystem) -> ControlAffineSystem:
    """Add a user's system (``make_system``) to SYSTEMS under its name, for ``get_system``, the V
    file and ``--system``; refused when the name is taken by another system."""
    if not isinstance(system, ControlAffineSystem):
        raise InputError(f"register_system: a ControlAffineSystem (make_system) is needed, got {type(system).__name__}")
    if SYSTEMS.get(system.name, system) is not system:
        raise InputError(f"register_system: the name {system.name!r} is taken; known: {', '.join(sorted(SYSTEMS))}")
    SYSTEMS[system.name] = system
    return system

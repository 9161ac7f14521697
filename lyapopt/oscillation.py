"""The rule on the oscillation gains of the gradient-flow-approximation law: k1 k2 = 4
(docs/math.md section 2). One check, used by the law, the V file and the robot node."""

from __future__ import annotations

from .errors import InputError

K1_K2 = 4.0


def check_k1_k2(k1: float, k2: float, names: tuple[str, str] = ("k1", "k2"), error: type = InputError) -> None:
    """Raise ``error`` naming both fields unless k1 k2 = 4 (to 1e-9)."""
    if abs(k1 * k2 - K1_K2) > 1e-9:
        raise error(
            f"{names[0]} * {names[1]} must equal 4 (docs/math.md section 2), got "
            f"{k1:g} * {k2:g} = {k1 * k2:g}"
        )

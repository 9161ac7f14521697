"""The rules on the gradient-flow-approximation law's parameters (docs/math.md section 2): the
oscillation gains satisfy k1 k2 = 4, and the law meets the robot's limits by clipping or, in
continuous mode, by time scaling. One definition, used by the law, the simulator, the V file,
the robot node and the command line."""

from __future__ import annotations

from .errors import InputError

K1_K2 = 4.0
SATURATIONS = ("clip", "time_scale")  # time_scale needs the continuous mode


def check_softening(value, name: str = "softening", error: type = InputError) -> float:
    """The oscillation amplitude's softening delta (docs/math.md section 2, "Softened amplitude"):
    a finite number >= 0 (0: the published amplitude)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 <= value < float("inf")):
        raise error(f"{name} must be a finite number >= 0 (0: the published amplitude), got {value!r}")
    return float(value)


def check_estimator_gain(value, name: str = "estimator_gain", error: type = InputError, off: str = "") -> float:
    """The pose estimate's gain g (docs/math.md section 2, "The pose estimate"): a number in (0, 1]
    (1: trust every pose); ``off`` says how "no estimator" is written where the value is read."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value <= 1):
        raise error(f"{name} must be a number in (0, 1] (1: trust every pose{off}), got {value!r}")
    return float(value)


def check_k1_k2(k1: float, k2: float, names: tuple[str, str] = ("k1", "k2"), error: type = InputError) -> None:
    """Raise ``error`` naming both fields unless k1 k2 = 4 (to 1e-9)."""
    if abs(k1 * k2 - K1_K2) > 1e-9:
        raise error(
            f"{names[0]} * {names[1]} must equal 4 (docs/math.md section 2), got "
            f"{k1:g} * {k2:g} = {k1 * k2:g}"
        )

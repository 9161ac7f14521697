"""The one range check of lyapopt's boundary: a number in an interval, or an error that names the
field, the allowed range and the value. Flags, V files, robot profiles, node parameters and
simulator settings all use it, each with its own error type and field naming."""

from __future__ import annotations

import math
import numbers
from typing import Any

from .errors import InputError


def allowed(lo: float = -math.inf, hi: float = math.inf, open_lo: bool = False) -> str:
    """The range in words: "a finite number", "a finite number > 0", "in [1, 10000]"."""
    if math.isinf(hi):
        if math.isinf(lo):
            return "a finite number"
        return f"a finite number {'>' if open_lo else '>='} {lo:g}"
    return f"in {'(' if open_lo else '['}{lo:g}, {hi:g}]"


def number_in(
    value: Any,
    name: str,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    open_lo: bool = False,
    unit: str = "",
    error: type[Exception] = InputError,
) -> float:
    """``value`` as a float if it is a finite real number (not a bool) in the range; else
    ``error("<name> must be <allowed> <unit>, got <value>")``."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if ok and (lo < value if open_lo else lo <= value) and value <= hi:
        return float(value)
    unit_text = f" {unit}" if unit else ""
    raise error(f"{name} must be {allowed(lo, hi, open_lo)}{unit_text}, got {value!r}")

"""The state domain X: an axis-aligned box in R^n (docs/math.md section 3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError


@dataclass(frozen=True)
class Box:
    """X = [lo_1, hi_1] x ... x [lo_n, hi_n] with lo_i < hi_i."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.lo) != len(self.hi) or not self.lo:
            raise InputError(
                f"domain: lo and hi need the same positive length, got {len(self.lo)} and {len(self.hi)}"
            )
        for i, (a, b) in enumerate(zip(self.lo, self.hi)):
            if not (np.isfinite(a) and np.isfinite(b)):
                raise InputError(f"domain: axis {i + 1} bounds must be finite, got [{a}, {b}]")
            if not a < b:
                raise InputError(f"domain: axis {i + 1} is empty or inverted, got [{a}, {b}]; need lo < hi")
        object.__setattr__(self, "lo", tuple(float(a) for a in self.lo))
        object.__setattr__(self, "hi", tuple(float(b) for b in self.hi))

    @classmethod
    def cube(cls, half_width: float = 1.0, n: int = 3) -> Box:
        return cls((-half_width,) * n, (half_width,) * n)

    @property
    def n(self) -> int:
        return len(self.lo)

    @property
    def volume(self) -> float:
        return float(np.prod(np.subtract(self.hi, self.lo)))

    def as_lists(self) -> list[list[float]]:
        return [[a, b] for a, b in zip(self.lo, self.hi)]


PUBLISHED_DOMAIN = Box.cube(1.0, 3)

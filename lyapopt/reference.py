"""The published reference table of docs/math.md section 3 (X = [-1,1]^3, U = R^2, q = 2)."""

from typing import NamedTuple


class TableRow(NamedTuple):
    c1: float
    c2: float
    c3: float
    published: float  # the paper's value, 4 decimals
    converged: float  # the integral to 10 digits (docs/math.md)


PUBLISHED_TABLE: tuple[TableRow, ...] = (
    TableRow(1.0, 1.0, 1.0, 0.3333, 1.0 / 3.0),
    TableRow(2.0, 1.0, 1.0, 0.3056, 0.3056330046),
    TableRow(0.5, 1.0, 1.0, 0.3658, 0.3658334380),
    TableRow(1.0, 2.0, 1.0, 0.4716, 0.4716108270),
    TableRow(1.0, 0.5, 1.0, 0.2123, 0.2122939593),
    TableRow(1.0, 1.0, 2.0, 0.2228, 0.2227561685),
    TableRow(1.0, 1.0, 0.5, 0.4219, 0.4218726027),
)

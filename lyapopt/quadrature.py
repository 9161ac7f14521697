"""Quadrature rules for the mean of a function over a box X (docs/math.md section 3).

Every rule yields a *primary* node set, whose mean is reported, and a way to estimate its error:
- tensor rules (Gauss-Legendre, midpoint grid) also give a *reference* rule of half the order;
  the error estimate is |Q_primary - Q_reference|, which over-estimates the primary rule's error
  once both are in their convergent regime (the reference is the worse of the two);
- random rules (Monte Carlo, scrambled Sobol) are split into independent replicate groups; the
  estimate is the standard error of the mean (per point for Monte Carlo, over the independently
  scrambled groups for Sobol, i.e. randomised quasi-Monte Carlo).

Weights are normalised so that they sum to 1: the rules compute (1 / mu(X)) * integral.

Memory: before a rule's nodes are built for a domain, and before J is evaluated with it,
:func:`check_memory` estimates the memory the nodes and the evaluation need and raises
:class:`lyapopt.errors.ResourceError` when the estimate exceeds :func:`memory_limit` (a quarter of
the machine's memory), instead of letting the kernel kill the process or NumPy fail half-way.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .domain import Box
from .errors import InputError, ResourceError
from .resources import GIB, memory_limit

POINTS_PER_STEP = 2**18  # (point, candidate) pairs evaluated by one lax.map step: bounds memory


class TensorNodes(NamedTuple):
    """A tensor-product rule: one (nodes, weights) pair per axis, weights of each axis sum to 1."""

    nodes: tuple[np.ndarray, ...]
    weights: tuple[np.ndarray, ...]

    @property
    def size(self) -> int:
        return int(np.prod([len(w) for w in self.weights]))


class PointNodes(NamedTuple):
    """Scattered points in replicate groups: points (groups, per_group, n), weights (groups, per_group).

    The weights of each group sum to 1; groups are independent samples of the same rule.
    """

    points: np.ndarray
    weights: np.ndarray

    @property
    def size(self) -> int:
        return int(self.weights.size)


@functools.lru_cache(maxsize=64)
def _leggauss(n: int) -> tuple[np.ndarray, np.ndarray]:
    t, w = np.polynomial.legendre.leggauss(n)
    t.flags.writeable = False
    w.flags.writeable = False
    return t, w


def gauss_legendre_interval(n: int, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """n-point Gauss-Legendre nodes on [lo, hi] with weights summing to (hi - lo)."""
    t, w = _leggauss(int(n))
    half = 0.5 * (hi - lo)
    return lo + half * (t + 1.0), half * w


def _split_axis(n: int, lo: float, hi: float, at: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre on [lo, hi], split at ``at`` when it is interior.

    The n nodes are shared between the two pieces in proportion to their lengths (at least one
    each), so the origin, where the admissibility integrand is discontinuous, is a cell vertex
    and never a node.
    """
    if at is None or not lo < at < hi:
        x, w = gauss_legendre_interval(n, lo, hi)
    else:
        n_left = int(np.clip(round(n * (at - lo) / (hi - lo)), 1, n - 1))
        xl, wl = gauss_legendre_interval(n_left, lo, at)
        xr, wr = gauss_legendre_interval(n - n_left, at, hi)
        x, w = np.concatenate([xl, xr]), np.concatenate([wl, wr])
    return x, w / w.sum()


class TensorRule:
    """A tensor-product rule (n nodes per axis): its mean is the primary rule's, its error
    |Q_primary - Q_reference| with the reference of n // 2 nodes per axis (module docstring)."""

    n: int
    differentiable = True  # a fixed node set: the optimiser can train on it
    _companion = False  # its 1-D nodes come from NumPy's n x n companion matrix

    def primary(self, domain: Box) -> TensorNodes:
        check_memory(self, domain.n)
        return self._axes(domain, self.n)

    def reference(self, domain: Box) -> TensorNodes:
        check_memory(self, domain.n)
        return self._axes(domain, self.n // 2)

    def size(self, n: int) -> int:
        """Integrand evaluations of the primary rule on an n-dimensional box."""
        return int(self.n) ** n

    def value_and_error(
        self, domain: Box, mean: Callable[[TensorNodes], np.ndarray], group_sums: Callable | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(Q_primary, |Q_primary - Q_reference|) per candidate; ``mean(nodes)`` is the weighted mean
        of every candidate's integrand over a tensor node set (``group_sums`` is the random rules')."""
        value = mean(self.primary(domain))
        return value, np.abs(value - mean(self.reference(domain)))

    def chunk(self, domain: Box) -> int:
        """Candidates per compiled call: one lax.map step near POINTS_PER_STEP points.

        Measured on 2 CPU cores (64^3 Gauss-Legendre): 64 candidates per call run ~2.5x faster per
        point than 1024, whose (candidates x plane) arrays no longer stay in cache."""
        plane = int(self.n) ** (domain.n - 1)
        return int(np.clip(POINTS_PER_STEP // plane, 1, 256))

    def memory_estimate(self, n: int, candidates: int = 1, differentiated: bool = False) -> float:
        """Bytes on an n-dimensional box (:func:`memory_estimate`): the 1-D nodes (with the
        companion matrix and its eigenvalue copy where the rule has one), the plane of the first
        n - 1 axes (meshgrids, stacked points, weights), and one step of max(plane x candidates,
        POINTS_PER_STEP) pairs of BYTES_PER_PAIR (all pairs when differentiated)."""
        per_axis = float(self.n)
        plane = per_axis ** (n - 1)
        nodes = 2 * per_axis * per_axis * BYTES_PER_FLOAT if self._companion else 0.0
        nodes += (3 * (n - 1) + 2) * plane * BYTES_PER_FLOAT
        if differentiated:
            pairs = plane * per_axis * candidates
        else:
            pairs = min(max(plane * candidates, POINTS_PER_STEP), plane * per_axis * candidates)
        return nodes + pairs * BYTES_PER_PAIR


class RandomRule:
    """Scattered points in independent replicate groups (module docstring): the error is a
    standard error, of the points (Monte Carlo) or of the groups (Sobol)."""

    n: int
    seed: int
    groups: int
    differentiable = False  # its nodes are a sample: the optimiser trains on a tensor rule

    def size(self, n: int) -> int:
        """Integrand evaluations on an n-dimensional box."""
        return int(self.n)

    def value_and_error(
        self, domain: Box, mean: Callable | None, group_sums: Callable[[PointNodes], np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """(mean, standard error) per candidate; ``group_sums(points)`` gives, per candidate and
        group, the sums (sum w f, sum w, sum w f^2) over the group's points where f is finite
        (``mean`` is the tensor rules')."""
        pn = self.points(domain)
        return self._from_sums(np.asarray(group_sums(pn)), pn)

    def chunk(self, domain: Box) -> int:
        """Candidates per compiled call."""
        return 64

    def memory_estimate(self, n: int, candidates: int = 1, differentiated: bool = False) -> float:
        """Bytes on an n-dimensional box (:func:`memory_estimate`): the points and weights (four
        copies: drawn, scaled, on the device, padded) and one step of POINTS_PER_STEP pairs (all
        pairs when differentiated)."""
        points = float(self.n)
        nodes = 4 * points * (n + 1) * BYTES_PER_FLOAT
        pairs = points * candidates if differentiated else min(points * candidates, POINTS_PER_STEP)
        return nodes + pairs * BYTES_PER_PAIR


@dataclass(frozen=True)
class GaussLegendre(TensorRule):
    """Tensor Gauss-Legendre with n nodes per axis, split at ``split_at`` (default: the origin).

    Reference rule: the same with n // 2 nodes per axis.
    """

    n: int = 64
    split_at: tuple[float, ...] | None = None  # None: the origin
    split: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.n, (int, np.integer)) or self.n < 4:
            raise InputError(f"rule gauss:N needs an integer N >= 4 (nodes per axis), got {self.n}")

    def _axes(self, domain: Box, n: int) -> TensorNodes:
        at = self.split_at if self.split_at is not None else (0.0,) * domain.n
        pieces = [
            _split_axis(n, lo, hi, a if self.split else None) for lo, hi, a in zip(domain.lo, domain.hi, at)
        ]
        return TensorNodes(tuple(p[0] for p in pieces), tuple(p[1] for p in pieces))

    _companion = True

    def describe(self) -> str:
        return f"gauss:{self.n}"


@dataclass(frozen=True)
class MidpointGrid(TensorRule):
    """Uniform midpoint grid with n cells per axis; reference rule: n // 2 cells per axis."""

    n: int = 101

    def __post_init__(self) -> None:
        if not isinstance(self.n, (int, np.integer)) or self.n < 2:
            raise InputError(f"rule grid:N needs an integer N >= 2 (cells per axis), got {self.n}")

    @staticmethod
    def _axes(domain: Box, n: int) -> TensorNodes:
        nodes, weights = [], []
        for lo, hi in zip(domain.lo, domain.hi):
            h = (hi - lo) / n
            nodes.append(lo + h * (np.arange(n) + 0.5))
            weights.append(np.full(n, 1.0 / n))
        return TensorNodes(tuple(nodes), tuple(weights))

    def describe(self) -> str:
        return f"grid:{self.n}"


@dataclass(frozen=True)
class MonteCarlo(RandomRule):
    """n independent uniform points; error estimate: the sample standard error of the mean."""

    n: int = 2**18
    seed: int = 0
    groups: int = 8

    def __post_init__(self) -> None:
        if not isinstance(self.n, (int, np.integer)) or self.n < 16:
            raise InputError(f"rule mc:N needs an integer N >= 16 (points), got {self.n}")

    def points(self, domain: Box) -> PointNodes:
        check_memory(self, domain.n)
        rng = np.random.default_rng(self.seed)
        per = -(-self.n // self.groups)
        u = rng.random((self.groups, per, domain.n))
        w = np.zeros((self.groups, per))
        w.reshape(-1)[: self.n] = 1.0
        w /= w.sum(axis=1, keepdims=True)
        return PointNodes(_scale(u, domain), w)

    @staticmethod
    def _from_sums(sums: np.ndarray, pn: PointNodes) -> tuple[np.ndarray, np.ndarray]:
        s1, s0, s2 = sums[..., 0].sum(1), sums[..., 1].sum(1), sums[..., 2].sum(1)
        value, second = s1 / s0, s2 / s0
        n_valid = s0 / pn.weights.shape[0] * pn.size  # the finite points
        var = np.maximum(second - value**2, 0.0) * n_valid / np.maximum(n_valid - 1.0, 1.0)
        return value, np.sqrt(var / n_valid)

    def describe(self) -> str:
        return f"mc:{self.n}"


@dataclass(frozen=True)
class Sobol(RandomRule):
    """Scrambled Sobol points in ``groups`` independent scrambles of n / groups points each.

    Error estimate: standard error over the groups (randomised quasi-Monte Carlo).
    n must be a power of two and at least 16 * groups, so that each group keeps the balance
    properties of a Sobol sequence.
    """

    n: int = 2**18
    seed: int = 0
    groups: int = 8

    def __post_init__(self) -> None:
        n = self.n
        ok = isinstance(n, (int, np.integer)) and n >= 16 * self.groups and (n & (n - 1)) == 0
        if not ok:
            raise InputError(f"rule sobol:N needs N a power of two >= {16 * self.groups}, got {self.n}")

    def points(self, domain: Box) -> PointNodes:
        from scipy.stats import qmc

        check_memory(self, domain.n)
        per = self.n // self.groups
        seeds = np.random.SeedSequence(self.seed).spawn(self.groups)
        groups = [
            qmc.Sobol(d=domain.n, scramble=True, seed=np.random.default_rng(s)).random_base2(
                int(np.log2(per))
            )
            for s in seeds
        ]
        u = np.stack(groups)
        return PointNodes(_scale(u, domain), np.full((self.groups, per), 1.0 / per))

    @staticmethod
    def _from_sums(sums: np.ndarray, pn: PointNodes) -> tuple[np.ndarray, np.ndarray]:
        means = sums[..., 0] / sums[..., 1]  # (C, G): each scramble's mean
        return means.mean(1), means.std(1, ddof=1) / math.sqrt(pn.weights.shape[0])

    def describe(self) -> str:
        return f"sobol:{self.n}"


def _scale(u: np.ndarray, domain: Box) -> np.ndarray:
    lo, hi = np.asarray(domain.lo), np.asarray(domain.hi)
    return lo + (hi - lo) * u


Rule = TensorRule | RandomRule


BYTES_PER_PAIR = 1024  # evaluation memory per (point, candidate) pair in a step: XLA's memory
# analysis of _batch_tensor/_batch_points measured 90-930 B (diag unbounded .. sosnet diffdrive)
BYTES_PER_FLOAT = 8


def memory_estimate(rule: Rule, n: int, candidates: int = 1, differentiated: bool = False) -> float:
    """Bytes that ``rule`` needs on an ``n``-dimensional box: its nodes and weights, and the
    evaluation of J for ``candidates`` candidates per compiled call, as
    :mod:`lyapopt.functional` batches it (each rule's ``memory_estimate``). ``differentiated``
    (the optimiser's training rule): reverse mode keeps every pair of the rule alive for the
    backward pass, so all points x candidates count."""
    return rule.memory_estimate(n, max(1, int(candidates)), differentiated)


def check_memory(rule: Rule, n: int, candidates: int = 1, differentiated: bool = False) -> None:
    """Raise :class:`lyapopt.errors.ResourceError` when :func:`memory_estimate` exceeds
    :func:`memory_limit`; the message gives the rule, its point count, the estimate and the limit."""
    need = memory_estimate(rule, n, candidates, differentiated)
    limit, why = memory_limit()
    if need <= limit:
        return
    points = float(rule.size(n))
    per = f" x {candidates} candidates" if candidates > 1 else ""
    raise ResourceError(
        f"rule {rule.describe()}: {points:.3g} quadrature points on {n} axes{per} need about "
        f"{need / GIB:.3g} GiB; the limit is {limit / GIB:.3g} GiB ({why}): choose a smaller N"
    )


def parse_rule(text: str, seed: int = 0) -> Rule:
    """Parse ``gauss:N``, ``grid:N``, ``mc:N`` or ``sobol:N`` (the CLI's --rule)."""
    kinds = {"gauss": GaussLegendre, "grid": MidpointGrid, "mc": MonteCarlo, "sobol": Sobol}
    name, sep, count = text.partition(":")
    if name not in kinds or not sep:
        raise InputError(f"--rule: expected one of gauss:N, grid:N, mc:N, sobol:N, got {text!r}")
    try:
        n = int(count)
    except ValueError:
        raise InputError(f"--rule {text!r}: N must be an integer, got {count!r}") from None
    if issubclass(kinds[name], RandomRule):
        return kinds[name](n, seed=seed)
    return kinds[name](n)

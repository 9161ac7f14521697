"""The search space of ``lyapopt tune``: V (a full quadratic, or the lateral family) together
with the controller gains.

A point z of the space (shape (D,), D = 9; 10 with ``lateral``) holds

    z = (s1, s2, s3, r1, r2, r3, log gamma, log k1, log eps)

and decodes to V = x^T P x with P = R diag(l) R^T (the ``quadratic`` family), l_i = exp(s_i - max s),
so that the largest eigenvalue of P is 1 (docs/math.md section 4: J and the closed loop see V only
through gamma V, so the scale of V is fixed and gamma carries it); each s_i lies in an interval of
width log kappa_max, so the eigenvalue ratio of P never exceeds kappa_max (the regularity
constraint of section 4). The gains are gamma, k1 and k2 = 4 / k1 (k1 k2 = 4, section 2) and
omega = 2 pi / eps, with eps rounded to the grid the closed loop needs: a whole number of
``block`` controller periods in sampling mode (a(x) is refreshed at block starts), a whole number of
controller periods in continuous mode.

With ``lateral`` the space searches the ``lateral`` family, V = x^T P x + c e^2 with e the offset
across the heading (docs/math.md section 4), and z gains a tenth coordinate, log f with f in
[1e-3, 1]: c = f (kappa_max l_min - 1), the largest c at which the ratio max V / ||x||^2 over
min V / ||x||^2, at most (1 + c) / l_min, stays within kappa_max. So the regularity constraint holds
by construction for this family too, up to the floor of 1e-9 on the factor where l_min sits on its
own bound 1 / kappa_max (then kappa may exceed kappa_max by 1e-9 relative, within the measured
constraint's tolerance).

The sos family. With ``quartic`` the space searches the ``sos`` family of degree 2 (docs/math.md
section 4), V = m(x)^T (L L^T + eps I) m(x) over the monomials m of degree 1 and 2, in a small
parameterisation CMA-ES can search: L = blockdiag(R diag(sqrt l), diag(d)), so that V = x^T P x +
sum_k d_k^2 m_k(x)^2 over the six degree-2 monomials (plus eps ||m(x)||^2, eps = 1e-9), and z gains
six coordinates log f_k with f_k in [1e-4, 0.99]: d_k^2 = f_k c_max / 3 with c_max the lateral
family's bound. Since sum_k m_k(x)^2 <= ||x||^4 and ||x||^2 <= 3 on the published X = [-1, 1]^3,
V / ||x||^2 lies between l_min and 1 + f c_max, so kappa stays within kappa_max on X by
construction (f below 1 leaves room for eps). Being block-diagonal, L gives V no cubic terms:
this parameterisation cannot hold the lateral term's coupling of position and heading (c e^2, e =
x2 cos x3 - x1 sin x3, holds -2 c x1 x2 x3 to third order).

The optimiser works on u in [0, 1]^D, the box of z mapped affinely (``to_unit`` / ``from_unit``), so
that one step size suits every coordinate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from lyapopt.defaults import TUNE_KAPPA_MAX
from lyapopt.errors import InputError

from ..controller import Mode, named

NAMES = ("s1", "s2", "s3", "r1", "r2", "r3", "log_gamma", "log_k1", "log_eps")
LATERAL_NAME = "log_lateral_fraction"
LATERAL_FRACTION = (1e-3, 1.0)  # f: c as a fraction of the largest c within kappa_max
# ``quartic``: the weights d_k^2 of the six squared degree-2 monomials of the sos family, each as a
# fraction of the largest within kappa_max on X (module docstring, "The sos family")
QUARTIC_NAMES = tuple(f"log_quartic_fraction_{k + 1}" for k in range(6))
QUARTIC_FRACTION = (1e-4, 0.99)  # below 1: the family's own eps (SOS_TUNE_EPS) keeps within kappa_max
SOS_TUNE_EPS = 1e-9  # the sos family's eps ||m(x)||^2, negligible beside x^T P x
QUARTIC_RADIUS_SQ = 3.0  # max ||x||^2 on the published X = [-1, 1]^3, where kappa is measured


class Configs(NamedTuple):
    """A batch of C closed-loop configurations; every array has shape (C,)."""

    v_params: dict[str, np.ndarray]  # the family's: l1, l2, l3, r1, r2, r3 (and c: ``lateral``)
    gamma: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    omega: np.ndarray  # rad/s
    eps: np.ndarray  # s, 2 pi / omega


class UnitBox:
    """The map between a space's box ``bounds()`` (D, 2) and the unit cube CMA-ES searches."""

    def to_unit(self, z: np.ndarray) -> np.ndarray:
        b = self.bounds()
        return (np.asarray(z, float) - b[:, 0]) / (b[:, 1] - b[:, 0])

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        b = self.bounds()
        return b[:, 0] + np.clip(np.asarray(u, float), 0.0, 1.0) * (b[:, 1] - b[:, 0])


@dataclass(frozen=True)
class Space(UnitBox):
    """Bounds of the search and the controller-period grid (s, rad/s, dimensionless)."""

    kappa_max: float | None = None  # None: lyapopt.defaults.TUNE_KAPPA_MAX of the family searched
    dt_ctrl: float = 0.002  # s, the controller period the robot node runs
    block: int = 5  # controller updates per refresh of a(x) in sampling mode
    gamma: tuple[float, float] = (0.01, 100.0)
    k1: tuple[float, float] = (0.1, 10.0)
    eps: tuple[float, float] = (0.02, 5.0)  # s
    lateral: bool = False  # search the lateral family (a tenth coordinate; module docstring)
    quartic: bool = False  # search the sos family of degree 2 (six more coordinates; module docstring)

    def __post_init__(self) -> None:
        if self.lateral and self.quartic:
            raise InputError("a space searches the lateral family or the sos family, not both")
        if self.kappa_max is None:
            object.__setattr__(self, "kappa_max", TUNE_KAPPA_MAX[self.family.name])
        if not (math.isfinite(self.kappa_max) and self.kappa_max > 1):
            raise InputError(f"kappa_max must be a finite number > 1, got {self.kappa_max}")
        for name in ("gamma", "k1", "eps"):
            lo, hi = getattr(self, name)
            if not (0 < lo < hi and math.isfinite(hi)):
                raise InputError(f"{name} range must satisfy 0 < lo < hi < inf, got ({lo}, {hi})")
        if self.eps[1] < self.dt_ctrl * self.block:
            raise InputError(f"eps range ends below one block ({self.dt_ctrl * self.block:g} s)")

    @property
    def names(self) -> tuple[str, ...]:
        return NAMES + ((LATERAL_NAME,) if self.lateral else ()) + (QUARTIC_NAMES if self.quartic else ())

    @property
    def dim(self) -> int:
        return len(self.names)

    @property
    def family(self):
        """The candidate family the points decode to (``quadratic``, ``lateral`` or ``sos``)."""
        return decoded_family({"c": None} if self.lateral else {"L": None} if self.quartic else {})

    def bounds(self) -> np.ndarray:
        """Lower and upper bounds of z, shape (D, 2)."""
        half = 0.5 * math.log(self.kappa_max)
        rows = [(-half, half)] * 3 + [(-math.pi, math.pi)] * 3
        rows += [tuple(math.log(v) for v in getattr(self, name)) for name in ("gamma", "k1", "eps")]
        if self.lateral:
            rows.append(tuple(math.log(v) for v in LATERAL_FRACTION))
        if self.quartic:
            rows += [tuple(math.log(v) for v in QUARTIC_FRACTION)] * len(QUARTIC_NAMES)
        return np.array(rows, dtype=float)

    def eps_grid(self, mode: Mode | str) -> float:
        """The quantum of eps (s): ``block`` controller periods in sampling mode, one otherwise."""
        return self.dt_ctrl * (self.block if named(Mode, mode, "mode") is Mode.SAMPLING else 1)

    def decode(self, z: np.ndarray, mode: Mode | str) -> Configs:
        """Configurations of the points z, shape (C, D) (see the module docstring)."""
        v_params, gamma, k1, eps = decode_unrounded(np.atleast_2d(np.asarray(z, float)), self.kappa_max)
        eps = quantise_eps(eps, self.eps_grid(mode))
        return Configs(v_params, gamma, k1, 4.0 / k1, 2 * np.pi / eps, eps)

    def evaluate(self, objective, configs: Configs, mode: Mode | str, horizon: float | None = None):
        """The objective's evaluation of configurations of this space (``objective.evaluate``;
        a peer's space evaluates its law: ``peers.LawSpace``)."""
        from .objective import evaluate

        return evaluate(objective, configs, mode, horizon)

    def encode(
        self,
        *,
        gamma: float,
        k1: float,
        eps: float,
        eigenvalues=(1.0, 1.0, 1.0),
        rotation=(0, 0, 0),
        lateral_fraction: float = 0.02,
        quartic_fraction=QUARTIC_FRACTION[0],
    ):
        """The point z of given gains and V = R diag(eigenvalues) R^T (eigenvalues normalised);
        with ``lateral``, c = lateral_fraction times its largest value; with ``quartic``, each
        quartic weight ``quartic_fraction`` (a number or six) of its largest (module docstring)."""
        lam = np.log(np.asarray(eigenvalues, float))
        s = lam - 0.5 * (lam.max() + lam.min())
        tail = [math.log(lateral_fraction)] if self.lateral else []
        if self.quartic:
            tail = list(np.log(np.broadcast_to(np.asarray(quartic_fraction, float), (len(QUARTIC_NAMES),))))
        return np.concatenate([s, np.asarray(rotation, float), np.log([gamma, k1, eps]), tail])


def decoded_family(v_params) -> object:
    """The family of parameters that ``decode`` gave: ``lateral`` where they hold c, ``sos`` of
    degree 2 where they hold L, else ``quadratic`` (the one rule ``evaluate`` and the report also
    follow)."""
    from lyapopt.candidates import LATERAL, QUADRATIC, get_family

    if "L" in v_params:
        return get_family("sos", degree=2)
    return LATERAL if "c" in v_params else QUADRATIC


def lateral_c_max(lam_min, kappa_max: float, xp=np):
    """The largest c of the lateral family whose bound (1 + c) / l_min stays within kappa_max,
    P's largest eigenvalue being 1. l_min >= 1 / kappa_max, so it is >= 0; floored so that c stays
    > 0 (the family's domain) where l_min sits on its bound."""
    return xp.maximum(kappa_max * lam_min - 1.0, 1e-9)


def lateral_fraction(c: float, eigenvalues, kappa_max: float) -> float:
    """f with c = f lateral_c_max(l_min): the coordinate ``encode`` takes for a given c (eigenvalues
    normalised to a largest of 1)."""
    lam = np.asarray(eigenvalues, float)
    return float(c / lateral_c_max(lam.min() / lam.max(), kappa_max))


def decode_unrounded(z, kappa_max: float, xp=np) -> tuple[dict, object, object, object]:
    """(V's parameters, gamma, k1, eps) of points z, shape (..., D), eps not yet on its grid; a
    tenth coordinate (``Space.lateral``) adds the lateral family's c. ``xp=jax.numpy`` for the
    differentiable decoding of ``controllers.tune.gradient``."""
    s = z[..., :3]
    lam = xp.exp(s - xp.max(s, axis=-1, keepdims=True))
    v_params = {f"l{i + 1}": lam[..., i] for i in range(3)} | {f"r{i + 1}": xp.array(z[..., 3 + i]) for i in range(3)}
    if z.shape[-1] == len(NAMES) + 1:
        v_params["c"] = xp.exp(z[..., 9]) * lateral_c_max(xp.min(lam, axis=-1), kappa_max, xp)
    elif z.shape[-1] == len(NAMES) + len(QUARTIC_NAMES):
        v_params = sos_params(lam, z[..., 3:6], xp.exp(z[..., 9:]), kappa_max, xp)
    return v_params, xp.exp(z[..., 6]), xp.exp(z[..., 7]), xp.exp(z[..., 8])


def sos_params(lam, r, fractions, kappa_max: float, xp=np) -> dict:
    """The sos family's parameters (degree 2, n = 3) of eigenvalues lam (..., 3) (largest 1),
    rotation vectors r (..., 3) and quartic fractions (..., 6): L = blockdiag(R diag(sqrt lam),
    diag(d)) with d_k^2 = f_k c_max / QUARTIC_RADIUS_SQ, so that V = x^T P x + sum_k d_k^2 m_k(x)^2
    (+ SOS_TUNE_EPS ||m(x)||^2) keeps kappa within kappa_max on X (module docstring)."""
    import jax

    from lyapopt.candidates.quadratic import rotation

    lead = lam.shape[:-1]
    rot = jax.vmap(rotation)(xp.reshape(xp.asarray(r), (-1, 3)))
    rot = xp.reshape(xp.asarray(rot), lead + (3, 3))
    c_max = lateral_c_max(xp.min(lam, axis=-1), kappa_max, xp)
    d = xp.sqrt(fractions * c_max[..., None] / QUARTIC_RADIUS_SQ)
    upper = rot * xp.sqrt(lam)[..., None, :]
    zeros = xp.zeros(lead + (3, 6))
    L = xp.concatenate(
        [xp.concatenate([upper, zeros], axis=-1), xp.concatenate([xp.swapaxes(zeros, -1, -2), d[..., :, None] * xp.eye(6)], axis=-1)],
        axis=-2,
    )
    return {"L": L, "eps": xp.full(lead, SOS_TUNE_EPS)}


def quantise_eps(eps: np.ndarray, grid: float) -> np.ndarray:
    """eps rounded to a whole number (at least one) of ``grid`` seconds."""
    n = np.maximum(np.round(np.asarray(eps, float) / grid), 1.0)
    return n * grid

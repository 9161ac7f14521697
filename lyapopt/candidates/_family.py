"""Candidate families: V(params, x) with parameters as a pytree (a dict of arrays)."""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import jax
import numpy as np

from ..errors import InputError

Params = dict[str, Any]


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of a family: its name, shape and domain.

    ``positive`` parameters must be > 0 (the optimiser works on their logarithm); the others are
    free real numbers. ``shape`` is () for the scalars the CLI can set with --param.
    """

    name: str
    shape: tuple[int, ...] = ()
    positive: bool = False
    description: str = ""

    def allowed(self) -> str:
        return "a finite number > 0" if self.positive else "a finite real number"


@dataclass(frozen=True, eq=False)
class Family:
    """A parameterised family of positive-definite candidates V(params, x), x of shape (n,).

    Families hash by identity, so ``V`` can be a static argument of jitted code.
    ``matrix(params)``, when given, returns the symmetric P with V(x) = x^T P x.

    How the optimiser searches the family is a property of the family, never of its name
    (docs/math.md section 4): ``eigenvalues`` names the parameters that are P's eigenvalues, whose
    ratio the search bounds by construction; ``ratio_root`` names a parameter a whose square is
    the eigenvalue ratio (V_alpha); ``from_quadratic(P)`` gives parameters whose V is close to
    x^T P x (a warm start from the quadratic search); ``search_starts`` is the default batch of
    starts. A family with none of these is searched in log coordinates under a penalty.
    """

    name: str
    V: Callable[[Params, jax.Array], jax.Array]
    specs: tuple[ParamSpec, ...]
    n: int = 3
    description: str = ""
    matrix: Callable[[Params], jax.Array] | None = None
    example: Mapping[str, Any] = field(default_factory=dict)
    options: Mapping[str, Any] = field(default_factory=dict)  # construction options (e.g. degree)
    scale: Callable[[Params, Any], Params] | None = None  # params of c * V, for normalisation
    eigenvalues: tuple[str, ...] = ()
    ratio_root: str | None = None
    from_quadratic: Callable[[np.ndarray], Params] | None = None
    search_starts: int = 16

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.specs)

    def spec(self, name: str) -> ParamSpec:
        for s in self.specs:
            if s.name == name:
                return s
        raise InputError(
            f"family {self.name}: unknown parameter {name!r}; allowed: {', '.join(self.param_names)}"
        )

    def validate(self, params: Mapping[str, Any], batched: bool = False) -> Params:
        """Check names, shapes, finiteness and positivity; return a dict of float arrays.

        With ``batched`` every leaf carries a leading candidate axis. Errors name the parameter,
        the offending value and the allowed range.
        """
        unknown = sorted(set(params) - set(self.param_names))
        if unknown:
            raise InputError(
                f"family {self.name}: unknown parameter {unknown[0]!r}; "
                f"allowed: {', '.join(self.param_names)}"
            )
        missing = [n for n in self.param_names if n not in params]
        if missing:
            raise InputError(f"family {self.name}: missing parameter {missing[0]!r}")
        out: Params = {}
        for s in self.specs:
            try:
                a = np.asarray(params[s.name], dtype=float)
            except (TypeError, ValueError):
                raise InputError(
                    f"family {self.name}: parameter {s.name} must be numeric, got {params[s.name]!r}"
                ) from None
            shape = a.shape[1:] if batched else a.shape
            if tuple(shape) != tuple(s.shape):
                raise InputError(
                    f"family {self.name}: parameter {s.name} must have shape {s.shape}, got {tuple(shape)}"
                )
            bad = ~np.isfinite(a) | ((a <= 0) if s.positive else False)
            if np.any(bad):
                value = a[bad].flat[0]
                raise InputError(
                    f"family {self.name}: parameter {s.name} = {value:g} is not allowed; "
                    f"it must be {s.allowed()}"
                )
            out[s.name] = a
        return out


def check_dimension(family: str, n: Any, lo: int = 1) -> int:
    """The state dimension option n of a family that follows the system's dimension: an integer in lo..16."""
    if not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and lo <= n <= 16):
        raise InputError(f"{family}: the state dimension n must be an integer in {lo}..16, got {n!r}")
    return int(n)


FAMILIES: dict[str, Family] = {}
FACTORIES: dict[str, Callable[..., Family]] = {}


def register_family(family: Family, *, replace: bool = False) -> Family:
    """Add a family to the registry used by the CLI and the V file."""
    if family.name in FAMILIES and not replace:
        raise ValueError(f"family {family.name!r} is already registered")
    FAMILIES[family.name] = family
    return family


def register_factory(name: str, factory: Callable[..., Family]) -> None:
    """Register a family that takes construction options (``factory(**options)``)."""
    FACTORIES[name] = factory
    _build.cache_clear()
    register_family(get_family(name), replace=True)


@functools.lru_cache(maxsize=64)
def _build(name: str, options: tuple) -> Family:
    return FACTORIES[name](**dict(options))


def get_family(name: str, **options: Any) -> Family:
    """The family called ``name``, built with ``options`` for families that take them.

    The same name and options always return the same object, so compiled code is reused.
    """
    if name in FACTORIES:
        defaults = {
            k: v.default
            for k, v in inspect.signature(FACTORIES[name]).parameters.items()
            if v.default is not inspect.Parameter.empty
        }
        try:
            return _build(name, tuple(sorted({**defaults, **options}.items())))
        except TypeError as exc:
            raise InputError(f"family {name}: bad options {options}: {exc}") from None
    if name not in FAMILIES:
        raise InputError(f"unknown family {name!r}; known: {', '.join(sorted(FAMILIES))}")
    if options:
        raise InputError(f"family {name} takes no options, got {sorted(options)}")
    return FAMILIES[name]


def callable_family(
    name: str,
    V: Callable[[Params, jax.Array], jax.Array],
    specs: tuple[ParamSpec, ...] = (),
    n: int = 3,
    description: str = "user-supplied V",
) -> Family:
    """Wrap a user callable V(params, x) as a family (register it to use it by name)."""
    return Family(name, V, tuple(specs), n, description)

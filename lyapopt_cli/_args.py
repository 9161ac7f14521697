"""Turning the shared problem options into a :class:`lyapopt.problem.Problem`: the system
(``--system``), and the domain, the candidate family and the default rules that follow its
dimension n."""

from __future__ import annotations

import argparse
import inspect

import jax.numpy as jnp

from lyapopt.candidates import FAMILIES, Family, get_family
from lyapopt.candidates._family import FACTORIES
from lyapopt.errors import InputError
from lyapopt.inputs import Unbounded
from lyapopt.problem import Problem
from lyapopt.quadrature import parse_rule
from lyapopt.systems import SYSTEMS, UNICYCLE, ControlAffineSystem, get_system

from ._common import CLIError, parse_domain, parse_inputs, parse_q

PUBLISHED_N = 3  # the defaults' rules (gauss:16, gauss:32, gauss:64) and check grids are sized for 3 states


def add_system_option(p: argparse.ArgumentParser) -> None:
    """--system NAME: the driftless system J_X is computed for (docs/math.md section 1)."""
    p.add_argument(
        "--system",
        default=None,
        help=f"the system: {', '.join(sorted(SYSTEMS))} (default unicycle); --domain, the family's "
        "dimension and the default rules follow its number of states n",
    )


def system_from_args(args: argparse.Namespace) -> ControlAffineSystem:
    """The system of --system (default the unicycle); an unknown name is one line naming the flag."""
    name = getattr(args, "system", None)
    if name is None:
        return UNICYCLE
    try:
        return get_system(name)
    except InputError as exc:
        raise CLIError(f"--system: {exc}") from None


def unicycle_only(system: ControlAffineSystem, flag: str, what: str) -> None:
    """Refuse ``flag`` (one line naming it and the allowed system) for any system but the unicycle."""
    if system is not UNICYCLE:
        raise CLIError(f"{flag}: {what} exists only for --system unicycle, not for --system {system.name}")


def per_axis(count: int, n: int, least: int) -> int:
    """Nodes per axis for n states with about as many points as ``count`` per axis on 3 states
    (count^(3/n), at least ``least``); count itself for n = 3."""
    return count if n == PUBLISHED_N else max(least, round(count ** (PUBLISHED_N / n)))


def scaled_rule(text: str, n: int) -> str:
    """A command's default tensor rule (sized for 3 states) for n states: about as many points."""
    kind, _, count = text.partition(":")
    return text if n == PUBLISHED_N else f"{kind}:{per_axis(int(count), n, 4)}"


def family_for(name: str, system: ControlAffineSystem, flag: str = "--family", **options) -> Family:
    """The family ``name`` on the system's n states: families that take the option n are built
    with it (diag, quadratic, sos, sosnet); a family of fixed dimension must match n."""
    factory = FACTORIES.get(name)
    takes_n = factory is not None and "n" in inspect.signature(factory).parameters
    try:
        family = get_family(name, **options, **({"n": system.n} if takes_n else {}))
    except InputError as exc:
        raise CLIError(f"{flag}: {exc}") from None
    if family.n != system.n:
        allowed = [k for k in sorted(FAMILIES) if k in FACTORIES or FAMILIES[k].n == system.n]
        raise CLIError(
            f"{flag} {name}: a family of {family.n} states, and --system {system.name} has n = {system.n}; "
            f"allowed: {', '.join(allowed)}"
        )
    return family


def problem_from_args(args: argparse.Namespace, default_rule: str) -> Problem:
    """The problem of --system, --domain, --U, --q, --rule (``default_rule``, sized for 3 states,
    scaled to the system's n when --rule is not given), --seed and --dtype."""
    system = system_from_args(args)
    try:
        rule = parse_rule(args.rule or scaled_rule(default_rule, system.n), seed=args.seed)
    except InputError as exc:
        raise CLIError(str(exc)) from None
    domain = parse_domain(args.domain, system.n)
    inputs = parse_inputs(args.inputs)
    if not isinstance(inputs, Unbounded) and system.m != 2:
        raise CLIError(
            f"--U {args.inputs}: bounded input sets are for 2 inputs, and --system {system.name} has "
            f"{system.m}; allowed: unbounded"
        )
    return Problem(
        system=system,
        domain=domain,
        inputs=inputs,
        q=parse_q(args.q),
        rule=rule,
        dtype=jnp.float32 if args.dtype == "float32" else jnp.float64,
    )

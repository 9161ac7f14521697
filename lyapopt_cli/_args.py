"""Turning the shared problem options into a :class:`lyapopt.problem.Problem`."""

from __future__ import annotations

import argparse

import jax.numpy as jnp

from lyapopt.errors import InputError
from lyapopt.problem import Problem
from lyapopt.quadrature import parse_rule

from ._common import CLIError, parse_domain, parse_inputs, parse_q


def problem_from_args(args: argparse.Namespace, default_rule: str) -> Problem:
    try:
        rule = parse_rule(args.rule or default_rule, seed=args.seed)
    except InputError as exc:
        raise CLIError(str(exc)) from None
    return Problem(
        domain=parse_domain(args.domain),
        inputs=parse_inputs(args.inputs),
        q=parse_q(args.q),
        rule=rule,
        dtype=jnp.float32 if args.dtype == "float32" else jnp.float64,
    )

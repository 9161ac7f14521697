"""``lyapopt table``: the published table of docs/math.md section 3, recomputed."""

from __future__ import annotations

import argparse

import numpy as np

from lyapopt.candidates import DIAG
from lyapopt.errors import InputError
from lyapopt.problem import Problem
from lyapopt.quadrature import parse_rule
from lyapopt.reference import PUBLISHED_TABLE

from ._common import CLIError, add_format_options, check_writable, emit, render

DEFAULT_RULE = "gauss:128"


def add_parser(sub) -> None:
    p = sub.add_parser(
        "table",
        help="recompute the published J_X table (X = [-1,1]^3, U = R^2, q = 2)",
        description="Recompute the published table of J_X[V] for V = c1 x1^2 + c2 x2^2 + c3 x3^2 "
        "(docs/math.md section 3) with an error estimate per row.",
    )
    p.add_argument("--rule", default=DEFAULT_RULE, help=f"quadrature rule (default {DEFAULT_RULE})")
    add_format_options(p)


def table_rows(problem: Problem) -> list[dict]:
    params = {
        "c1": np.array([r.c1 for r in PUBLISHED_TABLE]),
        "c2": np.array([r.c2 for r in PUBLISHED_TABLE]),
        "c3": np.array([r.c3 for r in PUBLISHED_TABLE]),
    }
    est = problem.score(DIAG, params)
    return [
        {
            "c1": r.c1,
            "c2": r.c2,
            "c3": r.c3,
            "J": float(j),
            "J_err": float(e),
            "published": r.published,
            "diff": float(j) - r.published,
        }
        for r, j, e in zip(PUBLISHED_TABLE, est.value, est.error)
    ]


def run(args: argparse.Namespace) -> int:
    check_writable(args.out, "--out", args.force)
    try:
        rule = parse_rule(args.rule)
    except InputError as exc:
        raise CLIError(str(exc)) from None
    rows = table_rows(Problem(rule=rule))
    if args.format == "table":
        shown = [dict(r, J=f"{r['J']:.10f}", diff=f"{r['diff']:+.1e}") for r in rows]
        emit(render(shown, "table"), args.out)
    else:
        emit(render(rows, args.format), args.out)
    return 0

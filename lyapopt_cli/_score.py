"""``lyapopt score``: J_X for the Cartesian product of parameter values, as one batch."""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import sys

import numpy as np

from lyapopt import vfile
from lyapopt.candidates import FAMILIES, Family
from lyapopt.defaults import START_SET_HELP
from lyapopt.errors import ResourceError
from lyapopt.jsonsafe import json_safe
from lyapopt.oscillation import SATURATIONS
from lyapopt.resources import memory_limit

from ._args import add_system_option, family_for, problem_from_args, system_from_args, unicycle_only
from ._common import (
    CLIError,
    add_estimator_option,
    add_format_options,
    add_heading_margin_option,
    add_problem_options,
    add_robot_options,
    check_writable,
    emit,
    parse_estimator_gain,
    parse_float,
    parse_floats,
    parse_heading_margin,
    render,
    robot_from_args,
)

DEFAULT_RULE = "gauss:32"


def add_parser(sub) -> None:
    p = sub.add_parser(
        "score",
        help="score candidates of a family by J_X (Cartesian product of --param values)",
        description="Score the Cartesian product of the given parameter values as one batch. "
        "Parameters not given take the family's example value.",
    )
    p.add_argument(
        "--family",
        default="diag",
        help=f"candidate family ({', '.join(sorted(FAMILIES))}); diag, quadratic, sos and sosnet on the "
        "system's n states",
    )
    p.add_argument(
        "--V", dest="vfiles", nargs="+", metavar="FILE", help="score V files (each on its own problem)"
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="values of one parameter; repeat for each parameter",
    )
    p.add_argument("--closed-loop", action="store_true", help="also simulate each candidate in closed loop")
    p.add_argument(
        "--starts",
        default="ring:9",
        help=f"closed loop: the start set, {START_SET_HELP} (default ring:9)",
    )
    p.add_argument(
        "--preset", default="P1", help="closed loop: gains, tolerance and start of this preset (default P1)"
    )
    p.add_argument("--mode", choices=("sampling", "continuous"), default="sampling", help="closed-loop mode")
    p.add_argument("--T", default="60", help="closed loop: horizon, s (default 60)")
    p.add_argument("--dt-ctrl", default="0.0005", help="closed loop: controller period, s (default 0.0005)")
    p.add_argument(
        "--saturation",
        choices=SATURATIONS,
        default="clip",
        help="closed loop: clip (default) or time_scale (continuous mode; docs/math.md section 2)",
    )
    add_heading_margin_option(p, "never")
    add_estimator_option(p, "none")
    add_robot_options(p)
    p.add_argument(
        "--export-best",
        metavar="FILE",
        help="closed loop: write the best candidate (the rule in docs/commands.md) as a V file with a "
        "controller section",
    )
    add_system_option(p)
    add_problem_options(p, DEFAULT_RULE)
    add_format_options(p)
    p.set_defaults(rule=None)


def parse_params(family: Family, items: list[str]) -> dict[str, list[float]]:
    values: dict[str, list[float]] = {}
    for item in items:
        key, sep, rest = item.partition("=")
        if not sep or not key:
            raise CLIError(f"--param: expected KEY=V1,V2,..., got {item!r}")
        spec = family.spec(key)
        if spec.shape != ():
            raise CLIError(f"--param {key}: array parameters cannot be set on the command line")
        if key in values:
            raise CLIError(f"--param {key}: given twice")
        values[key] = parse_floats(rest, f"--param {key}")
    for name in family.param_names:
        if name not in values and family.spec(name).shape == ():
            if name not in family.example:
                raise CLIError(f"family {family.name}: --param {name}=... is required")
            values[name] = [float(family.example[name])]
    return values


def candidates(family: Family, items: list[str]) -> dict[str, np.ndarray]:
    """The validated batch: the Cartesian product of the scalar parameters' values (--param, else
    the example's), every array parameter (sos's L, sosnet's weights) the family's example."""
    combos = product(parse_params(family, items))
    count = len(next(iter(combos.values()))) if combos else 1
    arrays = {
        s.name: np.broadcast_to(np.asarray(family.example[s.name], dtype=float), (count, *s.shape))
        for s in family.specs
        if s.shape != ()
    }
    return family.validate(combos | arrays, batched=True)


def product(values: dict[str, list[float]]) -> dict[str, np.ndarray]:
    names = list(values)
    count = math.prod(len(v) for v in values.values())
    need = count * (2 * len(names) + 8) * 8.0  # the product, validated params, results and rows
    limit, why = memory_limit()
    if need > limit:
        raise ResourceError(
            f"--param: {count:.3g} candidates (the Cartesian product of the values) need about "
            f"{need / 2**30:.3g} GiB; the limit is {limit / 2**30:.3g} GiB ({why})"
        )
    combos = np.array(list(itertools.product(*(values[n] for n in names))), dtype=float)
    return {n: combos[:, i] for i, n in enumerate(names)}


def score_files(args: argparse.Namespace) -> list[dict]:
    """Re-score V files on the problem each file states (its --rule unless one is given)."""
    rows = []
    for path in args.vfiles:
        vf = vfile.load(path)
        problem = vf.problem
        if args.rule:
            problem = dataclasses.replace(problem, rule=problem_from_args(args, args.rule).rule)
        est = problem.score(vf.family, {k: v[None] for k, v in vf.params.items()})
        rows.append(
            {
                "file": path,
                "family": vf.family.name,
                "rule": problem.rule.describe(),
                "J": float(est.value[0]),
                "J_err": float(est.error[0]),
                "J_file": vf.J,
                "kappa": float(vf.constraint["kappa"]),
            }
        )
    return rows


def run(args: argparse.Namespace) -> int:
    if args.vfiles and args.closed_loop:
        # a V file's closed loop runs its own controller section: lyapopt evaluate (docs/commands.md)
        raise CLIError(
            "--closed-loop: scores candidate families (--family/--param) with a preset's gains; for a V "
            "file's closed loop use lyapopt evaluate FILE"
        )
    check_writable(args.out, "--out", args.force)
    check_writable(args.export_best, "--export-best", args.force)
    if args.export_best and not args.closed_loop:
        raise CLIError("--export-best needs --closed-loop (the choice is made on closed-loop metrics)")
    if args.vfiles:
        if args.param:
            raise CLIError("--V: give either V files or --family/--param, not both")
        if args.system is not None:
            raise CLIError("--system: a V file states its own system; give either --V or --system, not both")
        emit(render(score_files(args), args.format), args.out)
        return 0
    system = system_from_args(args)
    if args.closed_loop:
        unicycle_only(system, "--closed-loop", "the closed loop (the robot's controller and plant)")
    family = family_for(args.family, system)
    problem = problem_from_args(args, DEFAULT_RULE)
    params = candidates(family, args.param)
    est = problem.score(family, params)
    rows = [
        {
            "family": family.name,
            "params": {k: float(v[i]) for k, v in params.items() if v.ndim == 1},
            "J": float(est.value[i]),
            "J_err": float(est.error[i]),
        }
        for i in range(len(est.value))
    ]
    if args.closed_loop:
        settings, preset = add_closed_loop(args, family, params, rows)
        if args.export_best:
            best = best_candidate(rows)
            doc = export_document(family, params, best, rows[best], problem, settings, preset, args)
            vfile.write(args.export_best, doc)
            rows[best]["exported"] = True
    emit(render(rows if args.format == "json" else _with_inf(rows), args.format), args.out)
    if args.export_best:
        r = rows[best]
        print(
            f"exported candidate {best} to {args.export_best}: {r['converged']}/{r['starts']} starts converged, "
            f"median t_conv {r['median_t_conv']} s, J = {r['J']:.6f}",
            file=sys.stderr,
        )
    return 0


EXPORT_RULE = (
    "among the candidates that converge from every start, the lowest median t_conv (ties: lowest "
    "worst t_conv, then lowest chattering); when none converges from every start, the most starts "
    "converged first"
)


# the closed-loop columns whose null (JSON) means a time or a distance that never happened
NEVER = ("median_t_conv", "worst_t_conv", "median_ratio", "worst_ratio", "worst_stop_error", "median_t_stop")


def _with_inf(rows: list[dict]) -> list[dict]:
    """Rows for a table or CSV: the never-happened nulls of NEVER as inf, as the other commands print them."""
    return [{k: (math.inf if v is None and k in NEVER else v) for k, v in r.items()} for r in rows]


def best_candidate(rows: list[dict]) -> int:
    """Index of the best row by EXPORT_RULE (rows carry converged, median/worst t_conv, chattering)."""

    def key(i: int):
        r = rows[i]
        inf = math.inf
        return (
            -r["converged"],
            r["median_t_conv"] if r["median_t_conv"] is not None else inf,
            r["worst_t_conv"] if r["worst_t_conv"] is not None else inf,
            r["chattering"] if r["chattering"] is not None else inf,
        )

    best = min(range(len(rows)), key=key)
    if rows[best]["converged"] < rows[best]["starts"]:
        print(
            f"warning: no candidate converges from all {rows[best]['starts']} starts; exporting the one "
            f"that converges from the most ({rows[best]['converged']})",
            file=sys.stderr,
        )
    return best


def export_document(family, params, best: int, row: dict, problem, settings, preset, args) -> dict:
    """The V file of candidate ``best`` with its J, its measured constraint (not normalised: the
    closed loop depends on the scale of V) and the controller section it was simulated with."""
    from lyapopt.optimize import measured_constraint

    chosen = {k: np.asarray(v[best], dtype=float) for k, v in params.items()}
    from controllers.spec import spec_of_settings

    controller = spec_of_settings(preset.gains(), settings).to_json()
    search = {
        "selection": EXPORT_RULE,
        "candidates": len(next(iter(params.values()))),
        "starts": row["starts"],
        "converged": row["converged"],
        "median_t_conv": row["median_t_conv"],
        "worst_t_conv": row["worst_t_conv"],
        "chattering": row["chattering"],
        "horizon": settings.horizon,
        "preset": preset.name,
    }
    doc = vfile.build_document(
        family,
        chosen,
        problem,
        row["J"],
        row["J_err"],
        measured_constraint(family, chosen, problem.domain),
        vfile.provenance(args.argv),
        search,
    )
    doc["controller"] = controller
    return doc


def add_closed_loop(args: argparse.Namespace, family: Family, params: dict, rows: list[dict]) -> None:
    """Closed-loop metrics next to J, and the Pareto set of (J, median t_conv, chattering)."""
    from controllers import Settings, get_preset
    from controllers.scoring import closed_loop_scores, pareto_mask
    from controllers.starts import get_starts

    try:
        preset = get_preset(args.preset)
        settings = Settings(
            mode=args.mode,
            dt_ctrl=parse_float(args.dt_ctrl, "--dt-ctrl"),
            horizon=parse_float(args.T, "--T"),
            tol_position=preset.tol_position,
            tol_heading=preset.tol_heading,
            robot=robot_from_args(args),
            saturation=args.saturation,
            heading_margin=parse_heading_margin(args.heading_margin),
            estimator_gain=parse_estimator_gain(args.estimator_gain),
        )
    except ValueError as exc:  # controllers' validators (InputError is a ValueError)
        raise CLIError(str(exc)) from None
    try:
        starts = get_starts(args.starts)
    except (ValueError, OSError) as exc:
        raise CLIError(f"--starts: {exc}") from None
    scores = closed_loop_scores(family.V, params, preset, settings, starts)
    objectives = np.array([[r["J"], s["median_t_conv"], s["chattering"]] for r, s in zip(rows, scores)])
    objectives[~np.isfinite(objectives)] = np.finfo(float).max
    for row, score, front in zip(rows, scores, pareto_mask(objectives)):
        row.update(json_safe(score))
        row["pareto"] = bool(front)
    return settings, preset

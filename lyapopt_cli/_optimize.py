"""``lyapopt optimize-V``: search a family for low J_X under the regularity constraint."""

from __future__ import annotations

import argparse
import inspect
import math
import os
import signal
import sys
import time

import numpy as np

from lyapopt import defaults, vfile
from lyapopt.candidates import FAMILIES, VALPHA, get_family
from lyapopt.candidates._family import FACTORIES
from lyapopt.errors import InputError
from lyapopt.optimize import ConstraintViolation, SearchOptions, SearchResult, optimize_V
from lyapopt.optimize.parameterisation import embed_quadratic
from lyapopt.optimize.report import plot_history, write_history_csv
from lyapopt.optimize.search import PENALTY_MARGIN
from lyapopt.problem import Problem
from lyapopt.quadrature import parse_rule
from lyapopt.systems import UNICYCLE

from ._args import (
    add_system_option,
    family_for,
    per_axis,
    problem_from_args,
    scaled_rule,
    system_from_args,
    unicycle_only,
)
from ._common import (
    CLIError,
    add_problem_options,
    check_writable,
    parse_float,
    parse_nonnegative,
    render,
    stopped_by_signals,
)

PUBLISHED_ALPHAS = (1.0, 4.0, 10.0)
FLOW_RESTARTS = 4  # --restarts default of --objective flow-time

HELP = """\
Search a positive-definite family for the V of lowest J_X under the regularity constraint
kappa(V) = max_X V/|x|^2 / min_X V/|x|^2 <= kappa_max (for quadratics: the eigenvalue ratio,
enforced by construction; for sos and sosnet: a penalty, checked on a dense set at the end).
With no options: the full quadratic on the published setting (X = [-1,1]^3, U = R^2, q = 2,
kappa_max 16), printed beside the published V_alpha candidates, written to V.json.

Time budget on 2 CPU cores with the defaults (wall clock, start-up included): quadratic, diag,
valpha under 10 s; sos (degree 2, warm-started from the quadratic search) about 25 s; sosnet
(width 16, depth 2, 8 starts, also warm-started) about 35 s.
"""


def add_parser(sub) -> None:
    p = sub.add_parser(
        "optimize-V",
        help="search for a V of low J_X under a regularity constraint",
        description=HELP,
    )
    p.add_argument("--family", choices=sorted(FAMILIES), default="quadratic", help="candidate family")
    p.add_argument(
        "--degree", type=int, default=2, help="sos: monomial degree d (V has degree 2d; default 2)"
    )
    p.add_argument("--width", type=int, default=16, help="sosnet: hidden width (default 16)")
    p.add_argument("--depth", type=int, default=2, help="sosnet: hidden layers (default 2)")
    p.add_argument(
        "--kappa-max", default=f"{defaults.KAPPA_MAX:g}", help=f"bound on kappa(V), > 1 (default {defaults.KAPPA_MAX:g})"
    )
    p.add_argument("--optimizer", choices=("adam", "lbfgs"), default="adam", help="optax optimiser")
    p.add_argument("--steps", type=int, default=None, help="optimiser steps (default 600)")
    p.add_argument(
        "--restarts", type=int, default=None, help="optimiser starts, run as one batch (default 16; sosnet 8; flow-time 4)"
    )
    p.add_argument("--lr", default=None, help="Adam learning rate (default 0.5 quadratics, 0.01 sos/sosnet)")
    p.add_argument(
        "--train-rule",
        default=None,
        help="rule J is trained on (default gauss:16; on n states about as many points: gauss:4 for n = 6)",
    )
    p.add_argument("--out", default="V.json", help="V file to write (default V.json)")
    p.add_argument("--history", default=None, help="history CSV (default: OUT with .history.csv)")
    p.add_argument("--plot", default=None, help="convergence plot PNG")
    p.add_argument(
        "--objective",
        choices=("J", "flow-time"),
        default="J",
        help="what to minimise: J_X, or the mean flow time T over --starts under the gains of --gains "
        "(the speed the controller can reach along the flow; docs/flow-time.md)",
    )
    p.add_argument(
        "--gains",
        default=None,
        metavar="VFILE",
        help="flow-time: the V file whose controller section (gains, limits, tolerances) the flow time is "
        "measured under and the result is written with (e.g. tune's examples/tuned.json)",
    )
    p.add_argument(
        "--j-weight",
        default="0",
        help="flow-time: minimise T (1 + W J_X) instead of T alone (docs/flow-time.md, \"The combined functional\")",
    )
    p.add_argument(
        "--starts", default="ring32", help=f"flow-time: the start set the flow time is averaged over: {defaults.START_SET_HELP}"
    )
    add_system_option(p)
    add_problem_options(p, "gauss:64")
    p.set_defaults(rule=None)


def _family(args, system):
    """The registered family on the system's n states, built with the options its factory takes
    (--degree, --width, ...)."""
    factory = FACTORIES.get(args.family)
    names = inspect.signature(factory).parameters if factory else ()
    return family_for(args.family, system, **{k: getattr(args, k) for k in names if k != "n" and hasattr(args, k)})


def _sized(n: int, train_rule: str | None = None) -> dict:
    """The SearchOptions that follow the number of states n: the training rule (``train_rule``,
    else gauss:16 sized to n) and the check grids (9 and 41 per axis on 3 states, about as many
    points on n; the defaults themselves for n = 3)."""
    try:
        rule = parse_rule(train_rule or scaled_rule("gauss:16", n))
    except InputError as exc:
        raise CLIError(f"--train-rule: {exc}") from None
    if not rule.differentiable:
        raise CLIError("--train-rule: must be a tensor rule (gauss:N or grid:N)")
    return {"train_rule": rule, "check_per_axis": per_axis(9, n, 3), "dense_per_axis": per_axis(41, n, 3)}


def _flow(args, system):
    """The FlowSetting of --gains and --starts (flow-time objective), with the gains file's
    controller section; (None, None) for the J objective."""
    if args.objective != "flow-time":
        if args.gains is not None:
            raise CLIError("--gains: only with --objective flow-time")
        if parse_nonnegative(args.j_weight, "--j-weight") != 0:
            raise CLIError("--j-weight: only with --objective flow-time")
        return None, None
    unicycle_only(system, "--objective flow-time", "the flow time (the robot's gains and limits)")
    if args.gains is None:
        raise CLIError("--objective flow-time needs --gains VFILE, a V file with a controller section (e.g. examples/tuned.json)")
    from controllers.spec import file_spec
    from controllers.starts import get_starts

    gains = vfile.load(args.gains)
    if "controller" not in gains.raw:
        raise CLIError(f"--gains {args.gains}: the V file has no controller section")
    spec = file_spec(gains)
    try:
        starts = get_starts(args.starts)
    except InputError as exc:
        raise CLIError(f"--starts: {exc}") from None
    try:
        setting = spec.flow_setting(starts)
    except InputError as exc:
        raise CLIError(f"--gains {args.gains}: {exc}") from None
    return setting, gains.raw["controller"]


def _options(args, family, flow=None) -> SearchOptions:
    kappa_max = parse_float(args.kappa_max, "--kappa-max")
    if kappa_max <= 1:
        raise CLIError(f"--kappa-max: must be > 1, got {args.kappa_max}")
    rich = family.from_quadratic is not None  # warm-started from the quadratic search
    sized = _sized(family.n, args.train_rule)
    lr = parse_float(args.lr, "--lr") if args.lr is not None else (0.01 if rich else 0.5)
    return SearchOptions(
        kappa_max=kappa_max,
        optimizer=args.optimizer,
        steps=args.steps if args.steps is not None else 600,
        # the flow time's search costs 32 starts' flows per step: 4 restarts reach the 16's result (docs/flow-time.md)
        starts=args.restarts if args.restarts is not None else (FLOW_RESTARTS if flow is not None else family.search_starts),
        seed=args.seed,
        learning_rate=lr,
        spread=0.1 if rich else 0.5,
        patience=300 if rich else 60,  # rich families first leave the warm start, then improve on it
        flow=flow,
        j_weight=parse_nonnegative(args.j_weight, "--j-weight") if flow is not None else 0.0,
        **sized,
    )


def _document(result: SearchResult, problem: Problem, argv: list[str], controller: dict | None = None) -> dict:
    opts = result.options
    constraint = {
        "kappa_max": opts.kappa_max,
        "mu": 1.0 / opts.kappa_max,
        "kappa": result.kappa,
        "lower": result.lower,
        "upper": result.upper,
        "method": result.constraint_method,
        "satisfied": result.satisfied,
    }
    search = {
        "optimizer": opts.optimizer,
        "learning_rate": opts.learning_rate,
        "steps_run": result.steps_run,
        "starts": opts.starts,
        "best_start": result.best_start,
        "train_rule": opts.train_rule.describe(),
        "seconds": round(result.seconds, 3),
        "objective": opts.objective,
        f"initial_{opts.objective}": result.initial_J,
        "interrupted": result.interrupted,
    }
    if result.flow_time is not None:
        search["flow_time"] = result.flow_time
    provenance = vfile.provenance(argv, opts.seed)
    doc = vfile.build_document(
        result.family, result.params, problem, result.J, result.J_err, constraint, provenance, search
    )
    if controller is not None:
        doc["controller"] = controller
    return doc


def comparison_rows(result: SearchResult, problem: Problem) -> list[dict]:
    """The result beside the published V_alpha (the unicycle), else beside the family's example
    (the search's first start), each J on the reporting rule."""
    if problem.system is UNICYCLE:
        alphas = np.array(PUBLISHED_ALPHAS)
        est = problem.score(VALPHA, {"alpha": alphas}, progress=False)
        rows = [
            {"V": f"V_{a:g} (published)", "J": float(j), "J_err": float(e), "kappa": a * a}
            for a, j, e in zip(alphas, est.value, est.error)
        ]
    else:
        rows = [_example_row(result.family, problem)]
    rows.append(
        {
            "V": f"{result.family.name} (this search)",
            "J": result.J,
            "J_err": result.J_err,
            "kappa": result.kappa,
        }
    )
    return rows


def _example_row(family, problem: Problem) -> dict:
    """The family's example V (the first start of a search without a warm start) on the reporting rule."""
    example = family.validate(family.example)
    est = problem.score(family, {k: v[None] for k, v in example.items()}, progress=False)
    row = {"V": f"{family.name} example", "J": float(est.value[0]), "J_err": float(est.error[0])}
    if family.matrix is not None:
        eig = np.linalg.eigvalsh(np.asarray(family.matrix(example)))
        row["kappa"] = float(eig[-1] / eig[0])
    return row


def _warm_start(family, problem: Problem, opts: SearchOptions):
    """The quadratic search the richer families start from, and the V of its result embedded in
    ``family``. Written to OUT's .warm-start.json when the command is stopped before the main
    search has a result of its own."""
    print("warm start: searching the full quadratic first", file=sys.stderr)
    quadratic = get_family("quadratic", n=family.n)
    quad = optimize_V(
        quadratic,
        problem,
        SearchOptions(
            kappa_max=PENALTY_MARGIN * opts.kappa_max, seed=opts.seed, flow=opts.flow, j_weight=opts.j_weight, **_sized(family.n)
        ),
    )
    P = np.asarray(quadratic.matrix(quad.params))
    what = "" if quad.flow_time is None else f", mean flow time {quad.flow_time['mean']:.3f} s"
    print(f"warm start: quadratic J = {quad.J:.6f}{what}", file=sys.stderr)
    return quad, embed_quadratic(family, P)


def _chunk_lines(name: str, steps: int):
    """Where stderr is no terminal (the progress bar is off: a log, a job), a line after the first
    chunk of steps and then every 5 s."""
    if sys.stderr.isatty():
        return None
    last = [-math.inf]

    def line(steps_run: int, best: float) -> None:
        if time.monotonic() - last[0] >= 5.0:
            last[0] = time.monotonic()
            print(f"optimize-V {name}: step {steps_run} of {steps}, best loss {best:.6g}", file=sys.stderr, flush=True)

    return line


def _stopped(caught: list[int]) -> tuple[str, int]:
    """The name of what stopped the command and its exit status (128 + the signal)."""
    sig = caught[0] if caught else signal.SIGINT
    return ("Ctrl-C" if not caught else signal.Signals(sig).name), 128 + sig


def run(args: argparse.Namespace) -> int:
    history_path = args.history or f"{os.path.splitext(args.out)[0]}.history.csv"
    check_writable(args.out, "--out", args.force)
    for path, what in ((history_path, "--history"), (args.plot, "--plot")):
        check_writable(path, what, args.force)
    system = system_from_args(args)
    family = _family(args, system)
    problem = problem_from_args(args, "gauss:64")
    flow, controller = _flow(args, system)
    opts = _options(args, family, flow)
    argv = args.argv
    init, quad, caught = None, None, []
    try:
        with stopped_by_signals(caught):
            if family.from_quadratic is not None:
                quad, init = _warm_start(family, problem, opts)
                if quad.interrupted:
                    raise KeyboardInterrupt
            result = optimize_V(family, problem, opts, init=init, on_chunk=_chunk_lines(family.name, opts.steps))
    except ConstraintViolation as exc:
        rejected = f"{os.path.splitext(args.out)[0]}.violating.json"
        vfile.write(rejected, _document(exc.result, problem, argv, controller))
        write_history_csv(history_path, exc.result.history)
        raise CLIError(f"{exc}; the rejected result is in {rejected}") from None
    except KeyboardInterrupt:
        return _interrupted_early(args, family, problem, quad, caught, controller)
    vfile.write(args.out, _document(result, problem, argv, controller))
    write_history_csv(history_path, result.history)
    if result.interrupted:
        name, status = _stopped(caught)
        print(
            f"lyapopt optimize-V: interrupted ({name}) after {result.steps_run} of {opts.steps} steps: wrote the "
            f"best so far (J = {result.J:.6f}, kappa = {result.kappa:.3f}) to {args.out} and {history_path}",
            file=sys.stderr,
        )
        return status
    if args.plot:
        plot_history(
            args.plot, result.history, opts.kappa_max, f"optimize-V {family.name}", result.best_start
        )
    _print_result(args, result, problem, opts, [args.out, history_path] + ([args.plot] if args.plot else []))
    return 0


def _interrupted_early(args, family, problem: Problem, quad: SearchResult | None, caught: list[int], controller) -> int:
    """Stopped before the search had a result: the quadratic warm start, when there is one, is kept
    in OUT's .warm-start.json; the exit status is 128 + the signal."""
    name, status = _stopped(caught)
    kept = "nothing to keep: no chunk of steps had finished"
    if quad is not None:
        warm = f"{os.path.splitext(args.out)[0]}.warm-start.json"
        vfile.write(warm, _document(quad, problem, args.argv, controller))
        done = "its best so far" if quad.interrupted else "finished"
        kept = f"wrote the quadratic warm start ({done}, J = {quad.J:.6f}) to {warm}"
    print(f"lyapopt optimize-V: interrupted ({name}) before the {family.name} search had a result; {kept}", file=sys.stderr)
    return status


def _print_result(args, result: SearchResult, problem: Problem, opts: SearchOptions, written: list[str]) -> None:
    """The comparison table, the result's line (and its flow time) and the files written, on stdout."""
    family = result.family
    print(render(comparison_rows(result, problem), "table", ["V", "J", "J_err", "kappa"]), end="")
    print(
        f"\n{family.name}: J = {result.J:.6f} +- {result.J_err:.1e} ({problem.rule.describe()}), "
        f"kappa = {result.kappa:.3f} <= {opts.kappa_max:g}, {result.steps_run} steps x {opts.starts} starts "
        f"in {result.seconds:.1f} s"
    )
    if result.flow_time is not None:
        ft = result.flow_time
        print(
            f"flow time under {args.gains}'s gains over {args.starts} ({ft['starts']} starts): mean {ft['mean']:.3f} s, "
            f"median {ft['median']:.3f} s, worst {ft['worst']:.3f} s; heading swing {ft['swing_median']:.2f} rad"
        )
    print("wrote " + ", ".join(written))

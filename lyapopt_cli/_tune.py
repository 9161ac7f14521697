"""``lyapopt tune``: robust closed-loop search over V (lateral by default, or a full quadratic) and the controller gains.

Its flags are declared here, checked into the search's objects by ``_tune_options``; what it prints and writes after the search is ``_tune_report``'s."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import sys

from lyapopt import defaults
from lyapopt.oscillation import SATURATIONS

from ._common import (
    add_estimator_option,
    add_heading_margin_option,
    add_robot_options,
    check_writable,
    emit,
    stopped_by_signals,
)
from ._tune_options import start_point as _start_point  # noqa: F401 (re-exported: --init's point)
from ._tune_options import tune_options
from ._tune_report import print_init, print_summary, report_document, write_json

PEER_LAWS = ("astolfi", "aicardi", "graceful")  # controllers.tune.peers.PEER_SPACES, without importing JAX

HELP = """\
Search V (default the lateral family, x^T P x + c (x2 cos x3 - x1 sin x3)^2; --family quadratic
for x^T P x; P's largest eigenvalue 1, V's ratio kappa <= kappa_max) together with gamma, k1
(k2 = 4 / k1), eps = 2 pi / omega and the closed-loop mode for robust closed-loop convergence from
a start set, with CMA-ES within a wall-clock budget, under a robot profile (default burger: the
TurtleBot3's firmware path, docs/robot-profile.md), by default in the field (its own command latency, pose noise and
pose rate, else 30 ms, 1 mm and 20 Hz, which the controller is not told), on plants drawn around
the profile's own fields (within 3 stated errors where its file states them). Every
configuration is simulated from every start (and, with --realism, under a fixed set of samples
around the profile's pose and latency fields); its objective is a robust statistic of the effective times to the tolerance (a run that
does not converge within the objective horizon T counts T (1 + log10 d), d its final error in
tolerances) plus an optional chattering weight. The result is written as a V file with a
'controller' section (runs unchanged in 'lyapopt simulate --V FILE' and in the robot node),
a report of the tuned configuration beside P1..P4 and the polar baselines on the same starts over
the full horizon (the ideal box, the profile, and the profile in the field), the history (CSV) and its plot (docs/tune.md).
"""



def _add_law_options(p) -> None:
    """The bound on V and the law's options (their defaults lyapopt.defaults, Objective's too)."""
    p.add_argument(
        "--kappa-max",
        default=None,
        help="bound on kappa(V), the ratio of max to min V / ||x||^2 (for quadratic V the eigenvalue ratio "
        f"of P), > 1 (default: {defaults.TUNE_KAPPA_MAX['lateral']:g} for --family lateral, whose term raises kappa; "
        f"{defaults.TUNE_KAPPA_MAX['quadratic']:g} for quadratic; docs/tune.md)",
    )
    p.add_argument(
        "--saturation",
        choices=SATURATIONS,
        default=defaults.TUNE_SATURATION,
        help="how the continuous law meets the limits: time_scale (default: its own time slows by the "
        "factor its command exceeds them, docs/math.md section 2) or clip (the wheels clip it)",
    )
    add_heading_margin_option(p, f"{defaults.TUNE_HEADING_MARGIN:g}: measured best of inf, 0.5 and 0, docs/tune.md")
    add_estimator_option(p, f"{defaults.TUNE_ESTIMATOR_GAIN:g}: prediction only, every pose trusted, docs/tune.md")
    p.add_argument(
        "--softening",
        default=str(defaults.TUNE_SOFTENING),
        help="delta >= 0 of the oscillation amplitude sqrt(omega) (sqrt(|a_12| + delta) - sqrt(delta)) "
        f"(docs/math.md section 2; 0: the published law; default {defaults.TUNE_SOFTENING:g}, docs/tune.md)",
    )


def add_parser(sub) -> None:
    p = sub.add_parser(
        "tune",
        help="CMA-ES search over V and the controller gains for robust closed-loop convergence",
        description=HELP,
    )
    _add_objective_options(p)
    _add_law_options(p)
    _add_robust_options(p)
    p.add_argument(
        "--law",
        choices=("gradient", *PEER_LAWS),
        default="gradient",
        help="the law to tune: gradient (default: V and the gradient law's gains) or a peer, whose gains "
        "alone are searched on the same objective and written as a peer file (docs/tune.md, \"Peers\")",
    )
    p.add_argument("--population", type=int, default=16, help="CMA-ES population, >= 4 (default 16)")
    # a cap on the generations besides the budget, so that a test's search is the same on any load
    p.add_argument("--max-generations", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument(
        "--report-after-search",
        action="store_true",
        help="simulate the report's peers (P1..P4, the baselines) after the search, not on a thread beside "
        "it: the search keeps every core, the command takes the report's time longer (docs/tune.md, \"Wall time\")",
    )
    p.add_argument(
        "--no-report",
        action="store_true",
        help="write the V file, its history and plot only: none of the report's simulations (the tuned law "
        "and P1..P4 and the baselines on each model) and no report file",
    )
    p.add_argument(
        "--init",
        metavar="FILE",
        help="start the search from this V file's V and gains (a warm start; its family must be --family's); "
        "default: V = |x|^2, gamma 1, k1 0.5, eps 1 s",
    )
    p.add_argument("--tol-position", default="0.005", help="m (default 0.005, P1)")
    p.add_argument("--tol-heading", default="0.05", help="rad (default 0.05)")
    add_robot_options(p)
    _add_output_options(p)


def _add_objective_options(p) -> None:
    """The start set, the budget, the seed, the modes raced, and the objective's statistic,
    chattering weight, horizons and controller period (docs/tune.md, Objective)."""
    p.add_argument(
        "--starts", default="ring32", help=f"the start set: {defaults.START_SET_HELP} (default ring32)"
    )
    p.add_argument("--budget-s", default="600", help="wall-clock seconds of search, > 0 (default 600)")
    p.add_argument("--seed", type=int, default=0, help="seed of CMA-ES and of the realism samples")
    p.add_argument("--mode", choices=("both", "sampling", "continuous"), default="both", help="modes to race")
    p.add_argument(
        "--statistic", choices=("cvar", "worst", "p90", "median", "mean"), default="cvar",
        help="statistic of the effective times over the runs: cvar (the mean of the worst quarter), worst, p90, "
        "median or mean (docs/tune.md, Objective)"
    )
    p.add_argument("--chattering-weight", default="0", help="s per m/s^2 of median chattering, >= 0")
    p.add_argument("--objective-T", default="25", help="objective horizon, s, in [1, T] (default 25)")
    p.add_argument("--T", default="60", help="report horizon, s, in [1, 600] (default 60)")
    p.add_argument(
        "--dt-ctrl", default="0.002", help="controller period, s, in [0.0001, 0.01] (default 0.002)"
    )


def _add_robust_options(p) -> None:
    """V's family and the robots the objective scores under: the profile or the field, the plant
    family around it, the realism samples (docs/tune.md)."""
    p.add_argument(
        "--family",
        choices=("lateral", "quadratic", "sos"),
        default="lateral",
        help="V searched with the gains: lateral (default), x^T P x plus c times the squared offset across "
        "the heading, c bounded so that kappa(V) stays within --kappa-max; quadratic x^T P x; or sos, the SOS "
        "polynomial of degree 4 x^T P x + sum_k d_k^2 m_k(x)^2 over the six degree-2 monomials m_k, the d_k "
        "bounded the same way (docs/math.md section 4, docs/tune.md)",
    )
    p.add_argument(
        "--score-under",
        choices=("both", "profile", "field"),
        default="field",
        help="robots of the objective: the profile as given, the profile in the field (its own command "
        "latency, pose noise and rate, else 30 ms, 1 mm, 20 Hz; the default), or both pooled; the V file records the "
        "profile as given, which the robot node predicts with",
    )
    p.add_argument(
        "--plants",
        type=int,
        default=defaults.TUNE_PLANTS,
        help="plants of the robust family, in [1, 64]: the field robot and plants drawn around its own fields "
        "(latency, wheel acceleration, scales; a fitted limit): within 3 stated errors where the --robot file "
        "states them, else 0.5 to 1.5 x the latency, a / 2 to 2 a and speeds within 5 %% (the controller is told "
        f"none of it; 1: the field robot alone; default {defaults.TUNE_PLANTS}; docs/tune.md)",
    )
    p.add_argument(
        "--every-start",
        action="store_true",
        help="run every start under every plant (default: each start under one plant of the family, "
        "dealt out at random, so that the family costs what one plant does)",
    )
    p.add_argument(
        "--realism",
        action="store_true",
        help="also score on samples around the profile's pose and latency fields (the profile is the first)",
    )
    p.add_argument("--realism-samples", type=int, default=4, help="with --realism: samples, >= 1 (default 4)")


def _add_output_options(p) -> None:
    """The files tune writes (the V file, report, history and plot), stdout's format, and the
    multi-host switch."""
    p.add_argument("--out", default="tuned.json", help="V file to write (default tuned.json)")
    p.add_argument("--report", help="report JSON (default: OUT with .report.json)")
    p.add_argument("--history", help="history CSV (default: OUT with .history.csv)")
    p.add_argument("--plot", help="history plot PNG (default: OUT with .history.png)")
    p.add_argument("--format", choices=("table", "json"), default="table", help="report on stdout")
    p.add_argument(
        "--distributed",
        action="store_true",
        help="multi-host: call jax.distributed.initialize() first (Slurm/Open MPI detected, else "
        "JAX_COORDINATOR_ADDRESS, JAX_NUM_PROCESSES, JAX_PROCESS_ID); process 0 writes the outputs",
    )


def default_search(*argv: str):
    """(space, objective, options) of ``lyapopt tune`` with its default flags (and ``argv`` after
    them): the benchmarks measure the search the command runs, not a copy of it."""
    from . import build_parser

    space, objective, opts, _, _ = tune_options(build_parser().parse_args(["tune", *argv]))
    return space, objective, opts


def _search_section(result, objective, opts, args, horizon) -> dict:
    import cmaes

    return {
        "optimizer": f"CMA-ES (cmaes {cmaes.__version__}), IPOP restarts, modes raced",
        "statistic": objective.statistic,
        "objective_horizon": objective.horizon,
        "report_horizon": horizon,
        "chattering_weight": objective.chattering_weight,
        "starts": args.starts,
        "start_count": int(len(objective.starts)),
        "robots": [r.to_json() for r in objective.robots],
        "population": opts.population,
        "modes_raced": [m.value for m in opts.modes],
        "race_generations": opts.race_generations,
        "mode_best": {m.value: v for m, v in result.mode_best.items()},
        **({"init": args.init, "init_objective": {m.value: v for m, v in result.init_value.items()}} if args.init else {}),
        "best_objective": result.value,
        "generations": result.generations,
        "configurations": result.evaluations,
        "runs": result.evaluations * objective.run_count,
        "budget_s": opts.budget_s,
        "seconds": round(result.seconds, 3),
        "interrupted": result.interrupted,
        "seed": opts.seed,
    }


PROGRESS_LINE_EVERY = 10.0  # s, where stderr is no terminal


def _progress_lines(budget: float):
    """Where stderr is no terminal (a log, a job): a line per generation at most every
    PROGRESS_LINE_EVERY seconds, not a bar's carriage-return frames."""
    last = [-math.inf]

    def update(row: dict) -> None:
        if row["seconds"] - last[0] >= PROGRESS_LINE_EVERY:
            last[0] = row["seconds"]
            print(
                f"tune: {row['seconds']:.0f} of {budget:g} s, best {row['best']:.3f} s ({row['best_mode']}), "
                f"generation {row['generation']} {row['mode']}",
                file=sys.stderr,
                flush=True,
            )

    return None, update


def _progress_bar(budget: float):
    if not sys.stderr.isatty():
        return _progress_lines(budget)
    from tqdm import tqdm

    bar = tqdm(total=round(budget), unit="s", desc="tune", delay=1.0, file=sys.stderr)
    shown = [0]

    def update(row: dict) -> None:
        target = min(round(row["seconds"]), bar.total)
        bar.update(target - shown[0])
        shown[0] = target
        bar.set_postfix_str(
            f"best {row['best']:.3f} s ({row['best_mode']}), gen {row['generation']} {row['mode']}"
        )

    return bar, update


def _initialize_distributed() -> bool:
    """Join the multi-host JAX cluster; True on the process that writes the outputs."""
    import jax

    env = {
        k: os.environ.get(f"JAX_{k.upper()}") for k in ("coordinator_address", "num_processes", "process_id")
    }
    if all(env.values()):
        jax.distributed.initialize(
            env["coordinator_address"], int(env["num_processes"]), int(env["process_id"])
        )
    else:
        jax.distributed.initialize()  # Slurm, Open MPI and TPU pods are detected
    return jax.process_index() == 0


def _shared_clock():
    """Process 0's clock on every process, so that all processes stop and race alike."""
    import time

    import numpy as np
    from jax.experimental import multihost_utils

    return lambda: float(multihost_utils.broadcast_one_to_all(np.float64(time.perf_counter())))


def _search(space, objective, opts, paths, writer: bool, clock, caught: list[int], ahead=None):
    """The search with its progress bar and the history CSV written as generations finish; the
    mode it leads with told to ``ahead`` (:class:`controllers.tune.report.ReportAhead`)."""
    from controllers.controller import Mode
    from controllers.tune import report, tune

    bar, update = _progress_bar(opts.budget_s) if writer else (None, None)
    history = report.HistoryCSV(paths["history"]) if writer else None

    def progress(row: dict) -> None:
        history.add(row)
        update(row)
        if ahead is not None and row["best_mode"]:
            ahead.prefer(Mode(row["best_mode"]))

    if writer:
        modes = " and ".join(m.value for m in opts.modes)
        print(f"lyapopt tune: compiling the first generation of {modes} (one compile per mode for the plants) ...", file=sys.stderr)
    try:
        with stopped_by_signals(caught):
            return tune(space, objective, opts, progress=progress if writer else None, **({"clock": clock} if clock else {}))
    finally:
        if bar is not None:
            bar.close()
        if history is not None:
            history.close()


def run(args: argparse.Namespace) -> int:
    """``lyapopt tune`` (docs/tune.md): the search, then its V file, plot and report; process 0
    writes them, the other processes of --distributed run its simulations alongside."""
    import time

    from controllers.tune import report

    space, objective, opts, paths, horizon = tune_options(args)
    for key, flag in (("out", "--out"), ("report", "--report"), ("history", "--history"), ("plot", "--plot")):
        check_writable(paths[key], flag, args.force)
    writer, clock = True, None
    if args.distributed:
        writer = _initialize_distributed()
        clock = _shared_clock()
    caught: list[int] = []
    full = dataclasses.replace(objective, horizon=horizon)
    # one process: the peers' report rows and the tuned law's compiles run beside the search;
    # several (--distributed) run every sharded simulation in the same order, after it
    beside = not (args.distributed or args.report_after_search or args.no_report)
    ahead = report.ReportAhead.started(space, full, opts, horizon) if beside else None
    try:
        t0 = time.perf_counter()
        try:
            result = _search(space, objective, opts, paths, writer, clock, caught, ahead)
        except KeyboardInterrupt:
            return _interrupted(caught, " before the first generation finished: nothing was kept or written")
        search_s = time.perf_counter() - t0
        if result.interrupted and ahead is not None:
            ahead.cancel()
        if not writer:
            # the report's simulations are sharded too: run them alongside process 0, write nothing
            if not args.no_report:
                report.report_rows(full, result.configs, result.mode, horizon=horizon, space=space)
            return 0
        return _write_outputs(args, space, objective, full, opts, paths, result, ahead, search_s, caught)
    finally:
        if ahead is not None:
            ahead.cancel()


def _write_outputs(args, space, objective, full, opts, paths, result, ahead, search_s, caught) -> int:
    """The V file and the history plot, then (unless the search was interrupted) the report's
    rows, its JSON and the summary on stdout."""
    import time

    from controllers.tune import report
    from lyapopt import vfile

    horizon = full.horizon
    search = _search_section(result, objective, opts, args, horizon)
    if args.law != "gradient":
        vfile_doc = report.peer_document(result, space, objective, args.argv, search)
        write_json(paths["out"], vfile_doc)
    else:
        vfile_doc = report.document(result, objective, space.kappa_max, args.argv, search)
        vfile.write(paths["out"], vfile_doc)
    report.plot_history(paths["plot"], result.history, f"lyapopt tune ({objective.statistic})")
    if result.interrupted:
        return _interrupted(caught, f": wrote the best so far to {paths['out']} and {paths['history']}")
    if args.no_report:
        print(f"lyapopt tune: search done in {search_s:.0f} s; wrote {paths['out']} and {paths['history']} (--no-report)")
        print_init(result, args)
        return 0
    print(
        f"lyapopt tune: search done in {search_s:.0f} s; simulating the report ({len(report.models(objective.profile))} "
        f"models x the tuned law over {horizon:g} s; P1..P4 and the baselines "
        f"{'ran beside the search' if ahead is not None else 'too'}) ...",
        file=sys.stderr,
    )
    t1 = time.perf_counter()
    try:
        with stopped_by_signals(caught):
            peers = ahead.rows() if ahead is not None else None
            rows = report.report_rows(full, result.configs, result.mode, horizon=horizon, peers=peers, space=space)
    except KeyboardInterrupt:
        return _interrupted(caught, f" in the report: {paths['out']} and {paths['history']} are written, the report is not")
    seconds = (search_s, time.perf_counter() - t1, None if ahead is None else ahead.seconds)
    doc = report_document(rows, result, objective, opts, vfile_doc, search, seconds)
    write_json(paths["report"], doc)
    if args.format == "json":
        emit(json.dumps(doc, indent=2) + "\n", None)
        return 0
    print_summary(rows, doc, vfile_doc, result, objective, opts, args, paths, seconds)
    return 0


def _interrupted(caught: list[int], what: str) -> int:
    """Say which signal ended tune (Ctrl-C where none was caught) and ``what`` it had written;
    the exit status 128 + the signal."""
    name = signal.Signals(caught[0]).name if caught else "Ctrl-C"
    print(f"lyapopt: interrupted ({name}){what}", file=sys.stderr)
    return 128 + (caught[0] if caught else signal.SIGINT)



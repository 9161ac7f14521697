"""``lyapopt tune``: robust closed-loop search over V (lateral by default, or a full quadratic) and the controller gains."""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import signal
import sys

from lyapopt import defaults
from lyapopt.errors import InputError
from lyapopt.oscillation import SATURATIONS
from lyapopt.validate import number_in

from ._common import (
    CLIError,
    add_estimator_option,
    add_heading_margin_option,
    add_robot_options,
    check_writable,
    emit,
    overrides_given,
    parse_estimator_gain,
    parse_float,
    parse_heading_margin,
    render,
    robot_from_args,
    stopped_by_signals,
)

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

REPORT_COLUMNS = (
    "config",
    "model",
    "robot",
    "mode",
    "tol_position",
    "converged",
    "starts",
    "median_t_conv",
    "worst_t_conv",
    "median_ratio",
    "worst_ratio",
    "stops_inside",
    "worst_stop_error",
    "median_t_stop",
    "chattering",
    "max_u1",
    "max_u2",
)
CHECKPOINTS = (60, 150, 300, 600)  # s, where the history is summarised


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
    _add_law_options(p)
    p.add_argument(
        "--family",
        choices=("lateral", "quadratic"),
        default="lateral",
        help="V searched with the gains: lateral (default), x^T P x plus c times the squared offset across "
        "the heading, c bounded so that kappa(V) stays within --kappa-max, or quadratic x^T P x "
        "(docs/math.md section 4, docs/tune.md)",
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
    p.add_argument("--population", type=int, default=16, help="CMA-ES population, >= 4 (default 16)")
    p.add_argument(
        "--init",
        metavar="FILE",
        help="start the search from this V file's V and gains (a warm start; its family must be --family's); "
        "default: V = |x|^2, gamma 1, k1 0.5, eps 1 s",
    )
    p.add_argument("--tol-position", default="0.005", help="m (default 0.005, P1)")
    p.add_argument("--tol-heading", default="0.05", help="rad (default 0.05)")
    add_robot_options(p)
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


def _ranged(text: str, flag: str, lo: float, hi: float, *, open_lo: bool = False) -> float:
    return number_in(parse_float(text, flag), f"{flag}:", lo, hi, open_lo=open_lo, error=CLIError)


def _options(args: argparse.Namespace):
    """Validate every flag at the boundary; returns (space, objective, options, paths)."""
    from controllers.tune import (
        Objective,
        Space,
        TuneOptions,
        field_robot,
        get_starts,
        plant_family,
        realism_samples,
    )

    budget = _ranged(args.budget_s, "--budget-s", 0.0, 1e7, open_lo=True)
    horizon = _ranged(args.T, "--T", 1.0, 600.0)
    t_obj = _ranged(args.objective_T, "--objective-T", 1.0, horizon)
    dt = _ranged(args.dt_ctrl, "--dt-ctrl", 1e-4, 0.01)
    kappa = None if args.kappa_max is None else _ranged(args.kappa_max, "--kappa-max", 1.0, 1e6, open_lo=True)
    weight = _ranged(args.chattering_weight, "--chattering-weight", 0.0, 1e3)
    tol_p = _ranged(args.tol_position, "--tol-position", 0.0, 1.0, open_lo=True)
    tol_h = _ranged(args.tol_heading, "--tol-heading", 0.0, math.pi, open_lo=True)
    robot = robot_from_args(args)
    if args.population < 4 or args.population > 1024:
        raise CLIError(f"--population: must be in [4, 1024], got {args.population}")
    if args.plants < 1 or args.plants > 64:
        raise CLIError(f"--plants: must be in [1, 64], got {args.plants}")
    if args.realism_samples < 1 or args.realism_samples > 64:
        raise CLIError(f"--realism-samples: must be in [1, 64], got {args.realism_samples}")
    if abs(round(0.01 / dt) * dt - 0.01) > 1e-9:
        raise CLIError(f"--dt-ctrl: 0.01 s must be a whole number of controller periods, got {args.dt_ctrl}")
    try:
        starts = get_starts(args.starts)
    except (ValueError, OSError) as exc:
        raise CLIError(f"--starts: {exc}") from None
    bases = {"profile": (robot,), "field": (field_robot(robot),), "both": (robot, field_robot(robot))}
    robots = bases[args.score_under]
    around = robots[-1]  # the field robot under the default --score-under
    robots = robots + plant_family(around, args.plants, args.seed, dt, _stated_errors(args))[1:]
    if args.realism:
        robots = robots + realism_samples(around, args.realism_samples, args.seed, dt)[1:]
    objective = Objective(
        starts=starts,
        horizon=t_obj,
        dt_ctrl=dt,
        tol_position=tol_p,
        tol_heading=tol_h,
        robots=robots,
        split_starts=not args.every_start,
        saturation=args.saturation,
        heading_margin=parse_heading_margin(args.heading_margin, defaults.TUNE_HEADING_MARGIN),
        estimator_gain=parse_estimator_gain(args.estimator_gain, defaults.TUNE_ESTIMATOR_GAIN),
        controller_profile=robot,  # the node predicts with the V file's profile, not the field's
        softening=_ranged(args.softening, "--softening", 0.0, 1e6),
        statistic=args.statistic,
        chattering_weight=weight,
        seed=args.seed,
    )
    space = Space(kappa_max=kappa, dt_ctrl=dt, block=objective.block, lateral=args.family == "lateral")
    modes = ("sampling", "continuous") if args.mode == "both" else (args.mode,)
    if args.mode == "sampling" and args.estimator_gain not in (None, "none"):
        raise CLIError("--estimator-gain: needs the continuous mode (--mode continuous or both)")
    init = None
    if args.init is not None:
        init, stop = _start_point(args.init, space)
        objective = dataclasses.replace(objective, stop=stop)  # the file's own rule, which it is written with
    opts = TuneOptions(budget_s=budget, modes=modes, population=args.population, seed=args.seed, init=init)
    stem = os.path.splitext(args.out)[0]
    paths = {
        "out": args.out,
        "report": args.report or f"{stem}.report.json",
        "history": args.history or f"{stem}.history.csv",
        "plot": args.plot or f"{stem}.history.png",
    }
    return space, objective, opts, paths, horizon


def _stated_errors(args: argparse.Namespace) -> dict[str, float]:
    """The stated errors of the --robot file's fields (``lyapopt identify`` writes them), less the
    fields a flag overrides: the plant family is drawn within them (docs/tune.md)."""
    from controllers.profiles import stated_errors

    try:
        errors = stated_errors(getattr(args, "robot", None))
    except InputError as exc:
        raise CLIError(f"--robot: {exc}") from None
    overridden = {field for field, _ in overrides_given(args).values()}
    return {k: v for k, v in errors.items() if k not in overridden}


def _start_point(path: str, space):
    """The point z of the space that a V file's V and gains decode to, and the file's stop rule
    (``--init``)."""
    import numpy as np

    from controllers.laws import controller_gains
    from controllers.tune.space import lateral_fraction
    from lyapopt import vfile

    try:
        vf = vfile.load(path)
    except vfile.VFileError as exc:
        raise CLIError(f"--init: {exc}") from None
    if vf.family.name != space.family.name or vf.controller is None:
        raise CLIError(
            f"--init: {path} must hold a {space.family.name} V with a controller section (--family), "
            f"got family {vf.family.name}{'' if vf.controller else ' without one'}"
        )
    p, g = {k: float(np.asarray(v)) for k, v in vf.params.items()}, controller_gains(vf.controller)
    lam = [p["l1"], p["l2"], p["l3"]]
    extra = {"lateral_fraction": lateral_fraction(p["c"], lam, space.kappa_max)} if space.lateral else {}
    z = space.encode(
        gamma=g.gamma, k1=g.k1, eps=2 * math.pi / g.omega, eigenvalues=lam,
        rotation=(p["r1"], p["r2"], p["r3"]), **extra,
    )  # fmt: skip
    inside = space.from_unit(space.to_unit(z))
    if not np.allclose(inside, z, rtol=0, atol=1e-9):
        bad = [n for n, a, b in zip(space.names, z, inside) if abs(a - b) > 1e-9]
        raise CLIError(f"--init: {path} lies outside the search space in {', '.join(bad)} (--kappa-max, gains)")
    from controllers.stopping import controller_stop

    return z, controller_stop(vf.controller)


def default_search(*argv: str):
    """(space, objective, options) of ``lyapopt tune`` with its default flags (and ``argv`` after
    them): the benchmarks measure the search the command runs, not a copy of it."""
    from . import build_parser

    space, objective, opts, _, _ = _options(build_parser().parse_args(["tune", *argv]))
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


def _progress_bar(budget: float):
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


def _search(space, objective, opts, paths, writer: bool, clock, caught: list[int]):
    """The search with its progress bar and the history CSV written as generations finish."""
    from controllers.tune import report, tune

    bar, update = _progress_bar(opts.budget_s) if writer else (None, None)
    history = report.HistoryCSV(paths["history"]) if writer else None

    def progress(row: dict) -> None:
        history.add(row)
        update(row)

    if writer:
        modes = " and ".join(m.value for m in opts.modes)
        print(f"lyapopt tune: compiling the first generation of {modes} (each plant its own compile) ...", file=sys.stderr)
    try:
        with stopped_by_signals(caught):
            return tune(space, objective, opts, progress=progress if writer else None, **({"clock": clock} if clock else {}))
    finally:
        if bar is not None:
            bar.close()
        if history is not None:
            history.close()


def run(args: argparse.Namespace) -> int:
    import time

    from controllers.tune import report

    space, objective, opts, paths, horizon = _options(args)
    for key, flag in (("out", "--out"), ("report", "--report"), ("history", "--history"), ("plot", "--plot")):
        check_writable(paths[key], flag, args.force if key == "out" else None)
    writer, clock = True, None
    if args.distributed:
        writer = _initialize_distributed()
        clock = _shared_clock()
    caught: list[int] = []
    t0 = time.perf_counter()
    result = _search(space, objective, opts, paths, writer, clock, caught)
    search_s = time.perf_counter() - t0
    full = dataclasses.replace(objective, horizon=horizon)
    if not writer:
        # the report's simulations are sharded too: run them alongside process 0, write nothing
        report.report_rows(full, result.configs, result.mode, horizon=horizon)
        return 0
    command = args.argv
    search = _search_section(result, objective, opts, args, horizon)
    vfile_doc = report.document(result, objective, space.kappa_max, command, search)
    from lyapopt import vfile

    vfile.write(paths["out"], vfile_doc)
    report.plot_history(paths["plot"], result.history, f"lyapopt tune ({objective.statistic})")
    if result.interrupted:
        name = signal.Signals(caught[0]).name if caught else "Ctrl-C"
        print(f"lyapopt: interrupted ({name}): wrote the best so far to {paths['out']} and {paths['history']}", file=sys.stderr)
        return 128 + (caught[0] if caught else signal.SIGINT)
    print(
        f"lyapopt tune: search done in {search_s:.0f} s; simulating the report ({len(report.models(objective.profile))} "
        f"models x the tuned law, P1..P4 and the baselines over {horizon:g} s) ...",
        file=sys.stderr,
    )
    t1 = time.perf_counter()
    try:
        with stopped_by_signals(caught):
            rows = report.report_rows(full, result.configs, result.mode, horizon=horizon)
    except KeyboardInterrupt:
        name = signal.Signals(caught[0]).name if caught else "Ctrl-C"
        print(f"lyapopt: interrupted ({name}) in the report: {paths['out']} and {paths['history']} are written, the report is not", file=sys.stderr)
        return 128 + (caught[0] if caught else signal.SIGINT)
    report_s = time.perf_counter() - t1
    met = report.targets_met(rows, objective.profile)
    budget_curve = {
        f"{s}": report.best_at(result.history, s) for s in CHECKPOINTS if s <= opts.budget_s * 1.001
    }
    doc = {
        "rows": report.json_rows(rows),
        "targets_met": met,
        "tuned": {k: v for k, v in vfile_doc["controller"].items()},
        "family": vfile_doc["family"],
        "params": vfile_doc["params"],
        **({"matrix": vfile_doc["matrix"]} if "matrix" in vfile_doc else {}),  # quadratic families
        "J": vfile_doc["J"],
        "search": search,
        "best_objective_at_s": budget_curve,
        "seconds": {"search": round(search_s, 3), "report": round(report_s, 3)},
    }
    import json

    with open(paths["report"], "w") as fh:
        json.dump(doc, fh, indent=2)
        fh.write("\n")
    if args.format == "json":
        emit(json.dumps(doc, indent=2) + "\n", None)
        return 0
    print(render(rows, "table", REPORT_COLUMNS), end="")
    c = vfile_doc["controller"]
    print(
        f"\ntuned ({c['mode']}): gamma = {c['gamma']:.4g}, k1 = {c['k1']:.4g}, k2 = {c['k2']:.4g}, "
        f"eps = {2 * math.pi / c['omega']:.4g} s, J = {vfile_doc['J']:.4f}; objective {result.value:.4f} s "
        f"({objective.statistic}, T = {objective.horizon:g} s) after {result.generations} generations, "
        f"{search['runs']} runs in {result.seconds:.0f} s"
    )
    if result.init_value:
        scored = ", ".join(f"{v:.4f} s ({m.value})" for m, v in result.init_value.items())
        print(f"--init {args.init} on this objective: {scored}; best {result.value:.4f} s")
    print("best objective by budget: " + ", ".join(f"{k} s: {v:.4f}" for k, v in budget_curve.items()))
    print("targets: " + ", ".join(f"{m} {'met' if ok else 'NOT met'}" for m, ok in met.items()))
    print(f"wall time: search {search_s:.0f} s (budget {opts.budget_s:g} s), report {report_s:.0f} s")
    print("wrote " + ", ".join(paths[k] for k in ("out", "report", "history", "plot")))
    return 0

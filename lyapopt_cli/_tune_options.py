"""The flags of ``lyapopt tune`` checked at the boundary and turned into the search's objects:
the Space, the Objective (starts, tolerances, robots, the law's options) and the TuneOptions, and
the output paths (docs/tune.md). ``_tune`` declares the flags and runs the search.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os

from lyapopt import defaults
from lyapopt.errors import InputError
from lyapopt.validate import number_in

from ._common import (
    CLIError,
    overrides_given,
    parse_estimator_gain,
    parse_float,
    parse_heading_margin,
    robot_from_args,
)


def _ranged(text: str, flag: str, lo: float, hi: float, *, open_lo: bool = False) -> float:
    return number_in(parse_float(text, flag), f"{flag}:", lo, hi, open_lo=open_lo, error=CLIError)


def tune_options(args: argparse.Namespace):
    """Validate every flag at the boundary; returns (space, objective, options, paths, the report
    horizon). The flags are checked in a fixed order, so that the first bad one is named."""
    from controllers.tune import Space, TuneOptions

    budget = _ranged(args.budget_s, "--budget-s", 0.0, 1e7, open_lo=True)
    horizon = _ranged(args.T, "--T", 1.0, 600.0)
    t_obj = _ranged(args.objective_T, "--objective-T", 1.0, horizon)
    dt = _ranged(args.dt_ctrl, "--dt-ctrl", 1e-4, 0.01)
    kappa = None if args.kappa_max is None else _ranged(args.kappa_max, "--kappa-max", 1.0, 1e6, open_lo=True)
    objective = _objective(args, t_obj, dt)
    space = Space(
        kappa_max=kappa, dt_ctrl=dt, block=objective.block, lateral=args.family == "lateral", quartic=args.family == "sos"
    )
    modes = ("sampling", "continuous") if args.mode == "both" else (args.mode,)
    if args.law != "gradient":
        space, modes = _peer_space(args, objective), ("sampling",)
    from controllers.controller import needs_continuous

    asked = args.estimator_gain if args.estimator_gain not in (None, "none") else None
    if needs_continuous(True, "sampling" if args.mode == "sampling" else "continuous", "clip", asked):
        raise CLIError("--estimator-gain: needs the continuous mode (--mode continuous or both)")
    init = None
    if args.init is not None:
        init, stop = start_point(args.init, space)
        objective = dataclasses.replace(objective, stop=stop)  # the file's own rule, which it is written with
    if args.max_generations is not None and args.max_generations < 1:
        raise CLIError(f"--max-generations must be an integer >= 1, got {args.max_generations}")
    opts = TuneOptions(
        budget_s=budget, modes=modes, population=args.population, seed=args.seed, init=init,
        max_generations=args.max_generations,
    )  # fmt: skip
    return space, objective, opts, _paths(args), horizon


def _peer_space(args: argparse.Namespace, objective):
    """The search space of a peer law (``--law``), refusing the flags that are the gradient law's."""
    from controllers.tune.peers import peer_space, stop_radius

    for flag, given in (
        ("--init", args.init is not None), ("--mode", args.mode != "both"), ("--kappa-max", args.kappa_max is not None),
    ):  # fmt: skip
        if given:
            raise CLIError(f"{flag}: is the gradient law's; --law {args.law} has no V and no mode")
    return peer_space(args.law, CLIError, stop_radius(objective.tol_position, objective.stop))


def _objective(args: argparse.Namespace, t_obj: float, dt: float):
    """The Objective of the flags (docs/tune.md, Objective): the starts, the tolerances, the
    robots and the law's options, over the objective horizon ``t_obj`` at the period ``dt``."""
    from controllers.tune import Objective, get_starts

    weight = _ranged(args.chattering_weight, "--chattering-weight", 0.0, 1e3)
    tol_p = _ranged(args.tol_position, "--tol-position", 0.0, 1.0, open_lo=True)
    tol_h = _ranged(args.tol_heading, "--tol-heading", 0.0, math.pi, open_lo=True)
    robot = robot_from_args(args)
    _check_counts(args, dt)
    try:
        starts = get_starts(args.starts)
    except (ValueError, OSError) as exc:
        raise CLIError(f"--starts: {exc}") from None
    robots = _robots(args, robot, dt)
    return Objective(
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


def _check_counts(args: argparse.Namespace, dt: float) -> None:
    """The population, the plants and the realism samples within their ranges, and the 10 ms
    block a whole number of controller periods ``dt``."""
    if args.population < 4 or args.population > 1024:
        raise CLIError(f"--population: must be in [4, 1024], got {args.population}")
    if args.plants < 1 or args.plants > 64:
        raise CLIError(f"--plants: must be in [1, 64], got {args.plants}")
    if args.realism_samples < 1 or args.realism_samples > 64:
        raise CLIError(f"--realism-samples: must be in [1, 64], got {args.realism_samples}")
    if abs(round(0.01 / dt) * dt - 0.01) > 1e-9:
        raise CLIError(f"--dt-ctrl: 0.01 s must be a whole number of controller periods, got {args.dt_ctrl}")


def _robots(args: argparse.Namespace, robot, dt: float) -> tuple:
    """The robots of the objective (docs/tune.md): the profile and/or it in the field
    (--score-under), the plant family drawn around the last of them (--plants), and with --realism
    the samples around its pose and latency fields."""
    from controllers.tune import field_robot, plant_family, realism_samples

    bases = {"profile": (robot,), "field": (field_robot(robot),), "both": (robot, field_robot(robot))}
    robots = bases[args.score_under]
    around = robots[-1]  # the field robot under the default --score-under
    robots = robots + plant_family(around, args.plants, args.seed, dt, _stated_errors(args))[1:]
    if args.realism:
        robots = robots + realism_samples(around, args.realism_samples, args.seed, dt)[1:]
    return robots


def _paths(args: argparse.Namespace) -> dict[str, str]:
    """The output files: --out and the report, history and plot, by default beside it."""
    stem = os.path.splitext(args.out)[0]
    return {
        "out": args.out,
        "report": args.report or f"{stem}.report.json",
        "history": args.history or f"{stem}.history.csv",
        "plot": args.plot or f"{stem}.history.png",
    }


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


def start_point(path: str, space):
    """The point z of the space that a V file's V and gains decode to, and the file's stop rule
    (``--init``)."""
    import numpy as np

    from controllers.spec import file_spec
    from controllers.tune.space import lateral_fraction
    from lyapopt import vfile

    try:
        vf = vfile.load(path)
        spec = file_spec(vf) if "controller" in vf.raw else None
    except vfile.VFileError as exc:
        raise CLIError(f"--init: {exc}") from None
    # the quadratic and sos families start from a quadratic or lateral V's x^T P x and gains (c dropped)
    takes = ("lateral",) if space.lateral else ("quadratic", "lateral")
    if vf.family.name not in takes or spec is None:
        raise CLIError(
            f"--init: {path} must hold a {' or '.join(takes)} V with a controller section (--family), "
            f"got family {vf.family.name}{'' if spec else ' without one'}"
        )
    p, g = {k: float(np.asarray(v)) for k, v in vf.params.items()}, spec.gains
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
    return z, spec.stop

"""``lyapopt evaluate FILE``: the closed loop of a V file's controller over a start set and noise
seeds on a plant (docs/commands.md, "lyapopt evaluate"; the logic is ``controllers.evaluation``);
``lyapopt evaluate [FILE] --system NAME``: another driftless system under the law of
``controllers.driftless`` on the ideal plant (docs/math.md section 7)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

from controllers.driftless import DEFAULTS as DRIFTLESS_DEFAULTS
from lyapopt import stoprule, vfile
from lyapopt.defaults import START_SET_HELP
from lyapopt.errors import InputError
from lyapopt.jsonsafe import json_safe
from lyapopt.validate import number_in

from ._common import (
    STOP_HELP,
    CLIError,
    add_robot_options,
    check_writable,
    emit,
    overrides_given,
    parse_float,
    parse_floats,
    render,
    robot_from_args,
    stop_rule_of,
)

SPHERE_HELP = "sphere[:COUNT[,RADIUS[,SEED]]] (default sphere: 4n points, radius 1, seed 0; docs/commands.md)"
DRIFTLESS_ONLY = ("v_diag", "gamma", "eps", "k1", "mode", "dt_ctrl", "substeps", "tol")
MAX_SEEDS = 1000
MAX_SEED = 2**31 - 1
COLUMNS = (
    "seed", "converged", "median t_conv", "worst t_conv", "stops inside", "farthest rest (mm)",
    "median t_stop", "median ratio", "worst ratio",
)  # fmt: skip


def add_parser(sub) -> None:
    p = sub.add_parser(
        "evaluate",
        help="the closed loop of a V file's controller over a start set, noise seeds and a plant",
        description="Run the controller a V file records (its 'controller' section: gains, mode, period, "
        "tolerances, stop rule and the profile it predicts with) from every start of a start set under each "
        "noise seed on a plant, and print per seed and pooled: converged, median and worst t_conv, stops "
        "inside, farthest rest, median t_stop and the ratio to the rotate-drive-rotate reference "
        "(docs/commands.md). Another system (--system NAME, or the one FILE names) runs the law of "
        "controllers/driftless.py on the ideal plant from a sphere of starts (docs/math.md section 7).",
    )
    p.add_argument(
        "file", metavar="FILE", nargs="?",
        help="V file: for the unicycle one with a 'controller' section (e.g. examples/tuned.json), required; "
        "for another system (--system) optional, its V (the file must name that system)",
    )  # fmt: skip
    p.add_argument(
        "--system",
        help="the system (lyapopt.systems.SYSTEMS; default the one FILE names, else unicycle): another "
        "system than the unicycle runs the law of controllers/driftless.py on the ideal plant",
    )
    p.add_argument(
        "--starts",
        help=f"the start set: {START_SET_HELP} (default ring32); another system: {SPHERE_HELP}",
    )
    p.add_argument(
        "--seeds",
        help=f"noise seeds: N (1..{MAX_SEEDS}: seeds 0..N-1) or a list S1,S2,... of distinct integers in "
        f"[0, {MAX_SEED}] ('5,': seed 5 alone) (default 1: seed 0; the unicycle only)",
    )
    add_robot_options(p, default_text="the profile the V file records, the controller's own")
    p.add_argument(
        "--plant",
        choices=("kinematic", "mujoco"),
        help="the kinematic model of the robot profile (default) or the MuJoCo Burger behind its firmware "
        "path (docs/physics-plant.md; the unicycle only)",
    )
    p.add_argument(
        "--field",
        action="store_true",
        help="the robot in the field (controllers.tune.field_robot: its own command latency or 30 ms, 1 mm pose "
        "noise, 20 Hz poses, the motor phase drawn); the override flags apply on top",
    )
    p.add_argument("--T", default="60", help="horizon, s (default 60)")
    p.add_argument("--stop", choices=stoprule.STOP_RULES, default="file", help=STOP_HELP)
    p.add_argument("--format", choices=("table", "json"), default="table", help="output format")
    p.add_argument("--out", help="also write the JSON document to this file")
    p.add_argument("--plot", metavar="FILE.png", help="PNG with every start's path and the rest positions")
    p.set_defaults(controller="gradient")  # for the MuJoCo plant's checks shared with simulate
    _add_driftless_options(p)


def _add_driftless_options(p) -> None:
    """The options of another system than the unicycle (docs/commands.md, "lyapopt evaluate")."""
    d = DRIFTLESS_DEFAULTS
    p.add_argument("--V-diag", dest="v_diag", metavar="C1,...,CN", help="another system: V = sum_i c_i x_i^2")
    p.add_argument("--gamma", help=f"another system: the law's gain gamma > 0 (default {d['gamma']:g})")
    p.add_argument("--eps", help=f"another system: the base oscillation's period eps = 2 pi / omega, s (default {d['eps']:g})")
    p.add_argument("--k1", help=f"another system: k1 > 0, k2 = 4 / k1 (default {d['k1']:g})")
    p.add_argument("--mode", choices=("sampling", "continuous"), help=f"another system: the closed loop's mode (default {d['mode']})")
    p.add_argument("--dt-ctrl", help=f"another system: the controller period, s; sampling: it divides eps (default {d['dt_ctrl']:g})")
    p.add_argument("--substeps", help=f"another system: RK4 steps per controller period (default {d['substeps']})")
    p.add_argument("--tol", help=f"another system: the tolerance on the Euclidean |x| (default {d['tol']:g})")


def parse_seeds(text: str) -> tuple[int, ...]:
    """--seeds: N (seeds 0..N-1) or a comma list of distinct seeds (a trailing comma allowed)."""
    allowed = f"expected N in 1..{MAX_SEEDS} (seeds 0..N-1) or a list S1,S2,... of distinct integers in [0, {MAX_SEED}]"
    parts = [p.strip() for p in text.split(",")]
    if len(parts) > 1 and parts[-1] == "":
        parts = parts[:-1]
    try:
        values = [int(p) for p in parts]
    except ValueError:
        raise CLIError(f"--seeds: {allowed}, got {text!r}") from None
    if "," not in text:
        if not 1 <= values[0] <= MAX_SEEDS:
            raise CLIError(f"--seeds: {allowed}, got {text!r}")
        return tuple(range(values[0]))
    if (
        len(values) > MAX_SEEDS
        or len(set(values)) != len(values)
        or not all(0 <= v <= MAX_SEED for v in values)
    ):
        raise CLIError(f"--seeds: {allowed}, got {text!r}")
    return tuple(values)


def _plant_robot(args: argparse.Namespace, vf):
    """The plant: --robot (else the V file's profile), in the field with --field, then the override
    flags."""
    from controllers.evaluation import plant_profile
    from controllers.profiles import get_profile

    base = get_profile(args.robot) if args.robot else None
    base = plant_profile(vf, base, args.field)
    return robot_from_args(argparse.Namespace(**{**vars(args), "robot": None}), base)


def _time(value) -> str:
    """A time or a ratio for the table: 'never' where it did not happen (inf)."""
    return "never" if value is None or not math.isfinite(value) else f"{value:.3f}"


def _row(label: str, s: dict, count: int) -> dict[str, str]:
    """A table row (COLUMNS) of a summary (``controllers.evaluation.summary``) over ``count`` runs."""
    stopped = s["stopped"]
    cells = (
        label,
        f"{s['converged']}/{count}",
        _time(s["median_t_conv"]),
        _time(s["worst_t_conv"]),
        f"{100 * s['stops_inside']:.1f} % of {stopped}" if stopped else "no stop",
        f"{1e3 * s['farthest_rest']:.2f}",
        _time(s["median_t_stop"]),
        _time(s["median_ratio"]),
        _time(s["worst_ratio"]),
    )
    return dict(zip(COLUMNS, cells))


def _spread_row(spread: dict, seeds: int) -> dict[str, str]:
    def pm(key: str, digits: int) -> str:
        m, sd = spread[key]["mean"], spread[key]["std"]
        return "never" if not math.isfinite(m) else f"{m:.{digits}f} ± {sd:.{digits}f}"

    cells = (f"mean ± std ({seeds})", pm("converged", 2), pm("median_t_conv", 3), pm("worst_t_conv", 3))
    return dict(zip(COLUMNS, cells))


def table(doc: dict, path: str, starts: str) -> str:
    """The per-seed rows, the pooled row and, over two or more seeds, the mean ± std row, under a
    line saying what ran."""
    n = doc["start_count"]
    head = (
        f"{path}: controller predicting with {doc['controller_profile']}; plant {doc['plant']} "
        f"{doc['robot']}; {starts} ({n} starts); seeds {', '.join(map(str, doc['seeds']))}; T {doc['horizon']:g} s; "
        f"tolerance {1e3 * doc['tol_position']:g} mm, {doc['tol_heading']:g} rad; times in s, 'never': not reached\n"
    )
    rows = [_row(str(s["seed"]), s, n) for s in doc["per_seed"]]
    rows.append(_row("pooled", doc["pooled"], doc["pooled"]["runs"]))
    if doc["spread"]:
        rows.append(_spread_row(doc["spread"], len(doc["seeds"])))
    return head + "".join(line.rstrip() + "\n" for line in render(rows, "table", COLUMNS).splitlines())


def _checked(args: argparse.Namespace):
    """The V file, the start set, the seeds, the plant's profile and the horizon, each refused in
    one line naming its flag."""
    from controllers.evaluation import controller_of_file
    from controllers.starts import get_starts

    from ._simulate import _check_physics_plant

    check_writable(args.plot, "--plot", args.force)
    check_writable(args.out, "--out", args.force)
    seeds = parse_seeds(args.seeds)
    horizon = number_in(parse_float(args.T, "--T"), "--T:", 1e-3, 1e5, unit="s", error=CLIError)
    try:
        vf = vfile.load(args.file)
        rule = controller_of_file(vf, args.file).stop
    except InputError as exc:
        raise CLIError(f"FILE: {exc}") from None
    if args.stop != "file":  # the V file's controller with another stop rule
        from lyapopt.stoprule import stop_rule_json

        section = {**vf.raw["controller"], "stop": stop_rule_json(stop_rule_of(args.stop, rule))}
        vf = dataclasses.replace(vf, raw={**vf.raw, "controller": section})
    try:
        starts = get_starts(args.starts)
    except (ValueError, OSError) as exc:
        raise CLIError(f"--starts: {exc}") from None
    if args.field and args.plant == "mujoco":
        raise CLIError(
            "--field: the MuJoCo plant has no pose rate (poses every update); use --plant kinematic, or "
            "--plant mujoco --command-latency 0.03 --pose-noise 0.001 for its latency and noise"
        )
    try:
        robot = _plant_robot(args, vf)
    except InputError as exc:
        raise CLIError(str(exc) if str(exc).startswith("--") else f"--robot: {exc}") from None
    _check_physics_plant(args, robot)
    return vf, starts, seeds, robot, horizon


def run(args: argparse.Namespace) -> int:
    """The unicycle: the V file's controller on a robot (below); another system: the law of
    controllers/driftless.py on the ideal plant (:func:`_run_driftless`)."""
    system = _system_of(args)
    if system.name != "unicycle":
        return _run_driftless(args, system)
    for dest in DRIFTLESS_ONLY:
        if getattr(args, dest) is not None:
            raise CLIError(
                f"{_flag(dest)}: applies to another system than the unicycle (--system); the unicycle runs the "
                "controller its V file records"
            )
    if args.file is None:
        raise CLIError("FILE: the unicycle runs the controller a V file records: give FILE (e.g. examples/tuned.json)")
    args.starts = args.starts or "ring32"
    args.seeds = args.seeds or "1"
    args.plant = args.plant or "kinematic"
    return _run_unicycle(args)


def _flag(dest: str) -> str:
    return "--V-diag" if dest == "v_diag" else "--" + dest.replace("_", "-")


def _system_of(args: argparse.Namespace):
    """--system, else the system FILE names, else (no FILE, or one that does not load: the unicycle
    path names its error) the unicycle."""
    from lyapopt.systems import UNICYCLE, get_system

    if args.system is not None:
        try:
            return get_system(args.system)
        except InputError as exc:
            raise CLIError(f"--system: {exc}") from None
    if args.file is None:
        return UNICYCLE
    try:
        return vfile.load(args.file).problem.system
    except InputError:
        return UNICYCLE


def _run_unicycle(args: argparse.Namespace) -> int:
    from controllers.evaluation import evaluate_file, plot_paths

    vf, starts, seeds, robot, horizon = _checked(args)

    def progress(runs, s, i) -> None:
        print(
            f"evaluate: seed {runs.seed} ({i + 1}/{len(seeds)}): {s['converged']}/{s['starts']} converged, "
            f"median t_conv {_time(s['median_t_conv'])} s, worst {_time(s['worst_t_conv'])} s ({runs.wall_s:.1f} s)",
            file=sys.stderr,
        )

    try:
        ev = evaluate_file(
            vf, starts, seeds, robot, horizon, args.plant, keep_paths=bool(args.plot), progress=progress
        )
    except InputError as exc:  # the controllers' validators
        raise CLIError(str(exc)) from None
    doc = {"file": args.file, "starts": args.starts, **ev.document()}
    text = json.dumps(json_safe(doc), indent=2) + "\n"
    if args.out:
        emit(text, args.out)
    if args.plot:
        plot_paths(args.plot, ev, args.file)
        print(f"wrote {args.plot}", file=sys.stderr)
    sys.stdout.write(text if args.format == "json" else table(doc, args.file, args.starts))
    return 0


# -- another system than the unicycle: controllers/driftless.py on the ideal plant ----------------


def _refuse_robot_flags(args: argparse.Namespace, system) -> None:
    """The flags of the unicycle's robot, seeds and plot: one line naming the first one given."""
    why = f"system {system.name} runs on the ideal plant dx/dt = sum_i u_i f_i(x), "
    given = [("--robot", args.robot is not None, "no robot profile")]
    given += [(f"--{flag}", True, "no robot profile") for flag in overrides_given(args)]
    given += [
        ("--plant", args.plant is not None, "not a robot's plant"),
        ("--field", args.field, "no field"),
        ("--seeds", args.seeds is not None, "no noise to seed (the sphere of starts has its own seed: --starts)"),
        ("--plot", args.plot is not None, "no plot (the paths of R^n)"),
    ]
    for flag, bad, what in given:
        if bad:
            raise CLIError(f"{flag}: applies to the unicycle's robot; {why}{what}")


def parse_sphere(text: str | None, n: int):
    """--starts for another system: sphere[:COUNT[,RADIUS[,SEED]]] (controllers.driftless.sphere_starts)."""
    from controllers.driftless import sphere_starts

    text = "sphere" if text is None else text
    kind, _, rest = text.partition(":")
    values = parse_floats(rest, "--starts") if rest else []
    if kind != "sphere" or len(values) > 3 or any(v != int(v) for v in values[::2]):
        raise CLIError(f"--starts: expected {SPHERE_HELP.split(' (')[0]} for system with n = {n}, got {text!r}")
    count = int(values[0]) if values else None
    radius = values[1] if len(values) > 1 else 1.0
    seed = int(values[2]) if len(values) > 2 else 0
    try:
        return sphere_starts(n, count, radius, seed)
    except (InputError, ValueError) as exc:
        raise CLIError(f"--starts: {exc}") from None


def _potential(args: argparse.Namespace, system):
    """(V, params, description): FILE's V (it must name the system), or --V-diag's quadratic."""
    from controllers.evaluation import driftless_potential

    if args.file is not None:
        if args.v_diag is not None:
            raise CLIError("--V-diag: FILE gives V already; give one of them")
        try:
            vf = vfile.load(args.file)
        except InputError as exc:
            raise CLIError(f"FILE: {exc}") from None
        if vf.problem.system.name != system.name or vf.family.n != system.n:
            raise CLIError(
                f"FILE: its V is for system {vf.problem.system.name} (n = {vf.family.n}), not {system.name} (--system)"
            )
        return driftless_potential(vf=vf)
    if args.v_diag is None:
        raise CLIError(
            f"--V-diag: system {system.name} needs V: a V file of the system (FILE) or --V-diag c1,...,c{system.n}"
        )
    weights = parse_floats(args.v_diag, "--V-diag")
    if len(weights) != system.n or not all(c > 0 for c in weights):
        raise CLIError(f"--V-diag: expected {system.n} numbers > 0 (n = {system.n}), got {args.v_diag!r}")
    return driftless_potential(weights=weights)


def _number(args: argparse.Namespace, dest: str, unit: str = "") -> float:
    """A flag's number > 0, its default where not given."""
    text = getattr(args, dest)
    value = DRIFTLESS_DEFAULTS[dest] if text is None else parse_float(text, _flag(dest))
    return number_in(value, f"{_flag(dest)}:", 0.0, open_lo=True, unit=unit, error=CLIError)


def _loop(args: argparse.Namespace, system, horizon: float):
    """The closed loop of the flags (defaults: controllers.driftless.DEFAULTS)."""
    from controllers.driftless import Loop
    from lyapopt.oscillation import GradientGains

    gamma, eps, k1 = _number(args, "gamma"), _number(args, "eps", "s"), _number(args, "k1")
    dt, tol = _number(args, "dt_ctrl", "s"), _number(args, "tol")
    substeps = DRIFTLESS_DEFAULTS["substeps"]
    if args.substeps is not None:
        try:
            substeps = int(args.substeps)
        except ValueError:
            raise CLIError(f"--substeps: expected an integer in 1..1024, got {args.substeps!r}") from None
    gains = GradientGains(gamma, k1, 4.0 / k1, 2.0 * math.pi / eps)
    mode = args.mode or DRIFTLESS_DEFAULTS["mode"]
    try:
        return Loop(system, gains, mode, dt, substeps, horizon, tol)
    except InputError as exc:
        text = str(exc)
        flag = "--dt-ctrl" if text.startswith("sampling") else "--substeps" if "substeps" in text else "--system"
        raise CLIError(f"{flag}: {text}") from None


def _run_driftless(args: argparse.Namespace, system) -> int:
    from controllers.evaluation import evaluate_driftless

    _refuse_robot_flags(args, system)
    check_writable(args.out, "--out", args.force)
    horizon = number_in(parse_float(args.T, "--T"), "--T:", 1e-3, 1e5, unit="s", error=CLIError)
    V, params, potential = _potential(args, system)
    loop = _loop(args, system, horizon)
    starts_text = args.starts or "sphere"
    starts = parse_sphere(args.starts, system.n)
    ev = evaluate_driftless(loop, V, params, starts, potential)
    s = ev.summary()
    print(
        f"evaluate: {system.name}: {s['converged']}/{s['starts']} converged, median t_conv "
        f"{_time(s['median_t_conv'])} s, worst {_time(s['worst_t_conv'])} s ({ev.wall_s:.1f} s)",
        file=sys.stderr,
    )
    doc = {"file": args.file, "starts": starts_text, **ev.document()}
    text = json.dumps(json_safe(doc), indent=2) + "\n"
    if args.out:
        emit(text, args.out)
    sys.stdout.write(text if args.format == "json" else driftless_table(doc))
    return 0


DRIFTLESS_COLUMNS = ("system", "converged", "median t_conv", "worst t_conv", "median final |x|", "largest final |x|")


def driftless_table(doc: dict) -> str:
    """One row (DRIFTLESS_COLUMNS) under a line saying what ran."""
    g, s = doc["gains"], doc["summary"]
    v = doc["V"]
    v_text = f"V {v['family']} from {doc['file']}" if v["kind"] == "file" else f"V diag({','.join(f'{c:g}' for c in v['weights'])})"
    head = (
        f"{doc['system']} on the ideal plant; {v_text}; gamma {g['gamma']:g}, k1 {g['k1']:g}, k2 {g['k2']:g}, "
        f"eps {g['eps']:g} s (frequencies {', '.join(map(str, doc['frequency_multiples']))} x 2 pi / eps); "
        f"{doc['mode']}, dt_ctrl {doc['dt_ctrl']:g} s, {doc['substeps']} RK4 steps; {doc['starts']} "
        f"({doc['start_count']} starts); T {doc['horizon']:g} s; tolerance |x| <= {doc['tol']:g}; times in s, "
        "'never': not reached\n"
    )
    cells = (
        doc["system"], f"{s['converged']}/{s['starts']}", _time(s["median_t_conv"]), _time(s["worst_t_conv"]),
        f"{s['median_final_norm']:.3g}", f"{s['farthest_rest']:.3g}",
    )  # fmt: skip
    rows = [dict(zip(DRIFTLESS_COLUMNS, cells))]
    return head + "".join(line.rstrip() + "\n" for line in render(rows, "table", DRIFTLESS_COLUMNS).splitlines())

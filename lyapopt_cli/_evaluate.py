"""``lyapopt evaluate FILE``: the closed loop of a V file's controller over a start set and noise
seeds on a plant (docs/commands.md, "lyapopt evaluate"; the logic is ``controllers.evaluation``)."""

from __future__ import annotations

import argparse
import json
import math
import sys

from lyapopt import vfile
from lyapopt.defaults import START_SET_HELP
from lyapopt.errors import InputError
from lyapopt.jsonsafe import json_safe
from lyapopt.validate import number_in

from ._common import CLIError, add_robot_options, check_writable, emit, parse_float, render, robot_from_args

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
        "(docs/commands.md).",
    )
    p.add_argument(
        "file", metavar="FILE", help="V file with a 'controller' section (e.g. examples/tuned.json)"
    )
    p.add_argument("--starts", default="ring32", help=f"the start set: {START_SET_HELP} (default ring32)")
    p.add_argument(
        "--seeds",
        default="1",
        help=f"noise seeds: N (1..{MAX_SEEDS}: seeds 0..N-1) or a list S1,S2,... of distinct integers in "
        f"[0, {MAX_SEED}] ('5,': seed 5 alone) (default 1: seed 0)",
    )
    add_robot_options(p, default_text="the profile the V file records, the controller's own")
    p.add_argument(
        "--plant",
        choices=("kinematic", "mujoco"),
        default="kinematic",
        help="the kinematic model of the robot profile (default) or the MuJoCo Burger behind its firmware "
        "path (docs/physics-plant.md)",
    )
    p.add_argument(
        "--field",
        action="store_true",
        help="the robot in the field (controllers.tune.field_robot: its own command latency or 30 ms, 1 mm pose "
        "noise, 20 Hz poses, the motor phase drawn); the override flags apply on top",
    )
    p.add_argument("--T", default="60", help="horizon, s (default 60)")
    p.add_argument("--format", choices=("table", "json"), default="table", help="output format")
    p.add_argument("--out", help="also write the JSON document to this file")
    p.add_argument("--plot", metavar="FILE.png", help="PNG with every start's path and the rest positions")
    p.set_defaults(controller="gradient")  # for the MuJoCo plant's checks shared with simulate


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

    check_writable(args.plot, "--plot")
    check_writable(args.out, "--out", args.force)
    seeds = parse_seeds(args.seeds)
    horizon = number_in(parse_float(args.T, "--T"), "--T:", 1e-3, 1e5, unit="s", error=CLIError)
    try:
        vf = vfile.load(args.file)
        controller_of_file(vf, args.file)
    except InputError as exc:
        raise CLIError(f"FILE: {exc}") from None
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

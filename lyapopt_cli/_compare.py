"""``lyapopt compare``: a robot trial (the CSV of ``lyapopt-tb3``, or a rosbag2/MCAP recording of
its pose and cmd_vel topics) against the simulator run from the same start with the same
parameters (docs/math.md sections 2 and 5): both metric sets side by side, plots of both."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from controllers.field.comparison import (
    METRICS,
    Run,
    bag_run,
    deviation,
    law_check,
    log_run,
    recorded_config,
    resimulate,
    trial_spec,
    with_mode,
)
from lyapopt.errors import InputError
from lyapopt.jsonsafe import json_safe, write_json

from ._common import (
    CLIError,
    add_robot_options,
    add_topic_options,
    check_writable,
    emit,
    newest_trial,
    parse_float,
    parse_floats,
    render,
    robot_from_args,
)

# compare's flags for the recording's parameters, for error messages
FLAGS = {"rate_hz": "--rate-hz", "goal": "--goal", "marker_offset": "--marker-offset"}


def add_parser(sub) -> None:
    p = sub.add_parser(
        "compare",
        help="compare a robot trial (lyapopt-tb3 CSV or rosbag2/MCAP) with the simulator",
        description="Re-simulate a logged trial from its start with its parameters and show real and "
        "simulated metrics side by side. A CSV of lyapopt-tb3 carries its parameters; for a rosbag2 "
        "recording give them with --preset or --V and --rate-hz (the node's defaults otherwise).",
    )
    p.add_argument(
        "log",
        help="trial CSV of lyapopt-tb3, a folder of them (its newest trial: lyapopt_trials/), a rosbag2 "
        "folder, or a .mcap / .db3 file (no metadata.yaml needed)",
    )
    p.add_argument("--preset", help="P1..P4 (rosbag2 input; default P1)")
    p.add_argument("--V", dest="vfile", help="V file (rosbag2 input): its controller section sets the gains")
    p.add_argument("--mode", choices=("sampling", "continuous"), help="override the trial's mode (default: the trial's)")
    p.add_argument("--rate-hz", help="controller rate of the trial, Hz (rosbag2 input; default 500)")
    p.add_argument("--goal", help="goal X,Y,YAW in the pose frame (rosbag2 input; default 0,0,0)")
    p.add_argument("--marker-offset", default="0", help="m, pose ahead of the axle centre (rosbag2 input)")
    add_topic_options(p)
    add_robot_options(p, noise=False, default_text="the trial's profile, else burger")  # of the re-simulation
    p.add_argument(
        "--any-commands",
        action="store_true",
        help="compare even when the recording's first second of commands is not the re-simulated law's "
        "(refused otherwise: another controller, preset or V file, or not a lyapopt-tb3 trial)",
    )
    p.add_argument("--plot", help="PNG: real and simulated path, states and inputs")
    p.add_argument("--format", choices=("table", "json"), default="table", help="output format")
    p.add_argument("--record", help="also write the JSON document to this file (the dry run's record)")
    p.add_argument("--out", help="write the comparison to this file")


def _csv_trial(args) -> tuple[dict[str, Any], Run, dict[str, float]]:
    from controllers.field import trial

    try:
        log = trial.read_trial(args.log)
    except OSError as exc:
        raise CLIError(f"{args.log}: cannot read: {exc.strerror}") from None
    if log.config.get("kind") == "excitation":
        raise CLIError(
            f"{args.log}: a log of the identification drive (lyapopt-tb3-excite), not of the controller: "
            "nothing to re-simulate; lyapopt identify reads it"
        )
    run, metrics = log_run(log)
    return {**log.config, "start_stamp": float(log.columns["stamp"][0])}, run, metrics


def _bag_config(args) -> dict[str, Any]:
    """The parameters of a recorded trial, from the flags (the node's defaults otherwise)."""
    from lyapopt.vfile import VFileError

    try:
        config = recorded_config(
            preset=args.preset or "P1",
            spec=args.vfile or "",
            rate_hz=None if args.rate_hz is None else parse_float(args.rate_hz, "--rate-hz"),
            goal=tuple(parse_floats(args.goal, "--goal")) if args.goal else (0.0, 0.0, 0.0),
            marker_offset=parse_float(args.marker_offset, "--marker-offset"),
        )
    except VFileError as exc:
        raise CLIError(f"--V: {exc}") from None
    except InputError as exc:
        message = str(exc)
        for name, flag in FLAGS.items():
            message = message.replace(name, flag, 1) if message.startswith(name) else message
        raise CLIError(message) from None
    except ValueError as exc:  # an unknown preset
        raise CLIError(f"--preset: {exc}") from None
    return with_mode(config, args.mode) if args.mode else config


def _bag_trial(args, robot) -> tuple[dict[str, Any], Run, dict[str, float]]:
    """States from the poses, in goal coordinates; t = 0 at the first non-zero command."""
    from controllers.field.recordings import read_bag

    config = _bag_config(args)
    rec = read_bag(args.log, args.pose_topic, args.cmd_topic)
    start, run, metrics = bag_run(rec, config, robot, f"{args.log} ({rec.pose_topic}, {rec.cmd_topic})")
    return {**config, "pose_topic": rec.pose_topic, "cmd_topic": rec.cmd_topic, "start_stamp": start}, run, metrics


def plot_compare(path: str, real: Run, sim: Run, spec, title: str) -> None:
    """Path, states and the two inputs with the bounds of the controller (``spec``, a
    ``controllers.spec.ControllerSpec``); real solid, simulated dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from controllers.plots import finish_path_axes, save_figure

    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5))
    ax = axes[0, 0]
    ax.plot(real.x[:, 0], real.x[:, 1], lw=0.9, label="real")
    ax.plot(sim.x[:, 0], sim.x[:, 1], "--", lw=0.9, label="simulated")
    finish_path_axes(ax, real.x[0], title)
    ax = axes[0, 1]
    for i, name in enumerate(("x1 (m)", "x2 (m)", "x3 (rad)")):
        (line,) = ax.plot(real.t_x, real.x[:, i], lw=0.9, label=f"{name} real")
        ax.plot(sim.t_x, sim.x[:, i], "--", lw=0.9, color=line.get_color(), label=f"{name} sim")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("state")
    ax.legend(loc="best", fontsize=7, ncol=2)
    for c, (i, bound, name) in enumerate(
        ((0, spec.max_linear, "u1 (m/s)"), (1, spec.max_angular, "u2 (rad/s)"))
    ):
        ax = axes[1, c]
        ax.plot(real.t_u, real.u[:, i], lw=0.5, label="real")
        ax.plot(sim.t_u, sim.u[:, i], lw=0.5, alpha=0.7, label="simulated")
        for sgn in (1, -1):
            ax.axhline(sgn * bound, color="r", ls="--", lw=1)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(name)
        ax.legend(loc="best", fontsize=8)
    save_figure(fig, axes, path)


def run(args: argparse.Namespace) -> int:
    import os

    check_writable(args.plot, "--plot", args.force)
    check_writable(args.out, "--out", args.force)
    check_writable(args.record, "--record", args.force)
    from controllers.field.recordings import is_bag

    if os.path.isdir(args.log) and not is_bag(args.log):
        args.log = newest_trial(args.log, "compare")

    kind = "rosbag2" if is_bag(args.log) else "csv"
    if kind == "rosbag2":
        from controllers.profiles import OVERRIDES

        told = args.robot or any(getattr(args, f.replace("-", "_"), None) is not None for f in OVERRIDES)
        config, real, real_metrics = _bag_trial(args, robot_from_args(args) if told else None)
    else:
        config, real, real_metrics = _csv_trial(args)
        if args.mode:  # a recording's config has it already (its start depends on the mode)
            config = with_mode(config, args.mode)
    spec = trial_spec(config)
    robot = robot_from_args(args, spec.robot)
    horizon = float(max(real.t_x[-1], real.t_u[-1]))
    sim_metrics, sim = resimulate(config, real.x[0], horizon, robot)
    dev = deviation(real, sim)
    check = law_check(real, sim, (spec.max_linear, spec.max_angular))
    if not check["matches"]:
        message = (
            f"{args.log}: the first {check['seconds']:g} s of recorded commands are not {config['source']}'s "
            f"{spec.mode.value} law (rms difference {check['rms']:.3g} of the bounds, above {check['limit']:g}): "
            "give the trial's --preset/--V/--mode/--rate-hz, or --any-commands to compare anyway"
        )
        if not args.any_commands:
            raise CLIError(message)
        print(f"warning: {message}", file=sys.stderr)
    if args.plot:
        plot_compare(args.plot, real, sim, spec, f"{config['source']}, {spec.mode.value}")
    doc = {
        "log": args.log,
        "kind": kind,
        "parameters": config,
        "start": real.x[0].tolist(),
        "start_stamp": config["start_stamp"],
        "real": json_safe({k: real_metrics[k] for k in METRICS}),
        "simulated": json_safe({k: sim_metrics[k] for k in METRICS}),
        "deviation": json_safe(dev),
        "law_check": json_safe(check),
    }
    if args.record:
        write_json(args.record, doc)
    if args.format == "json":
        emit(render(doc, "json"), args.out)  # type: ignore[arg-type]
        return 0
    rows = [{"metric": k, "real": real_metrics[k], "simulated": sim_metrics[k]} for k in METRICS]
    rows += [{"metric": f"deviation_{k}", "real": v, "simulated": ""} for k, v in dev.items()]
    rows += [{"metric": "law_check_rms", "real": check["rms"], "simulated": ""}]
    head = f"{args.log} ({kind}): {config['source']}, {spec.mode.value}, {config['rate_hz']:g} Hz, start {np.round(real.x[0], 4).tolist()}\n"
    emit(head + render(rows, "table", ["metric", "real", "simulated"]), args.out)
    return 0

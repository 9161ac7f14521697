"""``lyapopt compare``: a robot trial (the CSV of ``lyapopt-tb3``, or a rosbag2/MCAP recording of
its pose and cmd_vel topics) against the simulator run from the same start with the same
parameters (docs/math.md sections 2 and 5): both metric sets side by side, plots of both."""

from __future__ import annotations

import argparse
import math
from typing import Any, NamedTuple

import numpy as np

from controllers.simulator import Metrics, block_for

from ..jsonsafe import json_safe
from ._common import (
    CLIError,
    add_robot_options,
    add_topic_options,
    check_writable,
    emit,
    parse_float,
    parse_floats,
    render,
    robot_from_args,
)

METRICS = Metrics._fields  # the simulator's metrics, in its order


# node parameters as compare's flags, for error messages
FLAGS = {
    "spec": "--V",
    "preset": "--preset",
    "rate_hz": "--rate-hz",
    "goal": "--goal",
    "marker_offset": "--marker-offset",
}


class Run(NamedTuple):
    """A trajectory to plot: times (s) of the states x (N, 3) and of the commands u (M, 2)."""

    t_x: np.ndarray
    x: np.ndarray
    t_u: np.ndarray
    u: np.ndarray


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
        help="trial CSV of lyapopt-tb3, a rosbag2 folder, or a .mcap / .db3 file (no metadata.yaml needed)",
    )
    p.add_argument("--preset", help="P1..P4 (rosbag2 input; default P1)")
    p.add_argument("--V", dest="vfile", help="V file (rosbag2 input): its controller section sets the gains")
    p.add_argument("--mode", choices=("sampling", "continuous"), help="override the trial's mode")
    p.add_argument("--rate-hz", help="controller rate of the trial, Hz (rosbag2 input; default 500)")
    p.add_argument("--goal", help="goal X,Y,YAW in the pose frame (rosbag2 input; default 0,0,0)")
    p.add_argument("--marker-offset", default="0", help="m, pose ahead of the axle centre (rosbag2 input)")
    add_topic_options(p)
    add_robot_options(p, noise=False, default_text="the trial's profile, else burger")  # of the re-simulation
    p.add_argument("--plot", help="PNG: real and simulated path, states and inputs")
    p.add_argument("--format", choices=("table", "json"), default="table")
    p.add_argument("--out", help="write the comparison to this file")


def _csv_trial(args) -> tuple[dict[str, Any], Run, dict[str, float]]:
    from controllers import trial

    try:
        log = trial.read_trial(args.log)
    except OSError as exc:
        raise CLIError(f"{args.log}: cannot read: {exc.strerror}") from None
    c = log.columns
    x = np.stack([c["x1"], c["x2"], c["x3"]], axis=1)
    u = np.stack([c["u1"], c["u2"]], axis=1)
    u_raw = np.stack([c["u1_raw"], c["u2_raw"]], axis=1)
    # the motion metrics of the published commands as the trial's profile moves them (the
    # simulator's definition): the node logs what it published, the robot drove what arrived
    u_applied = None
    if "robot" in log.config:
        from controllers.profiles import from_json
        from controllers.robot import applied

        robot = from_json(log.config["robot"], f"{args.log}: the trial's robot profile")
        u_applied = np.asarray(applied(np.asarray(u.T), robot)).T
    cfg = log.config
    inside = None
    if "tol_position" in cfg and "tol_heading" in cfg:
        inside = np.array([trial.within(tuple(xi), cfg["tol_position"], cfg["tol_heading"]) for xi in x])
    metrics = trial.metrics_of(c["t"], u_raw, u, c["status"], c["t"][-1], x[-1], u_applied, inside)
    return {**log.config, "start_stamp": float(c["stamp"][0])}, Run(c["t"], x, c["t"], u), metrics


def _bag_config(args) -> dict[str, Any]:
    """The parameters of a recorded trial, from the flags (the node's defaults otherwise)."""
    from lyapopt_tb3.params import ParameterError, resolve

    given: dict[str, Any] = {"preset": args.preset or "P1", "spec": args.vfile or ""}
    if args.rate_hz is not None:
        given["rate_hz"] = parse_float(args.rate_hz, "--rate-hz")
    if args.goal:
        given["goal"] = parse_floats(args.goal, "--goal")
    given["marker_offset"] = parse_float(args.marker_offset, "--marker-offset")
    try:
        return resolve(given, environ={}).to_json()
    except ParameterError as exc:
        message = str(exc)
        for name, flag in FLAGS.items():
            message = message.replace(f"parameter '{name}'", flag)
        raise CLIError(message) from None


def _bag_trial(args, robot) -> tuple[dict[str, Any], Run, dict[str, float]]:
    """States from the poses, in goal coordinates; t = 0 at the first non-zero command."""
    from lyapopt_tb3.convert import goal_state

    from controllers import trial
    from controllers.laws import reached
    from controllers.recordings import read_bag
    from controllers.robot import applied

    config = _bag_config(args)
    if args.mode:
        config = {**config, "mode": args.mode}
    rec = read_bag(args.log, args.pose_topic, args.cmd_topic)
    t0 = trial_start(
        rec.t_cmd, rec.u, rec.t_pose[0], config, f"{args.log} ({rec.pose_topic}, {rec.cmd_topic})"
    )
    x = np.array([goal_state(*p, tuple(config["goal"]), config["marker_offset"]) for p in rec.pose])
    # from the last pose before the first command to the last command (then the node stopped)
    start = int(np.searchsorted(rec.t_pose, t0, side="right")) - 1
    stop = int(np.searchsorted(rec.t_pose, rec.t_cmd[-1], side="right"))
    stop = max(stop, min(start + 2, len(rec.t_pose)))  # never less than a path
    if stop - start < 2:
        raise CLIError(
            f"{args.log}: fewer than 2 poses on {rec.pose_topic} from the first command on: no path to compare"
        )
    t_x = (rec.t_pose[start:stop] - t0) * 1e-9
    x = x[start:stop]
    t_x[0] = 0.0  # the last pose before the first command is the start
    keep = rec.t_cmd >= t0
    t_u, u = (rec.t_cmd[keep] - t0) * 1e-9, rec.u[keep]
    inside = np.asarray(reached(x.T, config["tol_position"], config["tol_heading"]))
    # a recording does not say when the node decided to stop: the first pose within the tolerance
    t_goal = t_x[np.argmax(inside)] if inside.any() else math.inf
    status = np.where(t_u >= t_goal, "reached", "run")
    # motion metrics of the recorded commands as they are, or as --robot moves them when given (a
    # recording does not say which robot it drove)
    u_applied = u if robot is None else np.asarray(applied(np.asarray(u.T), robot)).T
    metrics = trial.metrics_of(t_u, u, u, status, max(t_u[-1], t_x[-1]), x[-1], u_applied)
    # t_conv: since when the poses are within the tolerance for good (the last pose inside)
    outside = np.flatnonzero(~inside)
    entered = 0 if outside.size == 0 else outside[-1] + 1
    metrics["t_conv"] = t_x[entered] if inside[-1] else math.inf
    metrics["saturated_fraction"] = math.nan  # the commands before saturation are not recorded
    return {**config, "start_stamp": t0 * 1e-9}, Run(t_x, x, t_u, u), metrics


def trial_start(t_cmd: np.ndarray, u: np.ndarray, first_pose: int, config: dict[str, Any], what: str) -> int:
    """The stamp (ns) from which a recording is re-simulated: its first non-zero command, the node's
    first, where a pose precedes it. Where the poses begin later, the first command a whole number
    of oscillation periods 2 pi / omega later for which a pose exists: the law's phase there is its
    phase at the start (docs/deploy.md, "Comparing with the simulator"); under time scaling the
    phase runs slower than the clock, so such a recording is refused."""
    moving = np.flatnonzero(np.any(u != 0, axis=1))
    if moving.size == 0:
        raise CLIError(f"{what}: no non-zero command: nothing to compare")
    first = int(t_cmd[moving[0]])
    if first >= first_pose:
        return first
    if config["mode"] == "continuous" and config.get("saturation", "clip") == "time_scale":
        raise CLIError(
            f"{what}: the poses begin {(first_pose - first) * 1e-9:.3f} s after the first command, and "
            "under time scaling the law's phase there is unknown: record the poses from before the node starts"
        )
    period = 2 * math.pi / config["omega"] * 1e9
    half_tick = 0.5e9 / config["rate_hz"]
    later = t_cmd[moving[0] :]
    for n in range(1, int((int(later[-1]) - first) // period) + 1):
        at = int(np.argmin(np.abs(later - (first + n * period))))
        if abs(later[at] - (first + n * period)) <= half_tick and later[at] >= first_pose:
            return int(later[at])
    raise CLIError(
        f"{what}: no command a whole number of oscillation periods ({period * 1e-9:g} s) after the first "
        f"one has a pose before it (the poses begin {(first_pose - first) * 1e-9:.3f} s after it): nothing to compare"
    )


def _period(config: dict[str, Any]) -> tuple[float, int]:
    """The controller period (s) and updates per block: in sampling mode 2 pi / omega must be a
    whole number of periods (the simulator's rule), so the rate is rounded to the nearest such."""
    dt = 1.0 / config["rate_hz"]
    target_block = block_for(dt)
    if config["mode"] != "sampling":
        return dt, target_block
    per_period = max(1, round(2 * math.pi / config["omega"] / dt))
    block = max(b for b in range(1, target_block + 1) if per_period % b == 0)
    return 2 * math.pi / config["omega"] / per_period, block


def resimulate(config: dict[str, Any], x0: np.ndarray, horizon: float, robot) -> tuple[dict[str, float], Run]:
    """``controllers.simulate`` from x0 with the trial's V, gains, mode, period, limits and tolerances."""
    from controllers import simulate
    from controllers.laws import controller_gains
    from controllers.profiles import from_json
    from controllers.simulator import controller_settings
    from lyapopt.candidates import get_family

    v = config["V"]
    family = get_family(v["family"], **v.get("family_options", {}))
    params = family.validate(v["params"])
    dt, block = _period(config)
    # the node predicted with its own profile, whatever the flags say the robot did
    model = from_json(config["robot"], "the trial's robot profile") if "robot" in config else None
    settings = controller_settings(
        {**config, "period": dt}, robot, max(horizon, dt * block), block=block, log=True, controller_profile=model
    )
    gains = controller_gains(config)
    metrics, traj = simulate(
        settings,
        np.asarray(x0, float)[None],
        V=family.V,
        v_params={k: np.asarray(a)[None] for k, a in params.items()},
        gains=gains,
    )
    t, x, _, u = (np.asarray(a)[0] for a in traj)
    return {k: float(np.asarray(getattr(metrics, k))[0]) for k in METRICS}, Run(t, x, t, u)


def deviation(real: Run, sim: Run) -> dict[str, float]:
    """Distance between the real and the simulated position at the real pose times (m): the
    simulation, which starts from the real start in the goal frame, interpolated at each real
    pose time up to the end of both."""
    keep = (real.t_x >= sim.t_x[0]) & (real.t_x <= sim.t_x[-1])
    t = real.t_x[keep]
    if t.size == 0:
        return {"max_m": math.nan, "rms_m": math.nan}
    xs = np.stack([np.interp(t, sim.t_x, sim.x[:, i]) for i in range(2)], axis=1)
    d = np.hypot(*(real.x[keep, :2] - xs).T)
    return {"max_m": float(d.max()), "rms_m": float(np.sqrt(np.mean(d**2)))}


def plot_compare(path: str, real: Run, sim: Run, config: dict[str, Any], title: str) -> None:
    """Path, states and the two inputs with their bounds; real solid, simulated dashed."""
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
        ((0, config["max_linear"], "u1 (m/s)"), (1, config["max_angular"], "u2 (rad/s)"))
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

    for path, what in ((args.plot, "--plot"), (args.out, "--out")):
        check_writable(path, what)
    from controllers.recordings import is_bag

    kind = "rosbag2" if is_bag(args.log) else "csv"
    if kind == "rosbag2":
        from controllers.profiles import OVERRIDES

        told = args.robot or any(getattr(args, f.replace("-", "_"), None) is not None for f in OVERRIDES)
        config, real, real_metrics = _bag_trial(args, robot_from_args(args) if told else None)
    else:
        config, real, real_metrics = _csv_trial(args)
        if args.mode:  # a recording's config has it already (its start depends on the mode)
            config = {**config, "mode": args.mode}
    from controllers.profiles import from_json

    trial_robot = from_json(config["robot"], "the trial's robot profile") if "robot" in config else None
    robot = robot_from_args(args, trial_robot)
    horizon = float(max(real.t_x[-1], real.t_u[-1]))
    sim_metrics, sim = resimulate(config, real.x[0], horizon, robot)
    dev = deviation(real, sim)
    if args.plot:
        plot_compare(args.plot, real, sim, config, f"{config['source']}, {config['mode']}")
    if args.format == "json":
        doc = {
            "log": args.log,
            "kind": kind,
            "parameters": config,
            "start": real.x[0].tolist(),
            "start_stamp": config["start_stamp"],
            "real": json_safe({k: real_metrics[k] for k in METRICS}),
            "simulated": json_safe({k: sim_metrics[k] for k in METRICS}),
            "deviation": json_safe(dev),
        }
        emit(render(doc, "json"), args.out)  # type: ignore[arg-type]
        return 0
    rows = [{"metric": k, "real": real_metrics[k], "simulated": sim_metrics[k]} for k in METRICS]
    rows += [{"metric": f"deviation_{k}", "real": v, "simulated": ""} for k, v in dev.items()]
    head = f"{args.log} ({kind}): {config['source']}, {config['mode']}, {config['rate_hz']:g} Hz, start {np.round(real.x[0], 4).tolist()}\n"
    emit(head + render(rows, "table", ["metric", "real", "simulated"]), args.out)
    return 0

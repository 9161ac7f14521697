"""``lyapopt simulate``: closed-loop runs of a preset, a V file or a baseline, with plots;
``--system NAME`` (another system than the unicycle): ``_simulate_system``."""

from __future__ import annotations

import argparse
import csv
import math

import numpy as np

from controllers.driftless import DEFAULTS as DRIFTLESS_DEFAULTS
from lyapopt import stoprule, vfile
from lyapopt.candidates import VALPHA
from lyapopt.errors import InputError
from lyapopt.jsonsafe import json_safe
from lyapopt.oscillation import SATURATIONS

from ._common import (
    STOP_HELP,
    CLIError,
    add_estimator_option,
    add_heading_margin_option,
    add_robot_options,
    check_writable,
    emit,
    parse_estimator_gain,
    parse_float,
    parse_floats,
    parse_heading_margin,
    render,
    robot_from_args,
    stop_rule_of,
)
from ._simulate_system import add_options as add_system_options
from ._simulate_system import refuse_system_flags, run_system


def add_parser(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate the closed loop (presets P1..P4, a V file, or a baseline controller)",
        description="Simulate the unicycle in closed loop with exact integration under zero-order hold "
        "at the controller period. Defaults: the published experiment (docs/math.md section 5). Another "
        "system (--system NAME) runs the law of controllers/driftless.py on the ideal plant from one start "
        "(or the starts --x0 gives; docs/math.md section 7).",
    )
    p.add_argument("--preset", help="P1..P4 (default P1; the unicycle only)")
    p.add_argument(
        "--mode", choices=("sampling", "continuous", "both"),
        help="controller mode (default both; another system: one of sampling (default) and continuous)",
    )  # fmt: skip
    p.add_argument(
        "--V", dest="vfile",
        help="V file; its 'controller' section, when present, sets the gains (another system: its V, the "
        "file must name that system)",
    )  # fmt: skip
    from controllers.controller import LAWS

    p.add_argument("--controller", choices=tuple(LAWS), default="gradient", help="control law")
    p.add_argument(
        "--x0",
        help="initial state X,Y,TH (m, m, rad; default the published -0.5,-0.5,0); another system: "
        "X1,...,XN, several starts separated by ';' (default the first of controllers.driftless.sphere_starts(n))",
    )
    p.add_argument("--T", default="60", help="horizon, s (default 60)")
    p.add_argument(
        "--dt-ctrl",
        help=f"controller period, s (default 0.0005; another system {DRIFTLESS_DEFAULTS['dt_ctrl']:g}, dividing eps "
        "in the sampling mode)",
    )
    p.add_argument(
        "--saturation",
        choices=SATURATIONS,
        help="clip (the wheels' clip) or time_scale (continuous: slow the law's time; default: the V "
        "file's, else clip)",
    )
    add_heading_margin_option(p, "the V file's, else never")
    add_estimator_option(p, "the V file's, else none")
    add_robot_options(p, default_text="the V file's profile, else burger")
    p.add_argument(
        "--plant",
        choices=("kinematic", "mujoco"),
        default="kinematic",
        help="the robot the controller runs on: the kinematic model of the profile (default) or the "
        "MuJoCo physics model of the Burger behind the profile's firmware path (docs/physics-plant.md; "
        "the gradient law only)",
    )
    p.add_argument("--stop", choices=stoprule.STOP_RULES, default="file", help=STOP_HELP)
    p.add_argument("--seed", type=int, help="seed of the pose noise (default 0; the unicycle only)")
    p.add_argument(
        "--plot", help="PNG with path, states and inputs per mode (another system: states, inputs and |x| per start)"
    )
    p.add_argument("--csv", help="CSV with one row per logged time step (every 10 ms)")
    p.add_argument("--format", choices=("table", "json"), default="table", help="output format")
    p.add_argument("--out", help="write the metrics to this file (another system: the JSON document)")
    add_system_options(p)


def _law_of(args: argparse.Namespace):
    """What to run, from the flags, the preset and the V file: (family, params, gains, modes, dt,
    tolerances, the V file's controller (a ControllerSpec) or None, x0)."""
    from controllers import GradientGains, get_preset
    from controllers.laws import check_gradient_gains, law_type

    preset = get_preset(args.preset)
    family, params = VALPHA, {"alpha": np.array(preset.alpha)}
    gamma, k1, k2, omega = preset.gamma, preset.k1, preset.k2, preset.omega
    tol = (preset.tol_position, preset.tol_heading)
    modes = ["sampling", "continuous"] if args.mode == "both" else [args.mode]
    dt = parse_float(args.dt_ctrl, "--dt-ctrl")
    ctrl = None  # the V file's controller (controllers.spec.ControllerSpec), where it records one
    if args.vfile:
        from controllers.spec import check_unicycle, file_spec

        vf = vfile.load(args.vfile)
        check_unicycle(vf, f"--V {args.vfile}")
        family, params = vf.family, vf.params
        if "controller" in vf.raw:
            ctrl = file_spec(vf)
            gamma, k1, k2, omega = ctrl.gains.gamma, ctrl.gains.k1, ctrl.gains.k2, ctrl.gains.omega
            tol = (ctrl.tol_position, ctrl.tol_heading)
            if args.mode == "both":
                modes = [ctrl.mode.value]
            dt = ctrl.period
    check_gradient_gains(gamma, k1, k2, omega)
    x0 = preset.x0
    if args.x0:
        x0 = tuple(parse_floats(args.x0, "--x0"))
        if len(x0) != 3:
            raise CLIError(f"--x0: expected X,Y,TH, got {args.x0!r}")
    law = law_type(args.controller, "--controller", CLIError)
    if not law.oscillates:
        if getattr(law, "default_gains", None) is None:
            raise CLIError(f"--controller {args.controller}: the law has no default_gains to run with")
        gains, modes = law.default_gains, ["-"]
    else:
        gains = GradientGains(gamma, k1, k2, omega, softening=ctrl.gains.softening if ctrl else 0.0)
    return family, params, gains, modes, dt, tol, ctrl, x0, preset


def _checked_options(args: argparse.Namespace, ctrl, modes) -> tuple[str, float, float | None]:
    """(saturation, heading margin, estimator gain) from the flags over the V file's controller."""
    saturation = args.saturation or (ctrl.saturation.value if ctrl else "clip")
    margin = parse_heading_margin(args.heading_margin, ctrl.heading_margin if ctrl else math.inf)
    estimator_gain = parse_estimator_gain(args.estimator_gain, ctrl.estimator_gain if ctrl else None)
    from controllers.controller import needs_continuous
    from controllers.laws import law_type

    mode = "continuous" if "continuous" in modes else "sampling"
    oscillates = law_type(args.controller).oscillates
    asked = estimator_gain if args.estimator_gain is not None else None
    if needs_continuous(oscillates, mode, "clip", asked):
        raise CLIError(
            "--estimator-gain: needs the gradient controller in continuous mode (--mode continuous or both)"
        )
    if needs_continuous(oscillates, mode, args.saturation or "clip", None):
        raise CLIError(
            "--saturation time_scale: needs the gradient controller in continuous mode (--mode continuous or both)"
        )
    return saturation, margin, estimator_gain


def _check_physics_plant(args: argparse.Namespace, robot) -> None:
    """The combinations the MuJoCo plant runs: the gradient law, poses every update with no
    latency, and no kinematic wheel model (the physics has its own: the profile's wheel dynamics
    are dropped, a flag that sets one is refused); one line naming the flag."""
    if args.plant != "mujoco":
        return
    if args.controller != "gradient":
        raise CLIError(f"--plant mujoco: runs the gradient law (a preset or --V), not --controller {args.controller}")
    from controllers.profiles import INSTANT_WHEELS, OVERRIDES

    # the profile's own wheel dynamics give way to the servo model's; a flag that sets one is refused
    dynamics = [f"--{f}" for f, (fld, _, _) in OVERRIDES.items() if fld in INSTANT_WHEELS and getattr(args, f.replace("-", "_"), None) is not None]
    unsupported = (
        ("--pose-rate-hz", robot.pose.rate_hz is not None, "poses arrive at every update"),
        ("--pose-latency", robot.pose.latency > 0, "poses have no latency"),
        (", ".join(dynamics), bool(dynamics), "the servo model sets the wheels' dynamics"),
        ("--linear-scale", robot.linear_scale != 1.0, "the physics sets the motion"),
        ("--angular-scale", robot.angular_scale != 1.0, "the physics sets the motion"),
    )
    for flag, bad, why in unsupported:
        if bad:
            raise CLIError(f"--plant mujoco: {flag} is not supported ({why}); use --plant kinematic")


def _physics_run(settings, family, params, gains, x0, robot, seed: int):
    """One run on the MuJoCo Burger (controllers.physics): its metrics (the simulator's names) and
    its logged (t, x, u_raw, u), u the base's measured motion."""
    from controllers import physics
    from controllers.controller import LawParams
    from controllers.estimator import latency_updates
    from controllers.settings import controller_of

    controller = controller_of(settings, family.V)
    one = LawParams({k: np.asarray(v, np.float64) for k, v in params.items()}, gains)
    metrics, traj = physics.simulate_physics(
        controller,
        physics.batched(one, 1),
        np.array([x0]),
        settings.horizon,
        robot,
        seed=seed,
        log=True,
        command_delay=latency_updates(robot.command_latency, settings.dt_ctrl),
        pose_noise=robot.pose.noise,
        heading_noise=robot.pose.heading_noise,
    )
    m = {k: float(v[0]) for k, v in metrics.items() if k != "stopped"}
    return m, (traj["t"][0], traj["x"][0], traj["u_raw"][0], traj["motion"][0])


def _write_csv(path: str, logs: list) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["mode", "t", "x", "y", "theta", "u1_raw", "u2_raw", "u1", "u2"])
        for mode, t, x, u_raw, u in logs:
            for i in range(len(t)):
                w.writerow([mode, f"{t[i]:.6f}", *(f"{v:.9g}" for v in (*x[i], *u_raw[i], *u[i]))])


def run(args: argparse.Namespace) -> int:
    """``lyapopt simulate``: the unicycle (no --system, or --system unicycle) below; another system:
    ``_simulate_system.run_system``."""
    if args.system is not None:
        from lyapopt.systems import get_system

        try:
            system = get_system(args.system)
        except InputError as exc:
            raise CLIError(f"--system: {exc}") from None
        if system.name != "unicycle":
            return run_system(args, system)
    refuse_system_flags(args)
    args.preset = "P1" if args.preset is None else args.preset
    args.mode = args.mode or "both"
    args.dt_ctrl = "0.0005" if args.dt_ctrl is None else args.dt_ctrl
    args.seed = 0 if args.seed is None else args.seed
    return _run_unicycle(args)


def _run_unicycle(args: argparse.Namespace) -> int:
    """The unicycle: one run per mode, its metrics beside the time reference of its start, and the
    plot, CSV and table (or JSON) of them."""
    from controllers.plots import plot_runs
    from controllers.profiles import BURGER
    from controllers.reference import ratios, reference_times
    from controllers.simulator import Metrics

    for path, what in ((args.plot, "--plot"), (args.csv, "--csv")):
        check_writable(path, what, args.force)
    check_writable(args.out, "--out", args.force)
    family, params, gains, modes, dt, tol, ctrl, x0, preset = _law_of(args)
    robot = robot_from_args(args, ctrl.profile if ctrl else BURGER)
    saturation, margin, estimator_gain = _checked_options(args, ctrl, modes)
    _check_physics_plant(args, robot)
    horizon = parse_float(args.T, "--T")
    rows, runs, logs = [], [], []
    for mode in modes:
        settings = _settings(args, mode, (saturation, margin, estimator_gain), dt, horizon, robot, tol, ctrl)
        m, traj = _one_run(args, settings, family, params, gains, x0, robot)
        t_ref = float(reference_times(np.array([x0]), robot)["rotate_drive_rotate"][0])
        m["t_reference"], m["ratio"] = t_ref, float(ratios(m["t_conv"], t_ref))
        name = preset.name if not args.vfile else args.vfile
        robot_name = robot.name if args.plant == "kinematic" else f"mujoco:{robot.name}"
        stop = stoprule.stop_rule_name(settings.stop)
        rows.append({"preset": name, "mode": mode, "controller": args.controller, "robot": robot_name, "stop": stop, **m})
        t, x, u_raw, u = traj
        label = f"{args.controller}, {mode}" if mode != "-" else args.controller
        runs.append({"label": label, "t": t, "x": x, "u": u, "t_conv": m["t_conv"]})
        logs.append((mode, t, x, u_raw, u))
    if args.plot:
        plot_runs(args.plot, runs, ctrl.profile if ctrl else robot)  # the limits the controller keeps to
    if args.csv:
        _write_csv(args.csv, logs)
    keys = ["preset", "mode", "controller", "robot", "stop", *Metrics._fields, "t_reference", "ratio"]
    if args.format == "json":
        emit(render(json_safe([{k: r[k] for k in keys} for r in rows]), "json"), args.out)
    else:
        emit(render([{k: r[k] for k in keys} for r in rows], "table", keys), args.out)
    return 0


def _settings(args: argparse.Namespace, mode: str, options, dt: float, horizon: float, robot, tol, ctrl):
    """The simulator's Settings of one mode ("-": a baseline, which runs as sampling): the law's
    ``options`` (saturation, heading margin, estimator gain) and the V file's controller ``ctrl``
    (its profile, which the controller saturates and predicts with, and its stop rule)."""
    from controllers import Settings
    from controllers.settings import of_mode
    from controllers.simulator import block_for
    saturation, margin, estimator_gain = options
    try:
        return Settings(
            controller=args.controller,
            **of_mode(mode if mode != "-" else "sampling", saturation, estimator_gain),
            dt_ctrl=dt,
            horizon=horizon,
            robot=robot,
            heading_margin=margin,
            # the controller saturates and predicts with the V file's profile, whatever the robot does
            controller_profile=ctrl.profile if ctrl else None,
            tol_position=tol[0],
            tol_heading=tol[1],
            stop=stop_rule_of(args.stop, ctrl.stop if ctrl else None),
            block=block_for(dt),
            log=True,
        )
    except ValueError as exc:
        raise CLIError(str(exc)) from None


def _one_run(args: argparse.Namespace, settings, family, params, gains, x0, robot):
    """One run from ``x0`` on the plant of --plant: its metrics (the simulator's names) and its
    logged (t, x, u_raw, u)."""
    from controllers import simulate

    if args.plant == "mujoco":
        return _physics_run(settings, family, params, gains, x0, robot, args.seed)
    metrics, traj = simulate(
        settings,
        np.array([x0]),
        V=family.V,
        v_params={k: np.asarray(v)[None] for k, v in params.items()},
        gains=gains,
        seed=args.seed,
    )
    m = {k: float(np.asarray(v)[0]) for k, v in metrics._asdict().items()}
    return m, tuple(np.asarray(a)[0] for a in traj[:4])

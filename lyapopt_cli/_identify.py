"""``lyapopt identify``: fit a robot profile to a recorded run (docs/identify.md). The recorded
command stream is replayed open loop through the profile and the chosen fields are fitted to the
recorded poses over re-anchored windows (``controllers.field.identify``)."""

from __future__ import annotations

import argparse
import json
import os
import warnings

import numpy as np

from lyapopt.jsonsafe import json_safe

from ._common import (
    CLIError,
    add_robot_options,
    add_topic_options,
    check_writable,
    newest_trial,
    parse_float,
    render,
    robot_from_args,
)

KEYS = ("rms_error_m", "max_error_m", "baseline_rms_error_m", "duration_s", "commands", "poses")


def add_parser(sub) -> None:
    from controllers.field.identify import DYNAMICS, FIELDS

    p = sub.add_parser(
        "identify",
        help="fit a robot profile to a recording (trial CSV, rosbag2 folder or .mcap)",
        description="Replay the recorded commands open loop through a robot profile and fit its "
        "command latency, wheel limit, wheel acceleration and scales to the recorded poses, over "
        "windows each restarted from the recorded pose at its start (docs/identify.md).",
    )
    p.add_argument(
        "recording",
        help="trial CSV of lyapopt-tb3, a rosbag2 folder, a .mcap / .db3 file, or a folder of trials (its newest trial-*.csv)",
    )
    add_topic_options(p)
    p.add_argument("--fit", default=",".join(FIELDS), help=f"fields to fit, comma-separated (default {','.join(FIELDS)}; the wheel dynamics {','.join(DYNAMICS)} when named)")
    p.add_argument("--window", default="1.5", help="s, length of the re-anchored windows (default 1.5)")
    p.add_argument("--step", default="0.004", help="s, replay step (default 0.004)")
    p.add_argument("--heading-weight", default="0.1", help="m/rad, weight of the heading residual (default 0.1)")
    p.add_argument(
        "--bootstrap",
        default="0",
        help="refits on this many resamplings of the windows (a block bootstrap), whose spread the "
        "stated errors also cover; 0 = none, the jackknife over windows only (default 0)",
    )
    add_robot_options(p, noise=False, default_text="burger-clamp")
    p.add_argument("--format", choices=("table", "json"), default="table", help="output format")
    p.add_argument("--out", help="write the fitted profile (JSON, schema lyapopt.robot/1) to this file")
    p.add_argument("--plot", help="PNG: recorded and replayed paths, position error over time")


def _positive(text: str, what: str, hi: float) -> float:
    v = parse_float(text, what)
    if not (0 < v <= hi):
        raise CLIError(f"{what} must be in (0, {hi:g}], got {v:g}")
    return v


def recording_path(path: str) -> str:
    """``path``, or for a folder that is not a rosbag2 recording its newest trial (one line on
    stderr naming it)."""
    from controllers.field.recordings import is_bag

    if not os.path.isdir(path) or is_bag(path):
        return path
    return newest_trial(path, "identify")


def plot_identify(path: str, fit, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from controllers.plots import save_figure

    d = fit.plot
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    ax = axes[0]
    ax.plot(d["pose"][:, 0], d["pose"][:, 1], lw=1.2, label="recorded")
    ax.plot(d["whole"][:, 0], d["whole"][:, 1], "--", lw=0.9, label="replayed, fitted")
    ax.plot(d["baseline_whole"][:, 0], d["baseline_whole"][:, 1], ":", lw=0.9, label="replayed, unfitted")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax = axes[1]
    c = d["counted"]
    ax.plot(d["tau"][c], d["window_error"][c] * 1000, lw=0.8, label="fitted (windows)")
    ax.plot(d["tau"][c], d["baseline_window_error"][c] * 1000, lw=0.8, alpha=0.7, label="unfitted (windows)")
    whole = np.hypot(*(d["whole"][:, :2] - d["pose"][:, :2]).T)
    ax.plot(d["tau"], whole * 1000, lw=0.8, label="fitted (whole recording)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("position error (mm)")
    ax.legend(fontsize=8)
    save_figure(fig, axes, path)


def run(args: argparse.Namespace) -> int:
    from controllers.field.identify import identify
    from controllers.field.recordings import read_recording
    from controllers.profiles import BURGER_CLAMP

    fields, window, step, weight, replicates = _options(args)
    # the fit models a clamp, not the ROS 2 servo's refusal of a goal (docs/identify.md): it
    # starts from the clamping Burger unless --robot names another
    base = robot_from_args(args, default=BURGER_CLAMP)
    path = recording_path(args.recording)
    rec = read_recording(path, args.pose_topic, args.cmd_topic)
    fit = identify(rec, base, fields, step=step, window=window, heading_weight=weight, replicates=replicates)
    _warn(fit, base)
    _write(args, fit, path)
    if args.format == "json":
        print(json.dumps(json_safe(_json_doc(fit, rec, path)), indent=2, default=float, allow_nan=False))
        return 0
    r = fit.report
    head = (
        f"{path} ({rec.kind}, {rec.clock} clock): {r['poses']} poses on {rec.pose_topic}, "
        f"{r['commands']} commands on {rec.cmd_topic}, {r['duration_s']:.2f} s, {r['windows']} windows of {window:g} s\n"
    )
    rows = _rows(fit, base, fields)
    print(head + render(rows, "table", ["field", "start", "fitted", "stderr", "determined"]) + _tail(fit, base, rec), end="")
    return 0


def _options(args: argparse.Namespace) -> tuple[tuple[str, ...], float, float, float, int]:
    """(fields, window, step, heading weight, bootstrap replicates) of the flags, checked; the
    --plot and --out files checked writable first."""
    from controllers.field.identify import parse_fields

    check_writable(args.plot, "--plot", args.force)
    check_writable(args.out, "--out", args.force)
    fields = parse_fields(args.fit)
    window = _positive(args.window, "--window", 600.0)
    step = _positive(args.step, "--step", 0.1)
    weight = parse_float(args.heading_weight, "--heading-weight")
    if weight < 0:
        raise CLIError(f"--heading-weight must be >= 0, got {weight:g}")
    replicates = parse_float(args.bootstrap, "--bootstrap")
    if not (replicates == int(replicates) and (replicates == 0 or 2 <= replicates <= 1000)):
        raise CLIError(f"--bootstrap must be 0 or a whole number in [2, 1000], got {args.bootstrap}")
    return fields, window, step, weight, int(replicates)


def _warn(fit, base) -> None:
    """One warning line for the firmware limits dropped, one per field not determined."""
    r = fit.report
    if r["contradicted"]:
        why = "; ".join(f"{f}: {reason}" for f, reason in r["contradicted"].items())
        warnings.warn(
            f"identify: the recorded robot does not run the firmware path of {base.name} ({why}): "
            f"dropped {', '.join(r['contradicted'])} (written as none)",
            stacklevel=1,
        )
    for f, why in fit.unobservable.items():
        warnings.warn(f"identify: {f} is not determined ({why}): {r['written'][f]['note']}", stacklevel=1)


def _write(args: argparse.Namespace, fit, path: str) -> None:
    """The fitted profile to --out, the figure to --plot."""
    from controllers import profiles

    if args.out:
        # the stated errors (those of values written at the fit's too), which tune draws its plants within
        loose = {f: w["stderr"] for f, w in fit.report["written"].items() if "stderr" in w}
        profiles.save(fit.profile, args.out, {**fit.stderr, **loose})
    if args.plot:
        plot_identify(args.plot, fit, f"{path}: {fit.profile.name}")


def _json_doc(fit, rec, path: str) -> dict:
    """--format json: the profile, the report's KEYS first, then the rest, and the recording."""
    r = fit.report
    doc = {"profile": fit.profile.to_json(), **{k: r[k] for k in KEYS}}
    doc.update({k: v for k, v in r.items() if k not in doc})
    doc["recording"] = {"path": path, "kind": rec.kind, "pose_topic": rec.pose_topic, "cmd_topic": rec.cmd_topic, "clock": rec.clock, "skipped": [list(s) for s in rec.skipped]}
    return doc


def _rows(fit, base, fields) -> list[dict]:
    """The table's row per field: the start's value, the fitted or written one, determined or not."""
    r = fit.report
    rows = []
    for f in fields:
        if f in fit.values:
            rows.append({"field": f, "start": _start_text(base, f), "fitted": fit.values[f], "stderr": fit.stderr[f], "determined": "yes"})
        else:
            w = r["written"][f]
            shown = "kept" if w["from"] == "start" else _start_text(fit.profile, f)
            rows.append({"field": f, "start": _start_text(base, f), "fitted": shown, "stderr": "-", "determined": f"no ({w['from']})"})
    return rows


def _tail(fit, base, rec) -> str:
    """The lines under the table: the replay errors, the unmoved commands, the limits dropped, the
    fields not determined and what was written, the topics not read."""
    r = fit.report
    tail = (
        f"\nwindow position error: rms {r['rms_error_m'] * 1000:.2f} mm, max {r['max_error_m'] * 1000:.2f} mm "
        f"(unfitted {base.name}: rms {r['baseline_rms_error_m'] * 1000:.2f} mm, max {r['baseline_max_error_m'] * 1000:.2f} mm)\n"
        f"whole recording from its first pose: rms {r['whole_rms_error_m'] * 1000:.2f} mm "
        f"(unfitted {r['baseline_whole_rms_error_m'] * 1000:.2f} mm)\n"
        f"commands while the robot did not move: {r['unmoved_commands']} ({r['unmoved_s']:.2f} s), "
        f"{r['unmoved_explained']} of them still in the fitted replay\n"
    )
    if r["contradicted"]:
        tail += f"not the firmware path of {base.name} (dropped, written as none):\n" + "".join(
            f"  {f}: {why}\n" for f, why in r["contradicted"].items()
        )
    if fit.unobservable:
        tail += "unobservable (written as the recording supports):\n" + "".join(
            f"  {f}: {why}; {r['written'][f]['note']}\n" for f, why in fit.unobservable.items()
        )
        if r["fit_rms_error_m"] is not None:
            tail += (
                f"window position error as the fit measures it (windows shifted by their offsets): written profile "
                f"{r['profile_fit_rms_error_m'] * 1000:.2f} mm, the fit with them where it held them "
                f"{r['fit_rms_error_m'] * 1000:.2f} mm\n"
            )
    if rec.skipped:
        tail += f"topics not read: {', '.join(f'{t} ({m})' for t, m in rec.skipped)}\n"
    return tail


def _start_text(base, field: str) -> str:
    value = getattr(base, field)
    return "none" if value is None else f"{value:.6g}"

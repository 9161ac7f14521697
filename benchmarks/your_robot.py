"""Your robot, not ours (docs/tune.md, "Tune for your robot"): the loop a user runs, end to end,
on a simulated Burger whose fields the tools are not told.

1. ``drive``: lyapopt-tb3-excite drives lyapopt-tb3-sim (the ROS 2 Burger, ``burger``, with the
   HIDDEN fields below) through the identification drive, in real time over ROS 2.
2. ``identify``: ``lyapopt identify`` of the drive's trial log, started from ``burger``: the
   fitted profile with its stated errors.
3. ``tune``: ``lyapopt tune --robot robot.json --init FILE --budget-s BUDGET --statistic S``, each
   of TUNES: the shipped file warm-started on the fitted robot under ``cvar`` (tune's default) and
   under ``mean``, and the first's output resumed under ``mean``.
4. ``evaluate``: ``lyapopt evaluate`` of each tuned file and of the shipped file on the hidden
   robot itself (the plant; each controller predicts with the profile its file records), in the
   field (the hidden robot's own 40 ms, 1 mm pose noise, poses at 20 Hz, motor phase drawn),
   ring32, 4 noise seeds.

Every stage writes its outputs in ``--out`` (default benchmarks/records/your_robot/) and is
skipped when they exist, so a stopped run goes on where it stopped. The record is
benchmarks/records/your_robot.json (held by tests/test_your_robot.py and rendered into
docs/tune.md).

    python benchmarks/your_robot.py [--budget-s 600] [--seeds 4] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "benchmarks" / "records" / "your_robot.json"
SHIPPED = ROOT / "examples" / "tuned.json"
# the robot the tools are not told: a Burger on the ROS 2 firmware whose commands arrive 40 ms
# late, whose wheels follow at 0.7 m/s^2 and whose wheels are 3 % small and 3 % wide
HIDDEN = {"command_latency": 0.04, "wheel_acceleration": 0.7, "linear_scale": 0.97, "angular_scale": 1.03}


BEGIN, END = "<!-- your_robot table -->", "<!-- end your_robot table -->"
PAGE = ROOT / "docs" / "tune.md"


def _seconds(v) -> str:
    return "never" if v is None else f"{v:.3f}"


def _pm(figure: dict) -> str:
    """mean +- sd over seeds; "never" where a seed has a start that never converged (null)."""
    return "never" if figure["mean"] is None else f"{figure['mean']:.3f} +- {figure['std']:.3f}"


def render(record: dict) -> str:
    """docs/tune.md's table of the record: each file on the hidden robot in the field."""
    rows = [
        "| file (tune) | controller predicts with | converged | median t_conv (s) | worst t_conv (s) | stops inside | farthest rest |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, doc in record["evaluate"].items():
        pooled, spread = doc["pooled"], doc["spread"]
        median = _pm(spread["median_t_conv"])
        worst = f"{_pm(spread['worst_t_conv'])} (max {_seconds(pooled['worst_t_conv'])})"
        rows.append(
            f"| {name} | {doc['controller_profile']} | {pooled['converged']}/{pooled['runs']} | {median} | {worst} "
            f"| {pooled['stops_inside']:.0%} | {pooled['farthest_rest'] * 1000:.2f} mm |"
        )
    fit = record["identify"]
    told = ", ".join(
        f"{f} {fit['profile'][f]:.4g}" + (f" +- {fit['stderr'][f]:.2g}" if f in fit["stderr"] else "")
        + ("" if f in fit["determined"] else " (not determined alone: written at the fit's)")
        + f" (hidden {record['hidden'][f]:g})"
        for f in record["hidden"]
    )
    lines = ["", f"identify: {told}; window error {fit['rms_error_m'] * 1000:.2f} mm."]
    for name, tune in record["tune"].items():
        lines.append(
            f"tune {name!r}: {tune['budget_s']:g} s, --statistic {tune['statistic']}"
            + "".join(f" {flag}" for flag in tune.get("flags", []))
            + f", --init the {tune['init']} file: "
            f"objective {tune['best_objective']:.3f} s ({tune['mode']}), the {tune['init']} file's own on it "
            f"{tune['init_objective']:.3f} s."
        )
    return "\n".join([BEGIN, *rows, *lines, END])


def write_page(record: dict) -> None:
    text = PAGE.read_text()
    start, end = text.index(BEGIN), text.index(END) + len(END)
    PAGE.write_text(text[:start] + render(record) + text[end:])


def _env() -> dict[str, str]:
    """The children's environment: a free ROS domain on this machine only, as ``lyapopt dry-run``
    isolates its nodes, with this checkout and its robot package on the path."""
    from lyapopt_cli._dryrun import free_domain, isolated_env

    env = isolated_env(os.environ, free_domain(), str(ROOT / "deploy"))
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env["PYTHONPATH"]])
    return env


def drive(out: Path, duration: float) -> Path:
    """The identification drive over ROS 2; the trial CSV."""
    from controllers.field.trial import trials_in
    from lyapopt_cli._dryrun import ros_args

    folder = out / "drive"
    done = trials_in(str(folder))
    if done:
        return Path(done[-1])
    folder.mkdir(parents=True, exist_ok=True)
    env = _env()
    topics = {"odom_topic": "/yr/odom", "pose_topic": "/yr/pose", "cmd_topic": "/yr/cmd_vel"}
    sim = {"clock_factor": 1.0, "rate_hz": 500.0, "x0": [0.4, -1.0, 1.0], "robot": "burger", "stamped": True,
           **topics, **HIDDEN}  # fmt: skip
    excite = {"use_sim_time": True, "duration": duration, "radius": 0.5, "pose_source": "odom",
              "pose_topic": "/yr/odom", "cmd_topic": "/yr/cmd_vel", "stamped": True, "log_dir": str(folder)}  # fmt: skip
    py = sys.executable
    robot = subprocess.Popen([py, "-m", "lyapopt_tb3.sim", *ros_args(sim)], env=env, stdout=open(folder / "sim.log", "w"), stderr=subprocess.STDOUT)
    try:
        node = subprocess.run([py, "-m", "lyapopt_tb3.excite", *ros_args(excite)], env=env, timeout=duration + 120,
                              stdout=open(folder / "excite.log", "w"), stderr=subprocess.STDOUT)  # fmt: skip
        if node.returncode != 0:
            raise SystemExit(f"drive: the excitation node ended with {node.returncode}; see {folder / 'excite.log'}")
    finally:
        robot.send_signal(signal.SIGINT)
        try:
            robot.wait(20)
        except subprocess.TimeoutExpired:
            robot.kill()
    return Path(trials_in(str(folder))[-1])


def _lyapopt(*argv: str, log: Path) -> None:
    """``lyapopt ARGV``: its stdout in ``log``, its stderr beside it (``log`` with .log)."""
    t0 = time.perf_counter()
    err = log.with_suffix(".log")
    with open(log, "w") as fh, open(err, "w") as eh:
        code = subprocess.run([sys.executable, "-m", "lyapopt_cli", *argv], env=_env(), stdout=fh, stderr=eh).returncode
    if code != 0:
        raise SystemExit(f"lyapopt {argv[0]} ended with {code}; see {err}")
    print(f"lyapopt {argv[0]}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)


# the tunes (each 600 s by default, each warm-started): name, statistic, the file it starts from
# (SHIPPED or another tune's name); the last resumes the first's output under the second's statistic
TUNES = (
    ("cvar", "cvar", "shipped", ()),
    ("mean", "mean", "shipped", ()),
    ("cvar then mean", "mean", "cvar", ()),
    # every start under every plant (four noise draws a start): what the mean misses, at 4 x the cost
    ("cvar then mean, every start", "mean", "cvar", ("--every-start",)),
)


def _slug(name: str) -> str:
    return name.replace(",", "").replace(" ", "-")


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget-s", type=float, default=600.0, help="s of each tune")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--record", default=str(RECORD))
    ap.add_argument("--duration", type=float, default=40.0, help="s of the identification drive")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "records" / "your_robot"))
    return ap.parse_args()


def identify(out: Path, csv: Path) -> tuple[Path, Path]:
    """``lyapopt identify`` of the drive from ``burger``: (the profile file, identify's report)."""
    robot, fit = out / "robot.json", out / "identify.json"
    if not robot.exists():
        _lyapopt("identify", str(csv), "--robot", "burger", "--out", str(robot), "--format", "json", "--force",
                 log=fit)  # fmt: skip
    return robot, fit


def tune(out: Path, robot: Path, budget_s: float) -> dict[str, Path]:
    """Each of TUNES on the fitted robot; every file by name, the shipped one first."""
    files = {"shipped": SHIPPED}
    for name, statistic, start, extra in TUNES:
        files[name] = out / f"tuned-{_slug(name)}.json"
        if not files[name].exists():
            _lyapopt("tune", "--robot", str(robot), "--init", str(files[start]), "--budget-s", f"{budget_s:g}",
                     "--statistic", statistic, *extra, "--out", str(files[name]), "--format", "json",
                     log=out / f"tune-{_slug(name)}.json")  # fmt: skip
    return files


def evaluate(out: Path, files: dict[str, Path], seeds: int) -> dict[str, dict]:
    """``lyapopt evaluate`` of every file on the hidden robot in the field; each report by name."""
    from controllers.profiles import BURGER

    truth = out / "hidden.json"
    truth.write_text(json.dumps(BURGER.replace(name="hidden", **HIDDEN).to_json(), indent=2) + "\n")
    results = {}
    for name, path in files.items():
        dest = out / f"evaluate-{_slug(name)}.json"
        if not dest.exists():
            _lyapopt("evaluate", str(path), "--robot", str(truth), "--field", "--starts", "ring32",
                     "--seeds", str(seeds), "--format", "json", "--out", str(dest), log=out / f"{dest.stem}.log")  # fmt: skip
        results[name] = json.loads(dest.read_text())
    return results


def tunes_record(out: Path, files: dict[str, Path], budget_s: float) -> dict[str, dict]:
    """The record's "tune": each tune's statistic, start, flags and objectives."""
    tunes = {}
    for name, statistic, start, extra in TUNES:
        search = json.loads((out / f"tune-{_slug(name)}.json").read_text())["search"]
        start_mode = json.loads(files[start].read_text())["controller"]["mode"]
        tunes[name] = {
            "budget_s": budget_s, "statistic": statistic, "init": start, "flags": list(extra),
            "robots": search["robots"],
            "best_objective": search["best_objective"], "init_objective": search["init_objective"][start_mode],
            "mode": json.loads(files[name].read_text())["controller"]["mode"],
        }  # fmt: skip
    return tunes


def main() -> None:
    args = parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    csv = drive(out, args.duration)
    robot, fit = identify(out, csv)
    files = tune(out, robot, args.budget_s)
    results = evaluate(out, files, args.seeds)
    fitted = json.loads(fit.read_text())
    written = json.loads(robot.read_text())
    tunes = tunes_record(out, files, args.budget_s)
    record = {
        "hidden": HIDDEN,
        "drive": {"csv": csv.name, "duration_s": args.duration},
        "identify": {
            "profile": {f: written[f] for f in HIDDEN},  # what robot.json says of the hidden fields
            "stderr": written.get("stderr", {}),  # the profile file's stated errors
            "determined": sorted(fitted["fitted"]),
            **{k: fitted.get(k) for k in ("unobservable", "rms_error_m", "fit_rms_error_m")},
        },
        "tune": tunes,
        "evaluate": {
            name: {k: doc[k] for k in ("robot", "controller_profile", "seeds", "per_seed", "pooled", "spread")}
            for name, doc in results.items()
        },
    }
    Path(args.record).write_text(json.dumps(record, indent=2) + "\n")
    if Path(args.record) == RECORD and BEGIN in PAGE.read_text():
        write_page(record)
    print(render(record))


if __name__ == "__main__":
    main()

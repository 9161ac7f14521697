"""``lyapopt dry-run``: the simulated robot (``lyapopt-tb3-sim``) and the controller node
(``lyapopt-tb3``) on a ROS domain of their own, until the node's trial summary says the goal was
reached; then ``lyapopt compare`` on that trial, in this process (docs/deploy.md, "Dry run in one
command").

Both nodes run as their own console modules in child processes (the command line never imports the
robot package, tests/test_layers.py), each in a process group of its own; whatever ends the dry
run (the goal, a child's death, the timeout, Ctrl-C or SIGTERM) stops both: SIGINT, then SIGKILL
after a grace period.
"""

from __future__ import annotations

import argparse
import datetime
import glob
import importlib.util
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from ._common import CLIError, parse_float, parse_floats, stopped_by_signals

ROS_WHEELS = ("rclpy", "geometry_msgs", "nav_msgs", "rosgraph_msgs")  # the deploy extra (pyproject.toml)
INSTALL = (
    "pip install -e '.[deploy]' (the Jazzy rclpy wheels, Python 3.11; docs/robot.md, "
    '"rclpy without a ROS installation")'
)
NODE, SIM = "lyapopt_tb3.node", "lyapopt_tb3.sim"
GRACE_S = 10.0  # s a child has to end after SIGINT before it is killed
REST_S = 10.0  # wall s the node has, after the stop, to log that the braking ramp has ended
DOMAINS = range(101, 233)  # ROS_DOMAIN_IDs tried (the tests take 1..100, tests/ros_harness.py)
POLL_S = 0.2
# a child that outlives the dry run (killed with SIGKILL, it cannot stop them) gets SIGTERM from Linux
_DEATH_SHIM = (
    "import ctypes, os, signal, sys; ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM)); "
    "os.execv(sys.executable, [sys.executable, *sys.argv[1:]])"
)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "dry-run",
        help="drive the simulated Burger with lyapopt-tb3 to the goal over ROS 2, then compare",
        description="Start lyapopt-tb3-sim and lyapopt-tb3 (use_sim_time, the simulated robot's /clock) on a "
        "free ROS domain of their own, on this machine only; wait until the node's trial says the goal was "
        "reached (and the braking ramp has ended), stop both, and print `lyapopt compare` on the trial. "
        "Exit 1, with one line saying which, when the goal was not reached in --timeout, or a node ended "
        "before it. Needs the ROS 2 wheels of the deploy extra.",
    )
    p.add_argument("spec", metavar="FILE", help="V file with a controller section (lyapopt tune)")
    p.add_argument("--preset", help="the node's preset: the gains of a V file without a controller section")
    p.add_argument(
        "--robot",
        default="burger",
        help="the simulated robot's profile (lyapopt-tb3-sim robot:=) and compare's plant; the node keeps the "
        "V file's (default burger)",
    )
    p.add_argument(
        "--plant", choices=("kinematic", "mujoco"), default="kinematic", help="the simulated robot's plant"
    )
    p.add_argument("--goal", default="0,0,0", help="goal X,Y,YAW in the odometry frame (m, m, rad)")
    p.add_argument("--x0", default="-0.5,-0.5,0", help="the simulated robot's start X,Y,YAW (m, m, rad)")
    p.add_argument("--timeout", default="120", help="wall seconds from the start to the goal, > 0")
    p.add_argument(
        "--clock-factor",
        default="1",
        help="simulated time at this multiple of real time, (0, 1000] (rate x factor steps per wall second "
        "must be within reach: about 1000 on 2 cores)",
    )
    p.add_argument("--sim-rate-hz", default="500", help="the simulated robot's steps per simulated second")
    p.add_argument("--rate-hz", help="the node's control rate, Hz (default 1 / the V file's period)")
    p.add_argument("--plot", help="compare's PNG: real and simulated path, states and inputs")
    p.add_argument("--out", help="folder for the trial and both nodes' logs (default lyapopt_dryrun/<time>/)")


def run(args: argparse.Namespace) -> int:
    """Check the inputs, run both nodes to the goal (:func:`drive`), then compare in process."""
    deploy = check_wheels()
    opts = _options(args)
    out = _out_folder(args.out, getattr(args, "force", False))
    env = isolated_env(os.environ, free_domain(), deploy)
    started = time.monotonic()
    failure, csv = drive(args, opts, out, env)
    wall = time.monotonic() - started
    if failure:
        print(f"lyapopt: dry-run: {failure} (after {wall:.1f} s; logs in {out})", file=sys.stderr)
        return 1
    print(f"dry-run: goal reached in {wall:.1f} s of wall time; trial {csv}; logs in {out}", file=sys.stderr)
    return _compare(csv, args)


# --- inputs ---------------------------------------------------------------------------------------
def check_wheels() -> str | None:
    """The ROS 2 wheels and the robot package, found without importing them: CLIError (one line,
    how to install them) when missing. Returns a folder to put on the children's PYTHONPATH where
    the robot package is only in this checkout's deploy/ (None: importable as it is)."""
    missing = [name for name in ROS_WHEELS if importlib.util.find_spec(name) is None]
    if missing:
        raise CLIError(f"dry-run needs the ROS 2 wheels ({', '.join(missing)} not installed): {INSTALL}")
    if importlib.util.find_spec("lyapopt_tb3") is not None:
        return None
    deploy = Path(__file__).resolve().parents[2] / "deploy"
    if (deploy / "lyapopt_tb3" / "node.py").exists():
        return str(deploy)
    raise CLIError(f"dry-run needs the robot package lyapopt_tb3 (lyapopt-tb3, lyapopt-tb3-sim): {INSTALL}")


def _options(args: argparse.Namespace) -> dict[str, Any]:
    """The numbers of the command line, each checked (CLIError names the flag), and the V file."""
    from lyapopt.vfile import load

    load(args.spec)  # a bad file: one line naming it and the field (the node would say the same, later)
    opts: dict[str, Any] = {}
    for flag, name in (("--goal", "goal"), ("--x0", "x0")):
        values = parse_floats(getattr(args, name), flag)
        if len(values) != 3:
            raise CLIError(f"{flag}: must be 3 numbers X,Y,YAW, got {getattr(args, name)!r}")
        opts[name] = values
    opts["timeout"] = _positive(args.timeout, "--timeout", 1e6)
    opts["clock_factor"] = _positive(args.clock_factor, "--clock-factor", 1000.0)
    opts["sim_rate_hz"] = _positive(args.sim_rate_hz, "--sim-rate-hz", 1e5)
    opts["rate_hz"] = None if args.rate_hz is None else _positive(args.rate_hz, "--rate-hz", 1e4)
    return opts


def _positive(text: str, flag: str, hi: float) -> float:
    value = parse_float(text, flag)
    if not 0 < value <= hi:
        raise CLIError(f"{flag}: must be in (0, {hi:g}], got {text}")
    return value


def _out_folder(path: str | None, force: bool) -> str:
    """``--out``, new or empty (or --force), else a new ``lyapopt_dryrun/<YYYYmmdd-HHMMSS>[-n]``."""
    if path:
        if os.path.isdir(path) and os.listdir(path) and not force:
            raise CLIError(
                f"--out: {path} is not empty (a dry run writes a folder of its own; --force to use it)"
            )
        try:
            os.makedirs(path, exist_ok=True)
        except OSError as exc:
            raise CLIError(f"--out: cannot create {path}: {exc.strerror}") from None
        return path
    stem = os.path.join("lyapopt_dryrun", datetime.datetime.now().strftime("%Y%m%d-%H%M%S"))
    for n in range(1000):
        candidate = stem if n == 0 else f"{stem}-{n}"
        try:
            os.makedirs(candidate)
            return candidate
        except FileExistsError:
            continue
    raise CLIError(f"--out: too many dry runs named {stem}")


# --- the ROS environment --------------------------------------------------------------------------
def free_domain(pid: int | None = None, taken: str | None = None) -> int:
    """A ROS_DOMAIN_ID of DOMAINS that no participant on this machine uses: Fast DDS's first
    participant of domain d takes UDP port 7410 + 250 d (metatraffic unicast), so a port that binds is
    a domain without one. Starts at one derived from the process id, skips this shell's own domain."""
    pid = os.getpid() if pid is None else pid
    taken = os.environ.get("ROS_DOMAIN_ID", "") if taken is None else taken
    for k in range(len(DOMAINS)):
        domain = DOMAINS[(pid + k) % len(DOMAINS)]
        if str(domain) != taken.strip() and _port_free(7410 + 250 * domain):
            return domain
    raise CLIError(f"dry-run: no free ROS domain in {DOMAINS.start}..{DOMAINS.stop - 1} on this machine")


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("", port))
        except OSError:
            return False
    return True


def isolated_env(environ, domain: int, deploy: str | None) -> dict[str, str]:
    """The children's environment: their own domain, discovery on this machine only (as
    tests/ros_harness.py isolates the tests), unbuffered logs, the robot package on the path."""
    env = dict(environ)
    env.update(
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        RCUTILS_LOGGING_BUFFERED_STREAM="0",
        PYTHONUNBUFFERED="1",
    )
    env.pop("ROS_STATIC_PEERS", None)
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated since Jazzy: it would override the range
    if deploy:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (deploy, env.get("PYTHONPATH", "")) if p)
    return env


def ros_args(params: dict[str, Any]) -> list[str]:
    """``--ros-args -p name:=value ...`` (doubles written with a point, lists as [a, b, c])."""

    def text(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return repr(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(repr(float(x)) for x in v) + "]"
        return str(v)

    out = ["--ros-args"]
    for name, value in params.items():
        out += ["-p", f"{name}:={text(value)}"]
    return out


def node_params(args: argparse.Namespace, opts: dict[str, Any], out: str) -> dict[str, Any]:
    """lyapopt-tb3's parameters: the V file, simulated time, the odometry, the goal, the log folder."""
    params: dict[str, Any] = {
        "spec": os.path.abspath(args.spec),
        "use_sim_time": True,
        "pose_source": "odom",
        "goal": opts["goal"],
        "log_dir": os.path.abspath(out),
    }
    if args.preset:
        params["preset"] = args.preset
    if opts["rate_hz"] is not None:
        params["rate_hz"] = opts["rate_hz"]
    return params


def sim_params(args: argparse.Namespace, opts: dict[str, Any]) -> dict[str, Any]:
    """lyapopt-tb3-sim's: the robot, the plant, the start, /clock at the clock factor."""
    return {
        "robot": args.robot,
        "plant": args.plant,
        "x0": opts["x0"],
        "clock_factor": opts["clock_factor"],
        "rate_hz": opts["sim_rate_hz"],
    }


# --- the children ---------------------------------------------------------------------------------
class Child:
    """A node in a process (group) of its own, its output in ``log``."""

    def __init__(self, name: str, module: str, params: dict[str, Any], log: str, env: dict[str, str]) -> None:
        self.name, self.log = name, log
        python = [sys.executable]
        if sys.platform.startswith("linux"):
            python += ["-c", _DEATH_SHIM]
        with open(log, "wb") as fh:
            self.proc = subprocess.Popen(
                [*python, "-m", module, *ros_args(params)],
                stdout=fh,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=env,
                start_new_session=True,
            )

    def output(self) -> str:
        try:
            with open(self.log, errors="replace") as fh:
                return fh.read()
        except OSError:
            return ""

    def last_error(self) -> str:
        """The last line that says error (else the last line) of the output."""
        lines = [line.strip() for line in self.output().splitlines() if line.strip()]
        errors = [line for line in lines if "error" in line.lower() and "[rcl]" not in line]
        return (errors or lines or ["no output"])[-1]

    def signal(self, sig: int) -> None:
        try:
            os.killpg(self.proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def finish(self, grace: float, hurry: list[int]) -> int:
        """SIGINT to the group, SIGKILL once ``grace`` s have passed or ``hurry`` has a signal; the
        exit status (negative: the signal that ended it)."""
        self.signal(signal.SIGINT)
        end = time.monotonic() + grace
        while self.proc.poll() is None and time.monotonic() < end and not hurry:
            time.sleep(0.05)
        if self.proc.poll() is None:
            self.signal(signal.SIGKILL)
        code = self.proc.wait()
        self.signal(signal.SIGKILL)  # anything the node left in its group
        return code


def stop_all(children: list[Child], grace: float = GRACE_S) -> dict[str, int]:
    """Stop the children in order (the node first: it publishes zero and writes its summary while
    the robot still listens). Ctrl-C or SIGTERM meanwhile cuts the grace short, never the stop."""
    hurry: list[int] = []
    kinds = (signal.SIGINT, signal.SIGTERM)
    before = {k: signal.signal(k, lambda signum, frame: hurry.append(signum)) for k in kinds}
    try:
        return {c.name: c.finish(grace, hurry) for c in children}
    finally:
        for k, h in before.items():
            signal.signal(k, h)


def drive(args: argparse.Namespace, opts: dict[str, Any], out: str, env: dict[str, str]) -> tuple[str, str]:
    """Both nodes until the goal is reached and the robot at rest; then both stopped, whatever
    happened. Returns (why it failed, empty when it did not; the trial CSV)."""
    children: list[Child] = []
    caught: list[int] = []
    try:
        with stopped_by_signals(caught):
            children.append(Child("lyapopt-tb3", NODE, node_params(args, opts, out), f"{out}/node.log", env))
            children.append(Child("lyapopt-tb3-sim", SIM, sim_params(args, opts), f"{out}/sim.log", env))
            failure, csv = _wait(children, out, opts["timeout"])
    finally:
        codes = stop_all(children)
    sim_report = [line for line in children[1].output().splitlines() if "simulated " in line]
    if sim_report:
        print(f"lyapopt-tb3-sim: {sim_report[-1].split(']: ', 1)[-1]}", file=sys.stderr)
    if not failure and codes.get("lyapopt-tb3", 0) != 0:
        failure = (
            f"lyapopt-tb3 ended with status {codes['lyapopt-tb3']} after the goal: {children[0].last_error()}"
        )
    return failure, csv


def _wait(children: list[Child], out: str, timeout: float) -> tuple[str, str]:
    """Until the node's summary says reached and it logs the robot at rest (or REST_S more), a
    child ends, or ``timeout`` wall seconds pass."""
    end = time.monotonic() + timeout
    reached_at = None
    csv = ""
    while True:
        for child in children:
            code = child.proc.poll()
            if code is not None:
                when = "after" if reached_at is not None else "before"
                return (
                    f"{child.name} ended with status {code} {when} the goal was reached: {child.last_error()}",
                    csv,
                )
        if reached_at is None:
            csv = reached_trial(out)
            if csv:
                reached_at = time.monotonic()
        if reached_at is not None:
            if "at rest at t = " in children[0].output() or time.monotonic() - reached_at > REST_S:
                return "", csv
        elif time.monotonic() > end:
            state = _last_state(children[0].output())
            return f"the goal was not reached within --timeout {timeout:g} s ({state})", csv
        time.sleep(POLL_S)


def reached_trial(out: str) -> str:
    """The CSV of a trial in ``out`` whose summary says reached; empty while there is none."""
    for path in sorted(glob.glob(os.path.join(glob.escape(out), "trial-*.json"))):
        try:
            with open(path) as fh:
                doc = json.load(fh)
        except (OSError, json.JSONDecodeError):
            continue  # being written
        if doc.get("reached"):
            return os.path.join(out, doc["csv"])
    return ""


def _last_state(output: str) -> str:
    """What the node's log says last about the run, for the timeout's line."""
    for key in ("stopping at t", "trial started", "no valid pose", "publishers of", "state on"):
        if key in output:
            line = output[output.rindex(key) :].splitlines()[0]
            return f"the node's last word: {line[:160]}"
    return "the node never started its trial"


def _compare(csv: str, args: argparse.Namespace) -> int:
    """``lyapopt compare CSV`` in this process, the simulated robot's profile as the plant."""
    from . import _compare as compare
    from . import build_parser

    # the dry run's record: compare's JSON document beside the trial (docs/deploy.md quotes it)
    argv = ["compare", csv, "--robot", args.robot, "--record", os.path.join(os.path.dirname(csv), "compare.json")]
    if args.plot:
        argv += ["--plot", args.plot]
    return compare.run(build_parser().parse_args(argv))

"""Argument parsing and output helpers shared by the lyapopt commands."""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import math
import os
import re
import signal
import sys
from collections.abc import Iterable, Sequence
from typing import Any

from lyapopt.domain import Box
from lyapopt.errors import InputError
from lyapopt.inputs import BoxInputs, DiffDrive, InputSet, Unbounded
from lyapopt.validate import number_in


class CLIError(InputError):
    """A bad input: reported as one line, exit status 2."""


class DefaultsFormatter(argparse.RawDescriptionHelpFormatter):
    """--help with every option's default: where an option's help does not say it, "(default X)"
    is added from its value (descriptions keep their line breaks)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        unset = default is None or default is False or default == [] or default is argparse.SUPPRESS
        if "default" in text or unset or not action.option_strings:
            return text
        return f"{text} (default {default})".lstrip()


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump), exit status 2, and every default in --help.

    Values such as ``-1,1`` (a domain interval) count as values, not as options.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", DefaultsFormatter)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\.?\d")

    def error(self, message: str) -> None:  # type: ignore[override]
        # main prints "lyapopt: error: "; a subcommand's parser adds its name, the root nothing
        command = self.prog.split(" ", 1)[1] if " " in self.prog else ""
        raise CLIError(f"{command}: {message}" if command else message)


def parse_float(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise CLIError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise CLIError(f"{what}: {text!r} must be finite")
    return value


def parse_nonnegative(text: str, what: str) -> float:
    return number_in(parse_float(text, what), f"{what}:", 0.0, error=CLIError)


def add_robot_options(p: argparse.ArgumentParser, noise: bool = True, default_text: str = "burger") -> None:
    """--robot NAME|FILE (docs/robot-profile.md) and one flag per profile field to override."""
    from controllers.profiles import OVERRIDES, PROFILES

    p.add_argument(
        "--robot",
        help=f"robot profile: {' | '.join(PROFILES)} or a profile JSON file (default {default_text})",
    )
    for flag, (_, text, _) in OVERRIDES.items():
        if noise or "noise" not in flag:
            kwargs = {"nargs": "?", "const": "0.01"} if flag == "truncate" else {}
            p.add_argument(f"--{flag}", help=f"override: {text} (default: the profile's)", **kwargs)


def add_topic_options(p: argparse.ArgumentParser) -> None:
    """--pose-topic and --cmd-topic: which topics of a recording to read (controllers.field.recordings)."""
    p.add_argument(
        "--pose-topic", help="recording: the Odometry or PoseStamped topic (default: the only one)"
    )
    p.add_argument("--cmd-topic", help="recording: the Twist or TwistStamped topic (default: the only one)")


def add_heading_margin_option(p, default_text: str) -> None:
    p.add_argument(
        "--heading-margin",
        help="rad >= 0, or 'never': the law's heading runs on through +-pi and turns back by a whole "
        f"turn beyond pi + this (docs/math.md section 2; default {default_text})",
    )


def parse_heading_margin(text: str | None, default: float = math.inf) -> float:
    """--heading-margin: a number >= 0 (rad) or 'never' (inf); None gives ``default``."""
    if text is None:
        return default
    if text.strip().lower() in ("never", "inf"):
        return math.inf
    value = parse_float(text, "--heading-margin")
    if not value >= 0:
        raise CLIError(f"--heading-margin: must be a number >= 0 rad or 'never', got {text!r}")
    return value


def add_estimator_option(p, default_text: str) -> None:
    p.add_argument(
        "--estimator-gain",
        help="a number in (0, 1], or 'none': the law sees the pose estimate, dead-reckoned from the "
        "published commands, carried across the command latency and moved by this share of the "
        f"difference at each fresh pose (continuous mode; docs/math.md section 2; default {default_text})",
    )


def parse_estimator_gain(text: str | None, default: float | None = None) -> float | None:
    """--estimator-gain: a number in (0, 1] or 'none' (no estimator); None gives ``default``."""
    if text is None:
        return default
    if text.strip().lower() in ("none", "off"):
        return None
    from lyapopt.oscillation import check_estimator_gain

    value = parse_float(text, "--estimator-gain")
    return check_estimator_gain(value, "--estimator-gain:", CLIError, off="; 'none': no estimator")


def overrides_given(args: argparse.Namespace) -> dict[str, tuple[str, str]]:
    """The profile override flags given (add_robot_options): flag -> (field, its text)."""
    from controllers.profiles import OVERRIDES

    given = {flag: getattr(args, flag.replace("-", "_"), None) for flag in OVERRIDES}
    return {flag: (OVERRIDES[flag][0], text) for flag, text in given.items() if text is not None}


def robot_from_args(args: argparse.Namespace, default=None):
    """The profile of --robot (else ``default``, else burger) with the overrides given."""
    from controllers.profiles import BURGER, OVERRIDES, get_profile, with_overrides

    profile = get_profile(args.robot) if getattr(args, "robot", None) else (default or BURGER)
    values: dict[str, float | None] = {}
    for flag, (field, text) in overrides_given(args).items():
        optional = OVERRIDES[flag][2]
        if optional and text.strip().lower() in ("none", "null"):
            values[field] = None
        else:
            values[field] = parse_nonnegative(text, f"--{flag}")
    try:
        return with_overrides(profile, values)
    except InputError as exc:
        given = ", ".join(f"--{f}" for f, (fld, _, _) in OVERRIDES.items() if fld in values)
        raise CLIError(f"{given}: {exc}") from None


def parse_floats(text: str, what: str) -> list[float]:
    parts = [p for p in text.split(",")]
    if not text or any(not p.strip() for p in parts):
        raise CLIError(f"{what}: expected comma-separated numbers, got {text!r}")
    return [parse_float(p, what) for p in parts]


def parse_domain(items: Sequence[str] | None, n: int = 3) -> Box:
    """--domain LO,HI LO,HI LO,HI (one pair per state axis); default [-1, 1]^n."""
    if not items:
        return Box.cube(1.0, n)
    if len(items) != n:
        raise CLIError(f"--domain: expected {n} intervals LO,HI (one per state axis), got {len(items)}")
    lo, hi = [], []
    for i, item in enumerate(items):
        pair = parse_floats(item, f"--domain axis {i + 1}")
        if len(pair) != 2:
            raise CLIError(f"--domain axis {i + 1}: expected LO,HI, got {item!r}")
        if not pair[0] < pair[1]:
            raise CLIError(f"--domain axis {i + 1}: interval {item!r} is empty or inverted; need LO < HI")
        lo.append(pair[0])
        hi.append(pair[1])
    return Box(tuple(lo), tuple(hi))


def parse_inputs(text: str) -> InputSet:
    """--U unbounded | box:B1,B2 | diffdrive:V,D."""
    kind, _, rest = text.partition(":")
    try:
        if kind == "unbounded" and not rest:
            return Unbounded()
        if kind == "box":
            return BoxInputs(tuple(parse_floats(rest, "--U box")))
        if kind == "diffdrive":
            vals = parse_floats(rest, "--U diffdrive")
            if len(vals) != 2:
                raise CLIError(f"--U diffdrive: expected V,D (wheel speed limit, separation), got {rest!r}")
            return DiffDrive(vals[0], vals[1])
    except ValueError as exc:
        raise CLIError(f"--U: {exc}") from None
    raise CLIError(f"--U: expected unbounded, box:B1,B2 or diffdrive:V,D, got {text!r}")


def parse_q(text: str) -> float:
    return number_in(parse_float(text, "--q"), "--q:", 0.0, open_lo=True, error=CLIError)


def check_writable(path: str | None, what: str, force: bool) -> None:
    """Fail before any work if the output file cannot be written, or if it exists and the command
    was not given ``--force`` (every output: --out, --plot, --csv, --history, --report, ...)."""
    if not path:
        return
    if not force and os.path.exists(path):
        raise CLIError(f"{what}: {path!r} exists: give --force to overwrite it, or another {what}")
    parent = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(parent):
        raise CLIError(f"{what}: directory {parent!r} does not exist")
    if not os.access(parent, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise CLIError(f"{what}: {path!r} is not writable")


def _cell(key: str, value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.1e}" if key.endswith("_err") else f"{value:.10g}"
    return str(value)


def render(rows: list[dict[str, Any]], fmt: str, columns: Iterable[str] | None = None) -> str:
    """Rows as an aligned table, JSON (the rows as they are) or CSV (flattened columns)."""
    if fmt == "json":
        return json.dumps(rows, indent=2) + "\n"
    flat = [_flatten(r) for r in rows]
    cols = list(columns) if columns is not None else list(dict.fromkeys(k for r in flat for k in r))
    if fmt == "csv":
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n", extrasaction="ignore")
        writer.writeheader()
        writer.writerows(flat)
        return buf.getvalue()
    cells = [[_cell(c, r.get(c, "")) for c in cols] for r in flat]
    widths = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(cols)]
    lines = ["  ".join(c.rjust(w) for c, w in zip(cols, widths))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(v.rjust(w) for v, w in zip(row, widths)) for row in cells]
    return "\n".join(lines) + "\n"


def _flatten(row: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in row.items():
        if isinstance(v, dict):
            out.update({f"{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    return out


def emit(text: str, out: str | None) -> None:
    """Print to stdout, or write to --out and say so on stderr."""
    if out:
        with open(out, "w") as fh:
            fh.write(text)
        print(f"wrote {out}", file=sys.stderr)
    else:
        sys.stdout.write(text)


def add_problem_options(p: argparse.ArgumentParser, rule: str) -> None:
    """--domain, --q, --U, --rule (default ``rule``, the command's), --seed, --dtype: the problem
    J_X is computed for."""
    p.add_argument(
        "--domain", nargs="+", metavar="LO,HI", help="state box, one LO,HI per axis (default [-1,1]^n, n the system's dimension)"
    )
    p.add_argument("--q", default="2", help="exponent q > 0 (default 2)")
    p.add_argument("--U", dest="inputs", default="unbounded", help="unbounded | box:B1,B2 | diffdrive:V,D")
    p.add_argument(
        "--rule",
        help=f"gauss:N | grid:N | mc:N | sobol:N (N per axis for gauss/grid, points for mc/sobol; default {rule})",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random rules (default 0)")
    p.add_argument("--dtype", choices=("float64", "float32"), default="float64", help="floating-point precision of J_X")


def add_format_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--format", choices=("table", "json", "csv"), default="table", help="output format")
    p.add_argument("--out", help="write the output to this file instead of stdout")


class Stopped(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised where a long command is, so that it ends as on Ctrl-C (its work kept)."""


@contextlib.contextmanager
def stopped_by_signals(caught: list[int]):
    """SIGTERM and SIGHUP end a long command as Ctrl-C does; the signal's number goes to ``caught``."""
    def handler(signum, frame):
        caught.append(signum)
        raise Stopped

    kinds = [getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n)]
    before = {k: signal.signal(k, handler) for k in kinds}
    try:
        yield
    finally:
        for k, h in before.items():
            signal.signal(k, h)


def newest_trial(folder: str, command: str) -> str:
    """The newest trial CSV of a folder of trials (``controllers.field.trial.trials_in``: by the start in
    its name), said in one line on stderr; CLIError naming the folder when it holds none (compare
    and identify given a folder: docs/deploy.md, "Comparing with the simulator")."""
    from controllers.field import trial

    found = trial.trials_in(folder)
    if not found:
        raise CLIError(f"{folder}: no trial-*.csv in this folder (nor a rosbag2 recording's metadata.yaml)")
    which = "its only trial" if len(found) == 1 else f"the newest of its {len(found)} trials"
    print(f"lyapopt {command}: {folder}: {which}, {found[-1]}", file=sys.stderr)
    return found[-1]


STOP_HELP = (
    "the stop rule (docs/math.md section 2, \"Stopping\"): file, the V file's where it records one, else "
    "lyapopt's default (brake within the tolerance, allowing for latency and wheels); default, lyapopt's; "
    "published, the paper's (u = 0 as soon as the pose is within the tolerance)"
)


def stop_rule_of(name: str, file_rule: Any = None) -> Any:
    """The StopRule --stop names (``file_rule``: the V file's, or None where there is none):
    ``lyapopt.stoprule.named_stop_rule``."""
    from lyapopt.stoprule import named_stop_rule

    return named_stop_rule(name, file_rule, "--stop", CLIError)

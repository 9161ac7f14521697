"""Trial logs: one CSV per trial (one row per controller update) and a JSON summary, and the
closed-loop metrics of ``controllers.metrics.Metrics`` computed from logged updates.

No rclpy here (``controllers`` never imports it): ``lyapopt compare`` and ``identify`` read these
files without ROS.

CSV layout: a first line ``# lyapopt-tb3 trial {json}`` with the resolved parameters
(``params.Config.to_json``: the controller under ``controller`` as ``ControllerSpec.to_json``
writes it, ``comparison.trial_spec`` reads it back), then a header row and the rows of ``COLUMNS``: t (s since the
trial's first update), stamp (node clock, s), source (timer | pose), status (run | stale |
reached), the state x in goal coordinates, a(x), u before and after saturation, V(x), and
pose_age_ms: wall time from the used pose's arrival at the middleware to the publish (for
source = pose rows this is the arrival-to-command latency).
"""

from __future__ import annotations

import datetime
import json
import math
import os
import re
from typing import Any, NamedTuple

import numpy as np

from lyapopt.errors import InputError
from lyapopt.jsonsafe import write_json

HEADER_PREFIX = "# lyapopt-tb3 trial "
SCHEMA = "lyapopt.trial/1"
COLUMNS = (
    "t",
    "stamp",
    "source",
    "status",
    "x1",
    "x2",
    "x3",
    "a1",
    "a2",
    "a12",
    "u1_raw",
    "u2_raw",
    "u1",
    "u2",
    "V",
    "pose_age_ms",
)
TEXT_COLUMNS = ("source", "status")
STATUSES = ("run", "stale", "reached")


class Accumulator(NamedTuple):
    """Running sums over updates, with the simulator's definitions (``controllers.simulator``):
    a command holds until the next update; only updates with status run count as motion."""

    t_prev: float = math.nan
    u_prev: tuple[float, float] = (0.0, 0.0)
    moving_prev: bool = False
    path: float = 0.0
    effort: float = 0.0
    tv: float = 0.0
    max_u1: float = 0.0
    max_u2: float = 0.0
    saturated: int = 0
    active_updates: int = 0
    active_time: float = 0.0
    t_stop: float = math.inf  # the last update whose status turned to reached: the stop decision (the latest, as the simulator's)
    t_in: float = math.inf  # since when the logged pose has been within the tolerance (inf: outside)
    t_rest: float = 0.0  # the end of the last update whose command moved the robot
    reached_prev: bool = False  # the last update's status was reached


def accumulate(
    acc: Accumulator,
    t: float,
    u_raw: tuple[float, float],
    u: tuple[float, float],
    status: str,
    u_applied: tuple[float, float] | None = None,
    inside: bool | None = None,
) -> Accumulator:
    """Add one update at time t (s): the previous command held on [t_prev, t), then this one.
    ``u`` is the published command (saturation: u != u_raw); the motion metrics (path, effort,
    chattering, largest inputs) use ``u_applied``, the motion the robot profile predicts for it
    (default u), as the simulator's metrics use the applied motion. ``inside``: whether the logged
    pose of this update is within the tolerance (:func:`within`; None: not known, t_conv stays inf)."""
    applied = u if u_applied is None else u_applied
    path, effort, active_time = acc.path, acc.effort, acc.active_time
    if not math.isnan(acc.t_prev):
        dt = t - acc.t_prev
        path += abs(acc.u_prev[0]) * dt
        effort += (acc.u_prev[0] ** 2 + acc.u_prev[1] ** 2) * dt
        active_time += dt if acc.moving_prev else 0.0
    moving = status == "run"
    saturated = moving and (abs(u[0] - u_raw[0]) > 1e-12 or abs(u[1] - u_raw[1]) > 1e-12)
    return Accumulator(
        t_prev=t,
        u_prev=(applied[0], applied[1]),
        moving_prev=moving,
        path=path,
        effort=effort,
        tv=acc.tv + abs(applied[0] - acc.u_prev[0]),
        max_u1=max(acc.max_u1, abs(applied[0])),
        max_u2=max(acc.max_u2, abs(applied[1])),
        saturated=acc.saturated + saturated,
        active_updates=acc.active_updates + moving,
        active_time=active_time,
        t_stop=t if status == "reached" and not acc.reached_prev else acc.t_stop,
        reached_prev=status == "reached",
        t_in=(acc.t_in if math.isfinite(acc.t_in) else t) if inside else math.inf,
        t_rest=t if acc.u_prev != (0.0, 0.0) and not math.isnan(acc.t_prev) else acc.t_rest,
    )


def within(x: tuple[float, float, float], tol_position: float, tol_heading: float) -> bool:
    """``controllers.laws.reached`` in plain floats (the node logs it at every update)."""
    return math.hypot(x[0], x[1]) <= tol_position and abs(math.remainder(x[2], 2 * math.pi)) <= tol_heading


def summarize(acc: Accumulator, t_end: float, x_end: tuple[float, float, float]) -> dict[str, float]:
    """The Metrics fields (t_conv, t_stop, t_rest, final_error, final_heading, path_length, effort,
    chattering, max_u1, max_u2, saturated_fraction), the last command held until t_end, x_end the
    last state. t_conv: since when the logged pose has been within the tolerance, if the run stopped
    and ends there (inf otherwise, and where the rows did not say whether it was inside); t_rest:
    the end of the last motion after the stop."""
    closed = accumulate(acc, t_end, acc.u_prev, acc.u_prev, "end") if not math.isnan(acc.t_prev) else acc
    stopped = math.isfinite(acc.t_stop)
    return {
        "t_conv": acc.t_in if stopped else math.inf,
        "t_stop": acc.t_stop,
        "t_rest": acc.t_rest if stopped else math.inf,
        "final_error": math.hypot(x_end[0], x_end[1]),
        "final_heading": abs(x_end[2]),
        "path_length": closed.path,
        "effort": closed.effort,
        "chattering": closed.tv / closed.active_time if closed.active_time > 0 else 0.0,
        "max_u1": acc.max_u1,
        "max_u2": acc.max_u2,
        "saturated_fraction": acc.saturated / max(acc.active_updates, 1),
    }


def metrics_of(
    t: np.ndarray,
    u_raw: np.ndarray,
    u: np.ndarray,
    status: np.ndarray,
    t_end: float,
    x_end,
    u_applied: np.ndarray | None = None,
    inside: np.ndarray | None = None,
) -> dict[str, float]:
    """``summarize`` over arrays of logged updates (t (N,), u_raw (N, 2), u (N, 2), status (N,),
    and optionally the applied motion u_applied (N, 2) and whether each pose is within the
    tolerance, inside (N,): see :func:`accumulate`)."""
    acc = Accumulator()
    applied = u if u_applied is None else u_applied
    for k in range(len(t)):
        ins = None if inside is None else bool(inside[k])
        acc = accumulate(acc, float(t[k]), tuple(u_raw[k]), tuple(u[k]), str(status[k]), tuple(applied[k]), ins)
    return summarize(acc, float(t_end), tuple(float(v) for v in x_end))


def new_paths(log_dir: str, now: datetime.datetime | None = None) -> tuple[str, str]:
    """(csv, json) paths for a new trial in log_dir, created if needed; never overwrites."""
    os.makedirs(log_dir, exist_ok=True)
    stem = (now or datetime.datetime.now()).strftime("trial-%Y%m%d-%H%M%S")
    for n in range(1000):
        base = os.path.join(log_dir, stem if n == 0 else f"{stem}-{n}")
        if not os.path.exists(base + ".csv"):
            return base + ".csv", base + ".json"
    raise OSError(f"log_dir {log_dir!r}: too many trials named {stem}")


# the name new_paths gives a trial: its start to the second, then -1, -2, ... within one second
TRIAL_NAME = re.compile(r"trial-(\d{8}-\d{6})(?:-(\d+))?\.csv")


def trials_in(log_dir: str) -> list[str]:
    """The trial CSVs of a log folder (``trial-*.csv``), oldest first: those named by
    ``new_paths`` by the start in their name (to the second, then -1, -2, ... within one), after
    every trial-*.csv named otherwise (by modification time); docs/deploy.md, "Trial logs"."""
    import glob

    found = [p for p in glob.glob(os.path.join(glob.escape(log_dir), "trial-*.csv")) if os.path.isfile(p)]
    return sorted(found, key=lambda p: (_name_key(os.path.basename(p)), os.path.getmtime(p)))


def _name_key(name: str) -> tuple[int, str, int]:
    """trial-STAMP.csv before trial-STAMP-1.csv before trial-STAMP-10.csv; other names first."""
    m = TRIAL_NAME.fullmatch(name)
    return (1, m.group(1), int(m.group(2) or 0)) if m else (0, "", 0)


class TrialLog:
    """Append-only CSV of one trial."""

    def __init__(self, path: str, config: dict[str, Any]) -> None:
        self.path = path
        self._fh = open(path, "x", buffering=1 << 16)
        self._fh.write(HEADER_PREFIX + json.dumps(config) + "\n")
        self._fh.write(",".join(COLUMNS) + "\n")

    def row(
        self, t: float, stamp: float, source: str, status: str, x, a, u_raw, u, V: float, age_ms: float
    ) -> None:
        numbers = (t, stamp, *x, *a, *u_raw, *u, V, age_ms)
        t, stamp, *rest = (repr(float(v)) for v in numbers)  # float(): numpy's repr is np.float64(...)
        self._fh.write(f"{t},{stamp},{source},{status}," + ",".join(rest) + "\n")

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


def write_summary(path: str, doc: dict[str, Any]) -> None:
    """Write atomically (``lyapopt.jsonsafe.write_json``)."""
    write_json(path, doc)


class Trial(NamedTuple):
    config: dict[str, Any]
    columns: dict[str, np.ndarray]  # float arrays, except source and status (str arrays)


def read_trial(path: str) -> Trial:
    """Read a trial CSV written by ``TrialLog``; ValueError names the file and what is wrong."""
    with open(path) as fh:
        first = fh.readline()
        if not first.startswith(HEADER_PREFIX):
            raise InputError(
                f"{path}: not a lyapopt-tb3 trial log (first line must start with {HEADER_PREFIX.strip()!r})"
            )
        try:
            config = json.loads(first[len(HEADER_PREFIX) :])
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: the parameter line is not valid JSON: {exc}") from None
        header = fh.readline().strip().split(",")
        if tuple(header) != COLUMNS:
            raise InputError(f"{path}: expected the columns {','.join(COLUMNS)}, got {','.join(header)}")
        rows = [line.rstrip("\n").split(",") for line in fh if line.strip()]
    if not rows:
        raise InputError(f"{path}: the trial has no updates")
    if any(len(r) != len(COLUMNS) for r in rows):
        bad = next(i for i, r in enumerate(rows) if len(r) != len(COLUMNS))
        raise InputError(f"{path}: row {bad + 3} has {len(rows[bad])} fields, expected {len(COLUMNS)}")
    cols = list(zip(*rows))
    columns = {}
    for name, values in zip(COLUMNS, cols):
        columns[name] = np.array(values) if name in TEXT_COLUMNS else np.array(values, dtype=float)
    return Trial(config, columns)

"""The identification drive (docs/identify.md, "The identification drive"): a command sequence
that determines every field ``lyapopt identify`` fits, kept within a radius of its start.

Pure functions, no ROS: :func:`plan` builds the sequence, :func:`command` says what to publish
at a time and pose; ``lyapopt-tb3-excite`` (deploy/lyapopt_tb3/excite.py) runs it on the robot.

The sequence is a list of open-loop segments, each a list of holds (u1, u2, seconds), each
starting near the centre (the pose where the drive starts):

- ``turns``: in-place turns below the wheel limit and at the box's turn rate (beyond the
  Burger's limit), from rest and reversing: the angular scale, the latency, the acceleration;
- ``straight``: out-and-back runs at 0.1 and 0.16 m/s (below the limit): the linear scale;
- ``fast``: a run at the box's speed, reversed through the start to the other side and back:
  the wheel limit (straight) and the acceleration (a full-speed reversal);
- ``steps``: short steps of 0.05 m/s and 0.6 rad/s from rest: ramps shorter than the latency, so
  that the latency is told apart from the acceleration;
- ``arc`` (three): tight arcs, one wheel beyond the limit and the other not: the limit again,
  apart from the scales;
- ``small``: commands of 0.015 and 0.025 m/s and 0.15 rad/s, which the driver truncates.

Between segments the robot returns to the centre closed loop (:func:`homing`: turn toward the
centre, drive, stop within ``tolerance``), so that open-loop errors do not add up; these commands
are recorded too and identify uses them like any other. Each segment is kept within the radius
by construction: its largest distance from where it starts is computed through
``controllers.robot.drive`` for the robots of ``ENVELOPE`` (25 % faster than commanded, turning
20 % slow or 25 % fast, wheels instant or following at 0.3 m/s^2; a latency only delays the
same path), and the straight runs are shortened until that distance plus the tolerance is
within the radius. A robot outside that envelope is caught by the node's safety stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from lyapopt.errors import InputError
from lyapopt.validate import number_in

# the robots a segment's distance from its start is computed for (docs/identify.md)
ENVELOPE = tuple(
    {"linear_scale": 1.25, "angular_scale": s, "wheel_acceleration": a}
    for s in (0.8, 1.25)
    for a in (None, 0.3)
)
MIN_TIME_SCALE = 0.5  # the holds run at least half their nominal length
MIN_RUN = 0.3  # s: the straight runs are shortened to fit the radius, down to this
SETTLE = 1.0  # s after a segment's last hold in the distance computation (the wheels coming to rest)
RETURN_TIMEOUT = 30.0  # s: a return to the centre that takes longer ends the drive


class Hold(NamedTuple):
    u1: float  # m/s
    u2: float  # rad/s
    duration: float  # s


@dataclass(frozen=True)
class Segment:
    name: str
    holds: tuple[Hold, ...]

    @property
    def duration(self) -> float:
        return sum(h.duration for h in self.holds)

    def at(self, t: float) -> tuple[float, float]:
        """The command t s into the segment (zero after its end)."""
        for h in self.holds:
            if t < h.duration:
                return h.u1, h.u2
            t -= h.duration
        return 0.0, 0.0


@dataclass(frozen=True)
class Plan:
    segments: tuple[Segment, ...]
    radius: float  # m
    tolerance: float  # m, how close to the centre a segment starts
    excursion: tuple[float, ...]  # m, each segment's largest distance from its start (ENVELOPE)
    max_linear: float
    max_angular: float

    @property
    def duration(self) -> float:
        """s, the open-loop segments (the returns between them add to it)."""
        return sum(s.duration for s in self.segments)

    def to_json(self) -> dict:
        return {
            "radius_m": self.radius,
            "tolerance_m": self.tolerance,
            "duration_s": self.duration,
            "max_linear": self.max_linear,
            "max_angular": self.max_angular,
            "segments": [
                {"name": s.name, "duration_s": s.duration, "excursion_m": e, "holds": [list(h) for h in s.holds]}
                for s, e in zip(self.segments, self.excursion)
            ],
        }


def _segments(k: float, mirror: bool, v: float, w: float, run: dict[str, float]) -> list[Segment]:
    """One cycle (eight segments) at time scale k (holds k times their nominal length); ``run``: the straight
    runs' times by segment (s, already scaled); ``mirror`` turns the other way first."""
    s = -1.0 if mirror else 1.0

    def H(u1, u2, t):
        return Hold(float(u1), float(s * u2), float(t * k))

    turns = Segment("turns", (
        H(0, 0.5, 0.6), H(0, -0.5, 0.6), H(0, 0, 0.4), H(0, 1.2, 0.8), H(0, 0, 0.4), H(0, -1.2, 0.8),
        H(0, 2.0, 0.8), H(0, -2.0, 0.8), H(0, 0, 0.4), H(0, w, 1.0), H(0, -w, 1.0), H(0, 0, 0.6),
    ))  # fmt: skip
    t1, t2 = run["straight"], run["straight_fast"]
    straight = Segment("straight", (
        Hold(0.1, 0.0, t1), H(0, 0, 0.4), Hold(-0.1, 0.0, t1), H(0, 0, 0.4),
        Hold(0.16, 0.0, t2), H(0, 0, 0.4), Hold(-0.16, 0.0, t2), H(0, 0, 0.6),
    ))  # fmt: skip
    t3 = run["fast"]
    fast = Segment("fast", (Hold(v, 0.0, t3), Hold(-v, 0.0, 2 * t3), Hold(v, 0.0, t3), H(0, 0, 0.8)))
    steps = Segment("steps", (
        H(0.05, 0, 0.3), H(0, 0, 0.3), H(-0.05, 0, 0.3), H(0, 0, 0.3), H(0.05, 0, 0.3), H(0, 0, 0.3),
        H(-0.05, 0, 0.3), H(0, 0, 0.3), H(0, 0.6, 0.3), H(0, 0, 0.3), H(0, -0.6, 0.3), H(0, 0, 0.5),
    ))  # fmt: skip
    arcs = [
        Segment("arc", (H(u1, u2, 1.2), H(0, 0, 0.8)))  # one wheel beyond the limit, the other not
        for u1, u2 in ((0.12, 2.0), (0.12, -2.0), (-0.1, 2.4))
    ]
    small = Segment("small", (
        H(0.015, 0, 1.0), H(0.025, 0, 1.0), H(-0.025, 0, 1.0), H(-0.015, 0, 1.0), H(0, 0.15, 1.0), H(0, -0.15, 1.0),
        H(0, 0, 0.3),
    ))  # fmt: skip
    return [turns, straight, fast, steps, *arcs, small]


NOMINAL_RUNS = {"straight": 1.5, "straight_fast": 1.0, "fast": 1.0}  # s at k = 1


def nominal_duration() -> float:
    """s, one cycle at time scale 1 with the nominal straight runs."""
    return sum(seg.duration for seg in _segments(1.0, False, 0.22, 2.84, NOMINAL_RUNS))


def plan(
    radius: float = 0.5,
    duration: float = 40.0,
    max_linear: float = 0.22,
    max_angular: float = 2.84,
    tolerance: float = 0.05,
    separation: float = 0.16,
) -> Plan:
    """The drive: as many cycles of the eight segments as ``duration`` (s, the open-loop part)
    holds, each hold stretched or shrunk to fill it (at least half its nominal length), the
    straight runs shortened until every segment stays within ``radius`` less ``tolerance`` of
    where it starts, for every robot of ENVELOPE. InputError names a bad argument and its range."""
    radius = number_in(radius, "radius", 0.0, 100.0, open_lo=True, unit="m")
    tolerance = number_in(tolerance, "tolerance", 0.0, radius, open_lo=True, unit="m (below the radius)")
    if not tolerance < radius:
        raise InputError(f"tolerance must be in (0, {radius:g}) m (below the radius), got {tolerance!r}")
    v = number_in(max_linear, "max_linear", 0.0, 10.0, open_lo=True, unit="m/s")
    w = number_in(max_angular, "max_angular", 0.0, 100.0, open_lo=True, unit="rad/s")
    nominal = nominal_duration()
    shortest = MIN_TIME_SCALE * nominal
    duration = number_in(duration, "duration", shortest, 3600.0, unit=f"s (one cycle at half length is {shortest:.1f} s)")
    cycles = max(1, int(duration // nominal))
    k = duration / (cycles * nominal)
    budget = radius - tolerance
    segments: list[Segment] = []
    excursion: list[float] = []
    for c in range(cycles):
        run = {name: t * k for name, t in NOMINAL_RUNS.items()}
        while True:
            cycle = _segments(k, bool(c % 2), v, w, run)
            far = excursions(cycle, separation)
            over = {seg.name for seg, e in zip(cycle, far) if e > budget}
            if not over:
                break
            if over - {"straight", "fast"} or min(run.values()) < MIN_RUN:
                shortest = excursions(_segments(k, bool(c % 2), v, w, dict.fromkeys(run, MIN_RUN)), separation)
                raise InputError(
                    f"radius must be at least {tolerance + max(shortest):.3f} m for this drive (runs of "
                    f"{MIN_RUN:g} s at up to {v:g} m/s, its arcs and turns, and the tolerance {tolerance:g} m), "
                    f"got {radius:g} m"
                )
            for name, seg in (("straight", "straight"), ("straight_fast", "straight"), ("fast", "fast")):
                if seg in over:
                    run[name] *= 0.85
        segments += cycle
        excursion += far
    return Plan(tuple(segments), radius, tolerance, tuple(excursion), v, w)


_EXCURSIONS: dict = {}


def excursions(segments, separation: float = 0.16, h: float = 0.01) -> list[float]:
    """The largest distance from its start of a robot driven by each segment (and SETTLE s of
    zero after it), over the robots of ENVELOPE: ``controllers.robot.drive`` and
    ``unicycle_step`` in steps of h, all segments and robots in one batch (one compilation)."""
    import types

    import jax
    import jax.numpy as jnp

    import lyapopt

    from ..profiles import IDEAL
    from ..robot import drive, unicycle_step

    lyapopt.configure()
    n = max(int(math.ceil((seg.duration + SETTLE) / h)) for seg in segments)
    n = 500 * int(math.ceil(n / 500))  # a few shapes only: one compilation serves many plans
    u = np.zeros((len(segments), n, 2))
    for j, seg in enumerate(segments):
        t = (np.arange(n) + 0.5) * h
        edges = np.cumsum([0.0] + [hd.duration for hd in seg.holds])
        k = np.searchsorted(edges, t, side="right") - 1
        inside = k < len(seg.holds)
        levels = np.array([[hd.u1, hd.u2] for hd in seg.holds] + [[0.0, 0.0]])
        u[j] = levels[np.where(inside, k, len(seg.holds))]
    env = {f: np.array([1e9 if e[f] is None else e[f] for e in ENVELOPE]) for f in ENVELOPE[0]}
    key = (separation, h, n)
    if key not in _EXCURSIONS:
        plain = {f: getattr(IDEAL, f) for f in ("truncate", "wheel_quantum", "dead_zone", "wheel_time_constant",
                                                   "linear_acceleration", "linear_deceleration", "angular_acceleration")}
        plain.update(separation=separation, wheel_limit=None, servo_limit=None, motor_period=0.0,
                     body_max_linear=None, body_max_angular=None)

        def one_robot(values, u):
            robot = types.SimpleNamespace(**plain, **values)

            def step(carry, uk):
                x, wheels = carry
                vel, wheels = drive(uk, wheels, robot, h)
                x = unicycle_step(x, vel, h)
                return (x, wheels), jnp.hypot(x[0], x[1])

            return jnp.max(jax.lax.scan(step, (jnp.zeros(3), jnp.zeros(4)), u)[1])

        over_segments = jax.vmap(one_robot, in_axes=(None, 0))
        _EXCURSIONS[key] = jax.jit(jax.vmap(over_segments, in_axes=(0, None)))
    far = np.asarray(_EXCURSIONS[key]({f: jnp.asarray(v) for f, v in env.items()}, jnp.asarray(u)))
    return [float(v) for v in far.max(axis=0)]


# --- running it ---------------------------------------------------------------------------


class DriveState(NamedTuple):
    """Where the drive is: ``segment`` (index into the plan's segments; len(segments): done),
    ``phase`` ("return": toward the centre before that segment, "segment", "done"), and since
    when (s) the phase runs."""

    segment: int = 0
    phase: str = "return"
    since: float = 0.0
    ended: str = ""


def homing(x: tuple[float, float, float], tolerance: float, max_linear: float, max_angular: float) -> tuple[float, float]:
    """The return to the centre, from the pose x relative to it (x, y, yaw): zero within
    ``tolerance``; else turn toward the centre (in place while the heading is off by more than
    0.3 rad) and drive at up to half the box's speed, slowing as it gets closer."""
    dist = math.hypot(x[0], x[1])
    if dist <= tolerance:
        return 0.0, 0.0
    err = math.remainder(math.atan2(-x[1], -x[0]) - x[2], 2 * math.pi)
    w = max(-0.5 * max_angular, min(0.5 * max_angular, 2.0 * err))
    if abs(err) > 0.3:
        return 0.0, w
    v = min(0.5 * max_linear, max(0.03, 0.8 * dist)) * math.cos(err)
    return v, w


def command(p: Plan, state: DriveState, t: float, x: tuple[float, float, float]) -> tuple[DriveState, tuple[float, float]]:
    """The command at time t (s) for the pose x relative to the centre (x, y, yaw), and the new
    state. A return that lasts longer than RETURN_TIMEOUT ends the drive (``ended`` says why)."""
    for _ in range(len(p.segments) + 2):
        if state.phase == "done":
            return state, (0.0, 0.0)
        if state.phase == "return":
            u = homing(x, p.tolerance, p.max_linear, p.max_angular)
            if u != (0.0, 0.0):
                if t - state.since > RETURN_TIMEOUT:
                    return state._replace(phase="done", since=t, ended="could not return to the centre"), (0.0, 0.0)
                return state, u
            if state.segment >= len(p.segments):
                return state._replace(phase="done", since=t, ended="done"), (0.0, 0.0)
            state = state._replace(phase="segment", since=t)
        seg = p.segments[state.segment]
        if t - state.since < seg.duration:
            return state, seg.at(t - state.since)
        state = DriveState(state.segment + 1, "return", t)
    return state, (0.0, 0.0)


def commands(p: Plan, h: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """The open-loop commands of the plan's segments back to back at period h (no returns): times
    (s) and commands (M, 2); for synthetic recordings (tests, benchmarks)."""
    u = [seg.at((i + 0.5) * h) for seg in p.segments for i in range(int(round(seg.duration / h)))]
    return np.arange(len(u)) * h, np.asarray(u, float)

"""The parameters of the stop rule (docs/math.md section 2, "Stopping"): how the controller brings
the robot to rest inside the goal tolerance. One definition of the fields, their defaults and
their ranges, used by the simulator, the V file, the robot node and the command line; the rule
itself is ``controllers.stopping``."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from .errors import InputError


class StopRule(NamedTuple):
    """When the controller stops and how it brakes (docs/math.md section 2, "Stopping").

    deceleration: m/s^2 per wheel, the slowest wheels the rule is safe for: the approach speed
        limit, the wheel speeds the controller believes and the braking ramp use it; None stops
        at once, the published rule (with every other field 0).
    margin: m, the position tolerance shrunk by this for the predicted resting pose.
    heading_margin: rad, likewise for the heading.
    latency: s, a command latency allowed for beyond the controller profile's.
    floor: m/s, the approach speed limit's value at the goal (above the driver's 0.01 m/s step).
    settle: s, the look again at rest: ``settle`` s after the braking ramp ends (time for wheels
        that run on longer than the rule believes), the controller averages the fresh poses of
        the next ``settle`` s and drives again if their mean is outside the tolerance, else it
        stays stopped for good; 0: stopped for good at the first stop.
    """

    deceleration: float | None = 1.0
    margin: float = 0.0025
    heading_margin: float = 0.01
    latency: float = 0.01
    floor: float = 0.02
    settle: float = 0.0

    @property
    def immediate(self) -> bool:
        """The published rule: u = 0 as soon as the pose the law sees is within the tolerance."""
        return self == IMMEDIATE


IMMEDIATE = StopRule(deceleration=None, margin=0.0, heading_margin=0.0, latency=0.0, floor=0.0)

_UNITS = {"deceleration": "m/s^2", "margin": "m", "heading_margin": "rad", "latency": "s", "floor": "m/s", "settle": "s"}
_MAX = {"deceleration": 1e3, "latency": 1.0, "floor": 1.0, "settle": 5.0}


def _number(value: Any, name: str, error: type, unit: str, hi: float, positive: bool) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or not (value > 0 if positive else value >= 0) or value > hi:
        bound = "(0" if positive else "[0"
        raise error(f"{name} must be a number in {bound}, {hi:g}] {unit}, got {value!r}")
    return float(value)


def check_stop_rule(
    rule: Any, tol_position: float, tol_heading: float, where: str = "stop", error: type = InputError
) -> StopRule:
    """``rule`` with every field in its range, the margins below the tolerances they shrink, and
    without a deceleration every field 0 (stopping at once has nothing to brake or allow for).
    Errors name ``where.field``; a ``where`` of the form "field 'x'" names "field 'x.field'"."""
    quoted = where.endswith("'")

    def field_name(name: str) -> str:
        return f"{where[:-1]}.{name}'" if quoted else f"{where}.{name}"

    if not isinstance(rule, StopRule):
        raise error(f"{where} must be a StopRule, got {type(rule).__name__}")
    out = {}
    for name, value in rule._asdict().items():
        if name == "deceleration" and value is None:
            out[name] = None
            continue
        hi = {"margin": tol_position, "heading_margin": tol_heading}.get(name, _MAX.get(name))
        out[name] = _number(value, field_name(name), error, _UNITS[name], hi, name == "deceleration")
        if name in ("margin", "heading_margin") and out[name] >= hi:
            raise error(
                f"{field_name(name)} must be below the tolerance it shrinks ({hi:g} {_UNITS[name]}), got {value!r}"
            )
    checked = StopRule(**out)
    if checked.deceleration is None and checked != IMMEDIATE:
        raise error(
            f"{where}: without a deceleration (stop at once) margin, heading_margin, latency, floor and settle must be 0, "
            f"got {checked._asdict()}"
        )
    return checked


def stop_rule_from_json(d: Any, tol_position: float, tol_heading: float, where: str, error: type = InputError) -> StopRule:
    """The StopRule of a ``controller.stop`` object (docs/vfile.md): its keys are StopRule's
    fields, each optional (its default where absent); the string "immediate" is the published rule."""
    if d == "immediate":
        return IMMEDIATE
    if not isinstance(d, dict):
        raise error(f"{where} must be an object with keys {', '.join(StopRule._fields)} or \"immediate\", got {d!r}")
    unknown = sorted(set(d) - set(StopRule._fields))
    if unknown:
        raise error(f"{where} has unknown keys {unknown}; allowed: {', '.join(StopRule._fields)}")
    return check_stop_rule(StopRule(**(StopRule()._asdict() | d)), tol_position, tol_heading, where, error)


def stop_rule_json(rule: StopRule) -> dict[str, Any] | str:
    """The ``controller.stop`` value of a rule ("immediate" for the published rule); ``settle``
    only where it is set (a file written without it reads as it was)."""
    if rule == IMMEDIATE:
        return "immediate"
    d = rule._asdict()
    return d if d["settle"] else {k: v for k, v in d.items() if k != "settle"}


STOP_RULES = ("file", "default", "published")  # the names a user picks a rule by (docs/math.md section 2)


def named_stop_rule(name: str, file_rule: StopRule | None = None, where: str = "stop", error: type = InputError) -> StopRule:
    """The rule a name picks: ``published``, the paper's (u = 0 as soon as the pose is within the
    tolerance); ``default``, lyapopt's :class:`StopRule`; ``file``, ``file_rule`` (a V file's own)
    where there is one, else the default. Another name is an ``error`` naming ``where``."""
    if name not in STOP_RULES:
        raise error(f"{where} must be one of {', '.join(STOP_RULES)}, got {name!r}")
    if name == "published":
        return IMMEDIATE
    if name == "file" and file_rule is not None:
        return file_rule
    return StopRule()


def stop_rule_name(rule: StopRule) -> str:
    """published, default or custom (a V file's own values)."""
    return "published" if rule == IMMEDIATE else "default" if rule == StopRule() else "custom"

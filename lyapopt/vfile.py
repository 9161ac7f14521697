"""The V file: a chosen candidate with everything needed to re-score and deploy it (JSON).

Schema ``lyapopt.V/1`` (docs/vfile.md):

    schema, family, family_options, params, matrix (quadratic families), system, domain, U, q,
    rule, J, J_err, constraint {kappa_max, mu, kappa, lower, upper, method, satisfied},
    search {...} (optional), provenance {lyapopt_version, command, seed, date},
    controller {...} (optional, written by the closed-loop tools)

Loading validates every field and names the offending one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .candidates import Family, get_family
from .domain import Box
from .errors import InputError
from .inputs import BoxInputs, DiffDrive, InputSet, Unbounded
from .jsonsafe import read_json, write_json
from .oscillation import SATURATIONS, check_estimator_gain, check_k1_k2, check_softening
from .problem import Problem
from .quadrature import parse_rule
from .stoprule import IMMEDIATE, StopRule, stop_rule_from_json, stop_rule_json
from .systems import get_system
from .validate import number_in

SCHEMA = "lyapopt.V/1"


class VFileError(InputError):
    """A V file that cannot be read or does not follow the schema; the message names the field."""


@dataclass(frozen=True)
class VFile:
    family: Family
    params: dict[str, np.ndarray]
    problem: Problem
    J: float
    J_err: float
    constraint: dict[str, Any]
    raw: dict[str, Any]

    @property
    def controller(self) -> dict[str, Any] | None:
        """The validated ``controller`` section (CONTROLLER_KEYS), or None when absent."""
        return parse_controller(self.raw["controller"]) if "controller" in self.raw else None


CONTROLLER_KEYS = (
    "law",
    "gamma",
    "k1",
    "k2",
    "omega",
    "mode",
    "period",
    "max_linear",
    "max_angular",
    "tol_position",
    "tol_heading",
)
# the robot profile it was tuned or scored under (docs/robot-profile.md), and how the law saturates
OPTIONAL_CONTROLLER_KEYS = ("robot", "saturation", "heading_margin", "estimator_gain", "softening", "stop")
ROBOT_SCHEMA = "lyapopt.robot/1"


def controller_section(
    *,
    gamma: float,
    k1: float,
    k2: float,
    omega: float,
    mode: str,
    period: float,
    max_linear: float,
    max_angular: float,
    tol_position: float,
    tol_heading: float,
    robot: dict[str, Any] | None = None,
    saturation: str = "clip",
    heading_margin: float = math.inf,
    estimator_gain: float | None = None,
    softening: float = 0.0,
    stop: StopRule | None = None,
) -> dict[str, Any]:
    """The ``controller`` object of a V file: the gradient-flow law (docs/math.md section 2) with its
    gains, closed-loop mode, controller period (s), input bounds and stopping tolerances, and the
    robot profile (its JSON object) it was tuned or scored under, and the heading margin of the law
    (docs/math.md section 2; written only when finite: absent means the heading unwound), and the
    pose estimator's gain (docs/math.md section 2, "The pose estimate"; absent: no estimator), and
    the stop rule (docs/math.md section 2, "Stopping"; None: the default rule, written out).
    Validated on the way out, so a written file always loads."""
    doc = {
        "law": "gradient",
        "gamma": float(gamma),
        "k1": float(k1),
        "k2": float(k2),
        "omega": float(omega),
        "mode": mode,
        "period": float(period),
        "max_linear": float(max_linear),
        "max_angular": float(max_angular),
        "tol_position": float(tol_position),
        "tol_heading": float(tol_heading),
    }
    if robot is not None:
        doc["robot"] = robot
    if saturation != "clip":
        doc["saturation"] = saturation
    if math.isfinite(heading_margin):
        doc["heading_margin"] = float(heading_margin)
    if estimator_gain is not None:
        doc["estimator_gain"] = float(estimator_gain)
    if softening:
        doc["softening"] = float(softening)
    doc["stop"] = stop_rule_json(StopRule() if stop is None else stop)
    return parse_controller(doc)


def parse_controller(d: Any) -> dict[str, Any]:
    """Validate a ``controller`` object; every error names the field and the allowed range."""
    if not isinstance(d, dict):
        raise VFileError("field 'controller' must be an object")
    unknown = sorted(set(d) - set(CONTROLLER_KEYS) - set(OPTIONAL_CONTROLLER_KEYS))
    if unknown:
        raise VFileError(
            f"field 'controller' has unknown keys {unknown}; allowed: "
            f"{', '.join(CONTROLLER_KEYS + OPTIONAL_CONTROLLER_KEYS)}"
        )
    law = _field(d, "law", str, "controller.")
    if law != "gradient":
        raise VFileError(f"field 'controller.law' must be 'gradient', got {law!r}")
    mode = _field(d, "mode", str, "controller.")
    if mode not in ("sampling", "continuous"):
        raise VFileError(f"field 'controller.mode' must be 'sampling' or 'continuous', got {mode!r}")
    out: dict[str, Any] = {"law": law, "mode": mode}
    for key in CONTROLLER_KEYS[1:]:
        if key == "mode":
            continue
        name = f"controller.{key}"
        out[key] = _finite(_field(d, key, (int, float), "controller."), name, 0.0, strict_lo=True)
    if out["period"] > 1.0:
        raise VFileError(f"field 'controller.period' must be in (0, 1] s, got {out['period']!r}")
    check_k1_k2(out["k1"], out["k2"], ("fields 'controller.k1'", "'controller.k2'"), VFileError)
    result = {key: out[key] for key in CONTROLLER_KEYS}
    if "robot" in d:
        # the profile's fields are validated by controllers.profiles.from_json where it is used;
        # here its schema, and that the law's box is the profile's
        robot = d["robot"]
        if not isinstance(robot, dict) or robot.get("schema") != ROBOT_SCHEMA:
            raise VFileError(
                f"field 'controller.robot' must be a robot profile object (schema {ROBOT_SCHEMA!r})"
            )
        for key in ("max_linear", "max_angular"):
            if robot.get(key) != result[key]:
                raise VFileError(
                    f"field 'controller.{key}' ({result[key]!r}) must equal 'controller.robot.{key}' "
                    f"({robot.get(key)!r})"
                )
        result["robot"] = robot
    if "saturation" in d:
        sat = d["saturation"]
        if sat not in SATURATIONS or (sat == "time_scale" and mode != "continuous"):
            raise VFileError(
                f"field 'controller.saturation' must be 'clip', or 'time_scale' with mode 'continuous', got {sat!r}"
            )
        result["saturation"] = sat
    if "heading_margin" in d:
        margin = d["heading_margin"]
        if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not (0 <= margin < math.inf):
            raise VFileError(
                f"field 'controller.heading_margin' must be a number in [0, inf) rad (absent: the heading "
                f"unwound), got {margin!r}"
            )
        result["heading_margin"] = float(margin)
    if "estimator_gain" in d:
        gain = check_estimator_gain(
            d["estimator_gain"], "field 'controller.estimator_gain'", VFileError, off="; absent: no estimator"
        )
        if mode != "continuous":
            raise VFileError(f"field 'controller.estimator_gain' needs mode 'continuous', got mode {mode!r}")
        result["estimator_gain"] = gain
    if "softening" in d:
        result["softening"] = check_softening(d["softening"], "field 'controller.softening'", VFileError)
    result["stop"] = _stop(d, result)
    return result


def _stop(d: dict[str, Any], result: dict[str, Any]) -> dict[str, Any] | str:
    """The section's stop rule as ``controller.stop`` JSON (docs/vfile.md, "The controller
    section"). A section without ``stop`` was written before the stop rule existed (every command
    writes it out since), so it was tuned and scored stopping at once: it runs the published
    immediate rule it was written under, in every reader (simulate, score, compare, the node)."""
    if "stop" not in d:
        return stop_rule_json(IMMEDIATE)
    rule = stop_rule_from_json(
        d["stop"], result["tol_position"], result["tol_heading"], "field 'controller.stop'", VFileError
    )
    return stop_rule_json(rule)


def _tolist(a: Any) -> Any:
    a = np.asarray(a, dtype=float)
    return a.tolist() if a.ndim else float(a)


def inputs_from_json(d: Any, where: str = "U") -> InputSet:
    if not isinstance(d, dict) or "kind" not in d:
        raise VFileError(f"{where}: expected an object with a 'kind' field, got {d!r}")
    try:
        if d["kind"] == "unbounded":
            return Unbounded()
        if d["kind"] == "box":
            return BoxInputs(tuple(float(b) for b in d["bounds"]))
        if d["kind"] == "diffdrive":
            return DiffDrive(float(d["v_wheel"]), float(d["separation"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise VFileError(f"{where}: {exc}") from None
    raise VFileError(f"{where}.kind: expected unbounded, box or diffdrive, got {d['kind']!r}")


def provenance(command: list[str], seed: int | None = None) -> dict[str, Any]:
    """The ``provenance`` object: lyapopt version, the command line, the seed and the UTC date."""
    import datetime

    from . import __version__

    return {
        "lyapopt_version": __version__,
        "command": " ".join(["lyapopt", *command]),
        "seed": seed,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def build_document(
    family: Family,
    params: dict[str, Any],
    problem: Problem,
    J: float,
    J_err: float,
    constraint: dict[str, Any],
    provenance: dict[str, Any],
    search: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The JSON document of a V file (a plain dict)."""
    doc: dict[str, Any] = {
        "schema": SCHEMA,
        "family": family.name,
        "family_options": dict(family.options),
        "params": {k: _tolist(v) for k, v in params.items()},
    }
    if family.matrix is not None:
        import jax.numpy as jnp

        P = np.asarray(family.matrix({k: jnp.asarray(v) for k, v in params.items()}))
        doc["matrix"] = (0.5 * (P + P.T)).tolist()
    doc.update(problem.to_json())
    doc.update({"J": float(J), "J_err": float(J_err), "constraint": constraint})
    if search is not None:
        doc["search"] = search
    doc["provenance"] = provenance
    return doc


def write(path: str, doc: dict[str, Any]) -> None:
    """Write atomically (``lyapopt.jsonsafe.write_json``)."""
    write_json(path, doc)


def _field(d: dict, key: str, kind: type | tuple, where: str = "") -> Any:
    name = f"{where}{key}"
    if key not in d:
        raise VFileError(f"field {name!r} is missing")
    value = d[key]
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise VFileError(f"field {name!r} has the wrong type: {type(value).__name__}")
    return value


def _finite(value: Any, name: str, lo: float = -math.inf, strict_lo: bool = False) -> float:
    return number_in(value, f"field {name!r}", lo, open_lo=strict_lo, error=VFileError)


def parse(doc: Any) -> VFile:
    """Validate a V document (already parsed JSON) and build its objects."""
    if not isinstance(doc, dict):
        raise VFileError("the file must hold one JSON object")
    schema = _field(doc, "schema", str)
    if schema != SCHEMA:
        raise VFileError(f"field 'schema' is {schema!r}; this lyapopt reads {SCHEMA!r}")
    options = doc.get("family_options", {})
    if not isinstance(options, dict):
        raise VFileError("field 'family_options' must be an object")
    name = _field(doc, "family", str)
    try:
        family = get_family(name, **options)
    except InputError as exc:
        raise VFileError(f"field 'family': {exc}") from None
    raw_params = _field(doc, "params", dict)
    try:
        params = family.validate(raw_params)
    except InputError as exc:
        raise VFileError(f"field 'params': {exc}") from None
    system_name = _field(doc, "system", str)
    try:
        system = get_system(system_name)
    except InputError as exc:
        raise VFileError(f"field 'system': {exc}") from None
    dom = _field(doc, "domain", list)
    if len(dom) != system.n or not all(isinstance(p, list) and len(p) == 2 for p in dom):
        raise VFileError(f"field 'domain' must be {system.n} pairs [lo, hi], got {dom!r}")
    try:
        domain = Box(
            tuple(_finite(p[0], f"domain[{i}][0]") for i, p in enumerate(dom)),
            tuple(_finite(p[1], f"domain[{i}][1]") for i, p in enumerate(dom)),
        )
    except InputError as exc:
        raise VFileError(f"field 'domain': {exc}") from None
    inputs = inputs_from_json(_field(doc, "U", dict))
    q = _finite(_field(doc, "q", (int, float)), "q", 0.0, strict_lo=True)
    rule_text = _field(doc, "rule", str)
    try:
        rule = parse_rule(rule_text)
    except InputError as exc:
        raise VFileError(f"field 'rule': {exc}") from None
    J = _finite(_field(doc, "J", (int, float)), "J", 0.0)
    J_err = _finite(_field(doc, "J_err", (int, float)), "J_err", 0.0)
    constraint = _field(doc, "constraint", dict)
    for key in ("kappa_max", "kappa"):
        _finite(_field(constraint, key, (int, float), "constraint."), f"constraint.{key}", 1.0)
    if not isinstance(constraint.get("satisfied"), bool):
        raise VFileError("field 'constraint.satisfied' must be true or false")
    if not constraint["satisfied"]:
        raise VFileError("field 'constraint.satisfied' is false: this V violates its regularity constraint")
    prov = _field(doc, "provenance", dict)
    for key in ("lyapopt_version", "date"):
        _field(prov, key, str, "provenance.")
    if "matrix" in doc:
        P = np.asarray(doc["matrix"], dtype=float)
        if P.shape != (system.n, system.n) or not np.all(np.isfinite(P)):
            raise VFileError(f"field 'matrix' must be a finite {system.n}x{system.n} array")
        if np.max(np.abs(P - P.T)) > 1e-12 * max(1.0, np.max(np.abs(P))) or np.linalg.eigvalsh(P)[0] <= 0:
            raise VFileError("field 'matrix' must be symmetric positive definite")
    if "controller" in doc:
        parse_controller(doc["controller"])
    problem = Problem(system=system, domain=domain, inputs=inputs, q=q, rule=rule)
    return VFile(family, params, problem, J, J_err, constraint, doc)


def load(path: str) -> VFile:
    """Read and validate a V file; every error names the file and the field."""
    doc = read_json(path, error=VFileError)
    try:
        return parse(doc)
    except VFileError as exc:
        raise VFileError(f"{path}: {exc}") from None

"""The V file: a chosen candidate with everything needed to re-score and deploy it (JSON).

Schema ``lyapopt.V/1`` (docs/vfile.md):

    schema, family, family_options, params, matrix (quadratic families), system, domain, U, q,
    rule, J, J_err, constraint {kappa_max, mu, kappa, lower, upper, method, satisfied},
    search {...} (optional), provenance {lyapopt_version, command, seed, date},
    controller {...} (optional, written and read by the closed-loop tools: controllers.spec)

Loading validates every field and names the offending one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .candidates import Family, get_family
from .domain import Box
from .errors import InputError
from .inputs import BoxInputs, DiffDrive, InputSet, Unbounded
from .jsonsafe import read_json, write_json
from .problem import Problem
from .quadrature import parse_rule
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

    path: str = ""  # the file it was loaded from ("": parsed from a document)


# the robot profile's schema (controllers.profiles), which a controller section nests
ROBOT_SCHEMA = "lyapopt.robot/1"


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


def required_field(d: dict, key: str, kind: type | tuple, where: str = "") -> Any:
    """``d[key]``, of type ``kind`` (a bool is not a number); VFileError naming ``where + key`` when
    it is missing or of another type (the V file's fields, and the controller section's in
    ``controllers.spec``)."""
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
    schema = required_field(doc, "schema", str)
    if schema != SCHEMA:
        raise VFileError(f"field 'schema' is {schema!r}; this lyapopt reads {SCHEMA!r}")
    options = doc.get("family_options", {})
    if not isinstance(options, dict):
        raise VFileError("field 'family_options' must be an object")
    name = required_field(doc, "family", str)
    try:
        family = get_family(name, **options)
    except InputError as exc:
        raise VFileError(f"field 'family': {exc}") from None
    raw_params = required_field(doc, "params", dict)
    try:
        params = family.validate(raw_params)
    except InputError as exc:
        raise VFileError(f"field 'params': {exc}") from None
    system, domain, inputs, q, rule = _problem_fields(doc)
    J = _finite(required_field(doc, "J", (int, float)), "J", 0.0)
    J_err = _finite(required_field(doc, "J_err", (int, float)), "J_err", 0.0)
    constraint = required_field(doc, "constraint", dict)
    for key in ("kappa_max", "kappa"):
        _finite(required_field(constraint, key, (int, float), "constraint."), f"constraint.{key}", 1.0)
    if not isinstance(constraint.get("satisfied"), bool):
        raise VFileError("field 'constraint.satisfied' must be true or false")
    if not constraint["satisfied"]:
        raise VFileError("field 'constraint.satisfied' is false: this V violates its regularity constraint")
    prov = required_field(doc, "provenance", dict)
    for key in ("lyapopt_version", "date"):
        required_field(prov, key, str, "provenance.")
    if "matrix" in doc:
        P = np.asarray(doc["matrix"], dtype=float)
        if P.shape != (system.n, system.n) or not np.all(np.isfinite(P)):
            raise VFileError(f"field 'matrix' must be a finite {system.n}x{system.n} array")
        if np.max(np.abs(P - P.T)) > 1e-12 * max(1.0, np.max(np.abs(P))) or np.linalg.eigvalsh(P)[0] <= 0:
            raise VFileError("field 'matrix' must be symmetric positive definite")
    if "controller" in doc and not isinstance(doc["controller"], dict):
        # the section is the closed loop's (controllers.spec.ControllerSpec.from_json reads it)
        raise VFileError("field 'controller' must be an object")
    problem = Problem(system=system, domain=domain, inputs=inputs, q=q, rule=rule)
    return VFile(family, params, problem, J, J_err, constraint, doc)


def _problem_fields(doc: dict) -> tuple:
    """The system, domain, input set, exponent and rule of a V document, each checked by name."""
    system_name = required_field(doc, "system", str)
    try:
        system = get_system(system_name)
    except InputError as exc:
        raise VFileError(f"field 'system': {exc}") from None
    dom = required_field(doc, "domain", list)
    if len(dom) != system.n or not all(isinstance(p, list) and len(p) == 2 for p in dom):
        raise VFileError(f"field 'domain' must be {system.n} pairs [lo, hi], got {dom!r}")
    try:
        domain = Box(
            tuple(_finite(p[0], f"domain[{i}][0]") for i, p in enumerate(dom)),
            tuple(_finite(p[1], f"domain[{i}][1]") for i, p in enumerate(dom)),
        )
    except InputError as exc:
        raise VFileError(f"field 'domain': {exc}") from None
    inputs = inputs_from_json(required_field(doc, "U", dict))
    q = _finite(required_field(doc, "q", (int, float)), "q", 0.0, strict_lo=True)
    rule_text = required_field(doc, "rule", str)
    try:
        rule = parse_rule(rule_text)
    except InputError as exc:
        raise VFileError(f"field 'rule': {exc}") from None
    return system, domain, inputs, q, rule


def load(path: str) -> VFile:
    """Read and validate a V file; every error names the file and the field."""
    doc = read_json(path, error=VFileError)
    try:
        return replace(parse(doc), path=path)
    except VFileError as exc:
        raise VFileError(f"{path}: {exc}") from None

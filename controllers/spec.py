"""The controller as one value: :class:`ControllerSpec`, read from and written to a V file's
``controller`` section (docs/vfile.md, "The controller section") by one function each,
:meth:`ControllerSpec.from_json` and :meth:`ControllerSpec.to_json`.

A spec is what a V file, a preset or the node's parameters say the controller is: the law and its
gains, the mode, the period, the tolerances, how it saturates, the heading rule, the pose
estimate, the stop rule and the robot profile it saturates and predicts with. Every rule about
those fields (the ranges, k1 k2 = 4, "time scaling or an estimator needs continuous mode") is
checked here, once, when a spec is made; :meth:`ControllerSpec.controller` gives the static
:class:`controllers.controller.Controller` the simulator and the node run, :meth:`law_params`
its traced gains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from lyapopt.errors import InputError
from lyapopt.oscillation import check_estimator_gain, check_k1_k2, check_softening
from lyapopt.stoprule import IMMEDIATE, StopRule, stop_rule_from_json, stop_rule_json
from lyapopt.validate import number_in
from lyapopt.vfile import ROBOT_SCHEMA, VFileError, required_field

from .controller import Controller, LawParams, Mode, Saturation, named, needs_continuous
from .laws import LAWS, GradientGains
from .profiles import BURGER, RobotProfile, from_json

REQUIRED = (
    "law", "gamma", "k1", "k2", "omega", "mode", "period", "max_linear", "max_angular", "tol_position", "tol_heading",
)  # fmt: skip
OPTIONAL = ("robot", "saturation", "heading_margin", "estimator_gain", "softening", "stop")
# a law without V (docs/vfile.md, "A peer's section"): its gains by their names instead of the gradient law's
PEER_REQUIRED = ("law", "period", "max_linear", "max_angular", "tol_position", "tol_heading")
PEER_OPTIONAL = ("robot", "stop")


def section_laws() -> tuple[str, ...]:
    """The laws a controller section can hold: the gradient law (its V drives it) and every
    registered law without V that checks its gains from numbers (``checked_gains``)."""
    return ("gradient",) + tuple(n for n, k in LAWS.items() if not k.oscillates and hasattr(k, "checked_gains"))


@dataclass(frozen=True)
class ControllerSpec:
    """A V file's ``controller`` section as a value (docs/vfile.md): the gradient law's gains, the
    mode, the period (s), the box (max_linear, max_angular), the tolerances, the robot profile it
    saturates and predicts with (``robot``; None: a section without one, whose profile is
    :data:`BURGER` with the section's box), the saturation, the heading margin (inf: the heading
    unwound), the estimator gain (None: none), the softening and the stop rule. Made by
    :meth:`from_json` (or :meth:`of`), which checks every field once."""

    gains: GradientGains
    mode: Mode
    period: float
    max_linear: float
    max_angular: float
    tol_position: float
    tol_heading: float
    robot: RobotProfile | None = None
    saturation: Saturation = Saturation.CLIP
    heading_margin: float = math.inf
    estimator_gain: float | None = None
    stop: StopRule = field(default_factory=StopRule)
    law: str = "gradient"

    @classmethod
    def from_json(cls, d: Any, where: str = "controller") -> ControllerSpec:
        """The spec of a ``controller`` object; every error names the field (``where.key``) and
        its allowed range (VFileError). A section without ``stop`` runs the published immediate
        rule it was written under (docs/vfile.md)."""
        if not isinstance(d, dict):
            raise VFileError(f"field {where!r} must be an object")
        law = _field(d, "law", str, where)
        if law not in section_laws():
            raise VFileError(f"field '{where}.law' must be one of {', '.join(section_laws())}, got {law!r}")
        if law != "gradient":
            return cls._peer_from_json(d, law, where)
        unknown = sorted(set(d) - set(REQUIRED) - set(OPTIONAL))
        if unknown:
            raise VFileError(f"field {where!r} has unknown keys {unknown}; allowed: {', '.join(REQUIRED + OPTIONAL)}")
        mode = _field(d, "mode", str, where)
        if mode not in ("sampling", "continuous"):
            raise VFileError(f"field '{where}.mode' must be 'sampling' or 'continuous', got {mode!r}")
        numbers = {key: _positive(d, key, where) for key in REQUIRED if key not in ("law", "mode")}
        _check_period(numbers["period"], where)
        check_k1_k2(numbers["k1"], numbers["k2"], (f"fields '{where}.k1'", f"'{where}.k2'"), VFileError)
        softening = check_softening(d["softening"], f"field '{where}.softening'", VFileError) if "softening" in d else 0.0
        gains = GradientGains(*(numbers[k] for k in ("gamma", "k1", "k2", "omega")), softening)
        return cls(
            gains=gains,
            mode=Mode(mode),
            period=numbers["period"],
            max_linear=numbers["max_linear"],
            max_angular=numbers["max_angular"],
            tol_position=numbers["tol_position"],
            tol_heading=numbers["tol_heading"],
            robot=_robot(d, numbers, where),
            saturation=_saturation(d, mode, where),
            heading_margin=_margin(d, where),
            estimator_gain=_estimator(d, mode, where),
            stop=_stop(d, numbers, where),
            law=law,
        )

    @classmethod
    def _peer_from_json(cls, d: dict, law: str, where: str) -> ControllerSpec:
        """The spec of a section of a law without V (docs/vfile.md, "A peer's section"): its gains
        by name, the period, box, tolerances, profile and stop rule; it runs at every update (no
        mode, no oscillation), clips per wheel and has no estimator."""
        kind = LAWS[law]
        allowed = PEER_REQUIRED + kind.gains_type._fields + PEER_OPTIONAL
        unknown = sorted(set(d) - set(allowed))
        if unknown:
            raise VFileError(f"field {where!r} has unknown keys {unknown} for law {law!r}; allowed: {', '.join(allowed)}")
        numbers = {key: _positive(d, key, where) for key in PEER_REQUIRED[1:]}
        _check_period(numbers["period"], where)
        return cls(
            gains=kind.checked_gains(d, where, VFileError), mode=Mode.CONTINUOUS, period=numbers["period"],
            max_linear=numbers["max_linear"], max_angular=numbers["max_angular"], tol_position=numbers["tol_position"],
            tol_heading=numbers["tol_heading"], robot=_robot(d, numbers, where), stop=_stop(d, numbers, where), law=law,
        )  # fmt: skip

    @property
    def oscillates(self) -> bool:
        """Whether the law is the gradient-flow approximation (V, oscillation, a mode)."""
        return LAWS[self.law].oscillates

    def to_json(self) -> dict[str, Any]:
        """The ``controller`` object (docs/vfile.md): the required keys, then the optional ones
        where they differ from their absence (the profile by value, the stop rule always)."""
        if not self.oscillates:
            return self._peer_to_json()
        g = self.gains
        doc: dict[str, Any] = {
            "law": self.law,
            "gamma": float(g.gamma),
            "k1": float(g.k1),
            "k2": float(g.k2),
            "omega": float(g.omega),
            "mode": self.mode.value,
            "period": float(self.period),
            "max_linear": float(self.max_linear),
            "max_angular": float(self.max_angular),
            "tol_position": float(self.tol_position),
            "tol_heading": float(self.tol_heading),
        }
        if self.robot is not None:
            doc["robot"] = self.robot.to_json()
        if self.saturation is not Saturation.CLIP:
            doc["saturation"] = self.saturation.value
        if math.isfinite(self.heading_margin):
            doc["heading_margin"] = float(self.heading_margin)
        if self.estimator_gain is not None:
            doc["estimator_gain"] = float(self.estimator_gain)
        if float(g.softening):
            doc["softening"] = float(g.softening)
        doc["stop"] = stop_rule_json(self.stop)
        return doc

    def _peer_to_json(self) -> dict[str, Any]:
        """A peer's section (docs/vfile.md, "A peer's section")."""
        doc: dict[str, Any] = {"law": self.law, **{k: float(v) for k, v in self.gains._asdict().items()}}
        for key in PEER_REQUIRED[1:]:
            doc[key] = float(getattr(self, key))
        if self.robot is not None:
            doc["robot"] = self.robot.to_json()
        doc["stop"] = stop_rule_json(self.stop)
        return doc

    @classmethod
    def of_peer(
        cls, law: str, gains: Any, *, period: float, robot: RobotProfile, tol_position: float, tol_heading: float,
        stop: StopRule | None = None,
    ) -> ControllerSpec:  # fmt: skip
        """The spec of the law without V ``law`` with ``gains`` on ``robot`` (its box), checked as a
        section read from a file is: what ``tune --law`` writes."""
        made = cls(
            type(gains)(*(float(np.asarray(g)) for g in gains)), Mode.CONTINUOUS, float(period), robot.max_linear,
            robot.max_angular, float(tol_position), float(tol_heading), robot, stop=StopRule() if stop is None else stop,
            law=law,
        )  # fmt: skip
        return cls.from_json(made.to_json())

    @classmethod
    def of(
        cls, gains: GradientGains, *, mode: Mode | str, period: float, robot: RobotProfile, tol_position: float,
        tol_heading: float, saturation: Saturation | str = Saturation.CLIP, heading_margin: float = math.inf,
        estimator_gain: float | None = None, stop: StopRule | None = None,
    ) -> ControllerSpec:  # fmt: skip
        """The spec of the gradient law with ``gains`` on ``robot`` (its box), checked as a
        section read from a file is: what tune, score and optimize-V write."""
        made = cls(
            _plain(gains), named(Mode, mode, "mode"), float(period), robot.max_linear, robot.max_angular,
            float(tol_position), float(tol_heading), robot, named(Saturation, saturation, "saturation"),
            float(heading_margin), estimator_gain, StopRule() if stop is None else stop,
        )  # fmt: skip
        doc = made.to_json()
        return cls.from_json(doc)

    @property
    def profile(self) -> RobotProfile:
        """The profile the controller saturates and predicts with: ``robot``, else the Burger with
        the section's box (docs/vfile.md)."""
        if self.robot is not None:
            return self.robot
        return BURGER.replace(max_linear=self.max_linear, max_angular=self.max_angular)

    def controller(self, V: Callable | None, sampling_restart: float | None = None) -> Controller:
        """The static controller the simulator and the node run, with V's law."""
        return Controller(
            law=LAWS[self.law].of(V),
            mode=self.mode,
            saturation=self.saturation,
            profile=self.profile,
            period=self.period,
            tol_position=self.tol_position,
            tol_heading=self.tol_heading,
            heading_margin=self.heading_margin,
            estimator_gain=self.estimator_gain,
            stop=self.stop,
            sampling_restart=sampling_restart,
        )

    def flow_setting(self, starts: Any):
        """The flow time's setting (docs/flow-time.md) of this controller from ``starts`` (S, 3):
        its gains and tolerances, the limits of the profile it saturates with."""
        from lyapopt.flowtime import flow_setting

        if not self.oscillates:
            raise InputError(f"the flow time is the gradient law's (docs/flow-time.md); this controller runs {self.law}")
        from .profiles import profile_limits

        return flow_setting(self.gains, (self.tol_position, self.tol_heading), starts, profile_limits(self.profile))

    def law_params(self, v_params: dict[str, Any], batch: int | None = None) -> LawParams:
        """V's parameters and the gains as the law takes them; with ``batch``, each repeated over
        that many runs (a leading axis, as ``simulate`` wants them)."""
        if batch is None:
            return LawParams({k: np.asarray(v) for k, v in v_params.items()}, self.gains)
        return LawParams({k: np.repeat(np.asarray(v)[None], batch, axis=0) for k, v in v_params.items()}, self.gains)


def spec_of_settings(gains: GradientGains, settings: Any) -> ControllerSpec:
    """The spec of the gradient law with ``gains`` as a ``controllers.settings.Settings`` runs it:
    its mode, period, tolerances, saturation, heading rule, estimator and stop rule, the profile it
    saturates and predicts with (``controller_profile``, else the plant's), by value."""
    return ControllerSpec.of(
        gains,
        mode=settings.mode,
        period=settings.dt_ctrl,
        robot=settings.controller_profile or settings.robot,
        tol_position=settings.tol_position,
        tol_heading=settings.tol_heading,
        saturation=settings.saturation,
        heading_margin=settings.heading_margin,
        estimator_gain=settings.estimator_gain,
        stop=settings.stop,
    )


def check_unicycle(vf: Any, where: str = "the V file") -> None:
    """VFileError naming ``where`` unless the V file's V is of the unicycle, the system the robot's
    closed loop (the simulator, the physics plant, the node) runs; another system's runs on the
    ideal plant of docs/math.md section 7 (``--system``)."""
    name = vf.problem.system.name
    if name != "unicycle":
        raise VFileError(
            f"{where} holds a V of the system {name!r}: the robot's closed loop runs the unicycle's; "
            f"use --system {name} (evaluate, simulate) for its closed loop on the ideal plant"
        )


def file_spec(vf: Any, where: str = "the V file") -> ControllerSpec:
    """The controller a V file (``lyapopt.vfile.VFile``) of the unicycle records, read from its
    ``controller`` section; InputError naming ``where`` when it has none or holds another system's V."""
    check_unicycle(vf, vf.path or where)
    if "controller" not in vf.raw:
        raise InputError(
            f"{where} has no 'controller' section: it records no controller to run (tune and "
            "optimize-V --objective flow-time write one; docs/vfile.md)"
        )
    try:
        return ControllerSpec.from_json(vf.raw["controller"])
    except VFileError as exc:
        raise VFileError(f"{vf.path}: {exc}" if vf.path else str(exc)) from None


PEER_SCHEMA = "lyapopt.peer/1"  # a tuned peer's file (docs/tune.md, "Peers")


def load_peer(path: str) -> ControllerSpec:
    """The controller of a peer file (``lyapopt tune --law NAME --out path``): its ``controller``
    section, read by :meth:`ControllerSpec.from_json`; VFileError naming the file and field."""
    import json

    try:
        with open(path) as fh:
            doc = json.load(fh)
    except (OSError, ValueError) as exc:
        raise VFileError(f"{path}: cannot read a peer file: {exc}") from None
    if not isinstance(doc, dict) or doc.get("schema") != PEER_SCHEMA:
        raise VFileError(f"{path}: field 'schema' must be {PEER_SCHEMA!r} for a peer file")
    try:
        spec = ControllerSpec.from_json(doc.get("controller"), "controller")
    except VFileError as exc:
        raise VFileError(f"{path}: {exc}") from None
    if spec.oscillates:
        raise VFileError(f"{path}: field 'controller.law' of a peer file must be a law without V, got 'gradient'")
    return spec


def is_peer_file(path: str) -> bool:
    """Whether ``path`` is a JSON file whose schema is a peer file's (else: a V file, or neither)."""
    import json

    try:
        with open(path) as fh:
            return json.load(fh).get("schema") == PEER_SCHEMA
    except (OSError, ValueError, AttributeError):
        return False


def _plain(gains: Any) -> GradientGains:
    """Gains as Python floats (a written file holds numbers, not arrays)."""
    return GradientGains(*(float(np.asarray(g)) for g in gains))


def _check_period(period: float, where: str) -> None:
    if period > 1.0:
        raise VFileError(f"field '{where}.period' must be in (0, 1] s, got {period!r}")


def _field(d: dict, key: str, kind: type | tuple, where: str) -> Any:
    return required_field(d, key, kind, f"{where}.")


def _positive(d: dict, key: str, where: str) -> float:
    value = _field(d, key, (int, float), where)
    return number_in(value, f"field '{where}.{key}'", 0.0, open_lo=True, error=VFileError)


def _robot(d: dict, numbers: dict[str, float], where: str) -> RobotProfile | None:
    """The section's profile, whose box must be the section's (max_linear, max_angular)."""
    if "robot" not in d:
        return None
    robot = d["robot"]
    if not isinstance(robot, dict) or robot.get("schema") != ROBOT_SCHEMA:
        raise VFileError(f"field '{where}.robot' must be a robot profile object (schema {ROBOT_SCHEMA!r})")
    for key in ("max_linear", "max_angular"):
        if robot.get(key) != numbers[key]:
            raise VFileError(
                f"field '{where}.{key}' ({numbers[key]!r}) must equal '{where}.robot.{key}' ({robot.get(key)!r})"
            )
    return from_json(robot, f"field '{where}.robot'")


def _saturation(d: dict, mode: str, where: str) -> Saturation:
    sat = d.get("saturation", "clip")
    if sat not in ("clip", "time_scale") or needs_continuous(True, mode, sat, None):
        raise VFileError(
            f"field '{where}.saturation' must be 'clip', or 'time_scale' with mode 'continuous', got {sat!r}"
        )
    return Saturation(sat)


def _margin(d: dict, where: str) -> float:
    if "heading_margin" not in d:
        return math.inf
    margin = d["heading_margin"]
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not (0 <= margin < math.inf):
        raise VFileError(
            f"field '{where}.heading_margin' must be a number in [0, inf) rad (absent: the heading "
            f"unwound), got {margin!r}"
        )
    return float(margin)


def _estimator(d: dict, mode: str, where: str) -> float | None:
    if "estimator_gain" not in d:
        return None
    gain = check_estimator_gain(d["estimator_gain"], f"field '{where}.estimator_gain'", VFileError, off="; absent: no estimator")
    if needs_continuous(True, mode, "clip", gain):
        raise VFileError(f"field '{where}.estimator_gain' needs mode 'continuous', got mode {mode!r}")
    return gain


def _stop(d: dict, numbers: dict[str, float], where: str) -> StopRule:
    if "stop" not in d:
        return IMMEDIATE
    return stop_rule_from_json(d["stop"], numbers["tol_position"], numbers["tol_heading"], f"field '{where}.stop'", VFileError)

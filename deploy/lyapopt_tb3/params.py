"""The controller node's parameters: their validation into a ``Config`` (``resolve``) and the
checks the other nodes share. The declarations (name, type, default, description, range) are
``paramtable.PARAMETERS``, re-exported here with ``Param``. Pure Python: the node declares these
with rclpy, the tests call ``resolve`` directly. docs/robot.md says what the robot needs (stamped
cmd_vel, QoS, pose sources).

A default of None means "declared without a value": the V file's ``controller`` section, or else
the preset (docs/math.md section 5), supplies it.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from typing import Any

from controllers.controller import Mode, Saturation, needs_continuous
from controllers.field.comparison import MARKER_OFFSET_RANGE, RATE_HZ_RANGE, Configured, configured
from controllers.laws import GradientGains
from controllers.profiles import field_range, get_profile
from controllers.spec import ControllerSpec, is_peer_file
from lyapopt.errors import InputError
from lyapopt.oscillation import SATURATIONS, check_k1_k2, check_softening
from lyapopt.stoprule import IMMEDIATE, StopRule, check_stop_rule, named_stop_rule
from lyapopt.validate import number_in

from .law import Law
from .paramtable import PARAMETERS, Param  # noqa: F401 (re-exported)

# distributions whose TurtleBot3 bring-up takes geometry_msgs/Twist (docs/robot.md); later ones take TwistStamped
UNSTAMPED_DISTROS = ("dashing", "eloquent", "foxy", "galactic", "humble", "iron")


class ParameterError(ValueError):
    """A bad node parameter; the message names it, its value and the allowed range."""


def check_log_dir(path: str) -> None:
    """The trial log folder, made if need be; ParameterError naming ``log_dir`` if it cannot be
    made or written (the controller node and the excitation node)."""
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"parameter 'log_dir': cannot create {path!r}: {exc.strerror}") from None
    if not os.access(path, os.W_OK):
        raise ParameterError(f"parameter 'log_dir': {path!r} is not writable")


def unknown_parameters(names, declared) -> str:
    """One line naming parameters that are not declared, each with the closest declared name when
    there is one (a misspelling: ``gamm`` -> ``gamma``)."""
    import difflib

    parts = []
    for name in names:
        close = difflib.get_close_matches(name, list(declared), n=1, cutoff=0.6)
        parts.append(f"'{name}'" + (f" (did you mean '{close[0]}'?)" if close else ""))
    noun = "parameter" if len(parts) == 1 else "parameters"
    return f"unknown {noun} {', '.join(parts)}: --help lists the parameters"


def default_stamped(distro: str | None) -> bool:
    """TwistStamped unless ROS_DISTRO names Humble or older (docs/robot.md). The pip wheels are Jazzy,
    so an unset ROS_DISTRO means stamped."""
    return (distro or "jazzy").strip().lower() not in UNSTAMPED_DISTROS


@dataclass(frozen=True)
class Config:
    law: Law
    spec: ControllerSpec  # the controller the node runs, as a V file's section holds it (period 1 / rate_hz)
    v_doc: dict[str, Any] | None  # family, family_options, params: what rebuilds V (lyapopt compare; None: no V)
    source: str  # "preset P3", or the V file's or peer file's path
    goal: tuple[float, float, float]
    pose_source: str
    pose_topic: str
    cmd_topic: str
    stamped: bool
    rate_hz: float
    update_on_pose: bool
    pose_timeout: float
    marker_offset: float
    log_dir: str
    executor: str = "events"
    drive_at_start: bool = True
    goal_topic: str = "/goal_pose"
    state_topic: str = "~/state"

    def to_json(self) -> dict[str, Any]:
        """The resolved parameters, as written at the top of every trial log: the controller as
        ``ControllerSpec.to_json`` writes it (compare reads it back with ``trial_spec``), the V
        and the node's own parameters."""
        return {
            "source": self.source,
            "V": self.v_doc,
            "controller": self.spec.to_json(),
            "goal": list(self.goal),
            "pose_source": self.pose_source,
            "pose_topic": self.pose_topic,
            "cmd_topic": self.cmd_topic,
            "stamped": self.stamped,
            "rate_hz": self.rate_hz,
            "update_on_pose": self.update_on_pose,
            "pose_timeout": self.pose_timeout,
            "marker_offset": self.marker_offset,
            "executor": self.executor,
            "drive_at_start": self.drive_at_start,
            "goal_topic": self.goal_topic,
            "state_topic": self.state_topic,
        }


def _number(values: dict, name: str, lo: float, hi: float, *, open_lo: bool = True) -> float:
    return number_in(values[name], f"parameter '{name}'", lo, hi, open_lo=open_lo, error=ParameterError)


def _choice(values: dict, name: str, choices: tuple[str, ...]) -> str:
    value = values[name]
    if value not in choices:
        raise ParameterError(f"parameter '{name}' must be one of {', '.join(choices)}, got {value!r}")
    return value


DEFAULT_PRESET = "P1"  # the preset of an empty 'preset' when spec is empty


def _defaults(preset: str, spec: str, preset_named: bool = True) -> tuple[Configured, dict[str, Any]]:
    """What the preset and the V file say (``controllers.field.comparison.configured``, which compare
    reads recordings with too), and it as the defaults of the parameters they set. A V file without
    gains is refused unless the preset was named (:func:`check_gains`)."""
    from lyapopt.vfile import VFileError

    try:
        c = configured(preset, spec)
        if spec and not preset_named:
            check_gains(spec)
    except VFileError as exc:
        raise ParameterError(f"parameter 'spec': {exc}") from None
    except ValueError:
        raise ParameterError(f"parameter 'preset' must be one of P1, P2, P3, P4, got {preset!r}") from None
    spec = c.spec
    g = spec.gains if spec.oscillates else configured(DEFAULT_PRESET).spec.gains  # a peer: unused, refused if given
    defaults = dict(
        mode=spec.mode.value, gamma=g.gamma, k1=g.k1, k2=g.k2, omega=g.omega, softening=g.softening,
        tol_position=spec.tol_position, tol_heading=spec.tol_heading, saturation=spec.saturation.value,
        rate_hz=c.rate_hz, heading_margin=spec.heading_margin if math.isfinite(spec.heading_margin) else -1.0,
        estimator_gain=spec.estimator_gain or 0.0,
    )  # fmt: skip
    return c, defaults


def no_gains(spec: str) -> str:
    """The refusal of a V file without a controller section (docs/deploy.md, "What the node refuses
    to drive")."""
    return (
        f"{spec} has no controller section (gains; lyapopt optimize-V writes none): tune V and gains with "
        "`lyapopt tune --out tuned.json` (docs/tune.md), or name the preset whose gains it is to run with, "
        "-p preset:=P1"
    )


def check_gains(spec: str) -> None:
    """VFileError (:func:`no_gains`) when the V file ``spec`` has no controller section: it would
    run with a preset's sampling gains, which were not chosen for its V (docs/vfile.md)."""
    from lyapopt import vfile

    if is_peer_file(spec):  # a peer file is its controller
        return
    if "controller" not in vfile.load(spec).raw:
        raise vfile.VFileError(no_gains(spec))


# the StopRule fields besides the deceleration, each a stop_ parameter of its own name
_STOP_FIELDS = tuple(f for f in StopRule._fields if f != "deceleration")


def _stop_defaults(rule: StopRule) -> dict[str, float]:
    """The stop_ parameters of a rule (stop_deceleration 0: the published rule)."""
    return {"stop_deceleration": rule.deceleration or 0.0, **{f"stop_{f}": getattr(rule, f) for f in _STOP_FIELDS}}


def _stop_rule(values: dict, tol_position: float, tol_heading: float) -> StopRule:
    """The StopRule of the stop_ parameters; errors name the parameter and its range."""
    decel = _number(values, "stop_deceleration", 0.0, 1e3, open_lo=False)
    if decel == 0:
        return IMMEDIATE
    rule = StopRule(
        deceleration=decel,
        **{f: values[f"stop_{f}"] for f in _STOP_FIELDS},
    )
    try:
        return check_stop_rule(rule, tol_position, tol_heading, "stop", ParameterError)
    except ParameterError as exc:  # "stop.margin must ..." -> "parameter 'stop_margin' must ..."
        text = str(exc)
        for f in _STOP_FIELDS:
            text = text.replace(f"stop.{f}", f"parameter 'stop_{f}'")
        raise ParameterError(text) from None


# the parameters of the gradient law alone: a peer file's law has its own gains and no mode
GRADIENT_PARAMETERS = ("mode", "gamma", "k1", "k2", "omega", "softening", "saturation", "heading_margin", "estimator_gain")


def check_peer_parameters(given: dict[str, Any], law: str, spec: str) -> None:
    """ParameterError naming the first gradient-law parameter given to a node that runs the peer
    file ``spec`` (its law ``law``, without V: its gains are the file's)."""
    named = [name for name in GRADIENT_PARAMETERS if given.get(name) is not None]
    if named:
        raise ParameterError(
            f"parameter '{named[0]}' is the gradient law's: spec {spec} runs the {law} law, whose gains are "
            f"the file's (parameters it takes: rate_hz, max_linear, max_angular, tol_position, tol_heading, stop_*)"
        )


def _filled(
    given: dict[str, Any], environ, preset_named: bool | None = None
) -> tuple[dict[str, Any], ControllerSpec, Any, dict | None, str, Any, Any]:
    """Every parameter's value: given, else the V file's, else the preset's, else the default;
    with the file's (or preset's) controller, V's parameters and record, the source, the robot
    profile they name and V's family (None: a peer file's law without V). ``preset_named``
    (default: whether the preset is named, not empty) lets a V file without gains take the preset's."""
    environ = os.environ if environ is None else environ
    unknown = sorted(set(given) - {p.name for p in PARAMETERS})
    if unknown:
        raise ParameterError(unknown_parameters(unknown, [p.name for p in PARAMETERS]))
    values = {p.name: p.default if given.get(p.name) is None else given[p.name] for p in PARAMETERS}
    # the file's V; its controller section over the preset's gains
    named = bool(values["preset"]) if preset_named is None else preset_named
    c, defaults = _defaults(values["preset"] or DEFAULT_PRESET, values["spec"], named)
    family, v_params, v_doc, source, robot = c.family, c.params, c.v_doc, c.source, c.robot
    if not c.spec.oscillates:
        check_peer_parameters(given, c.spec.law, values["spec"])
    if not isinstance(values["robot"], str):
        raise ParameterError(f"parameter 'robot' must be a string, got {values['robot']!r}")
    if values["robot"]:
        try:
            robot = get_profile(values["robot"])
        except ValueError as exc:
            raise ParameterError(f"parameter 'robot': {exc}") from None
    defaults = {
        "update_on_pose": None,
        "max_linear": robot.max_linear,
        "max_angular": robot.max_angular,
        "stamped": default_stamped(environ.get("ROS_DISTRO")),
        **defaults,
    }
    rule = named_stop_rule(values["stop"], c.spec.stop, "parameter 'stop'", ParameterError)
    defaults.update(_stop_defaults(rule))  # the stop_ parameters given override the named rule
    values = {k: (defaults[k] if v is None else v) for k, v in values.items()}
    return values, c.spec, v_params, v_doc, source, robot, family


def _gradient_fields(values: dict[str, Any]) -> dict[str, Any]:
    """The gradient law's fields of the node's ControllerSpec (gains, mode, saturation, heading
    margin, estimator) from its parameters, each checked; sets update_on_pose's default."""
    mode = _choice(values, "mode", ("sampling", "continuous"))
    saturation = _choice(values, "saturation", SATURATIONS)
    if needs_continuous(True, mode, saturation, None):
        raise ParameterError("parameter 'saturation' time_scale needs mode continuous, got mode sampling")
    gains = {name: _number(values, name, 0.0, math.inf) for name in ("gamma", "k1", "k2", "omega")}
    margin = values["heading_margin"]
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or math.isnan(margin):
        raise ParameterError(f"parameter 'heading_margin' must be a number (rad; < 0: never), got {margin!r}")
    check_k1_k2(gains["k1"], gains["k2"], ("parameters 'k1'", "'k2'"), ParameterError)
    gains["softening"] = check_softening(values["softening"], "parameter 'softening'", ParameterError)
    estimator_gain = _number(values, "estimator_gain", 0.0, 1.0, open_lo=False) or None
    if needs_continuous(True, mode, "clip", estimator_gain):
        raise ParameterError(
            "parameter 'estimator_gain' > 0 needs mode continuous, got mode sampling (set estimator_gain to 0)"
        )
    if values["update_on_pose"] is None:
        values["update_on_pose"] = estimator_gain is None
    if estimator_gain is not None and values["update_on_pose"] is True:
        raise ParameterError(
            "parameter 'estimator_gain' > 0 predicts over the timer's period: it needs update_on_pose false"
        )
    return dict(
        gains=GradientGains(**gains), mode=Mode(mode), saturation=Saturation(saturation), estimator_gain=estimator_gain,
        heading_margin=float(margin) if margin >= 0 else math.inf,
    )  # fmt: skip


def _controller(values: dict[str, Any], base: ControllerSpec, family, v_params, robot) -> tuple[ControllerSpec, Law, float]:
    """The node's controller (its ControllerSpec: the V file's, the peer file's or the preset's,
    with the parameters given over it), its Law (the Controller, checked, and its parameters) and
    its rate, Hz. A peer file's law keeps its gains; the gradient law takes its parameters."""
    law_fields = _gradient_fields(values) if base.oscillates else {}
    if values["update_on_pose"] is None:
        values["update_on_pose"] = True
    rate_hz = _number(values, "rate_hz", *RATE_HZ_RANGE, open_lo=False)
    box = {name: _number(values, name, *field_range(name)) for name in ("max_linear", "max_angular")}
    if (box["max_linear"], box["max_angular"]) != (robot.max_linear, robot.max_angular):
        robot = robot.replace(name=f"{robot.name}+max_linear+max_angular", **box)
    tol_position = _number(values, "tol_position", 0.0, 1.0)
    tol_heading = _number(values, "tol_heading", 0.0, math.pi)
    stop = _stop_rule(values, tol_position, tol_heading)
    common = dict(period=1.0 / rate_hz, tol_position=tol_position, tol_heading=tol_heading, robot=robot, stop=stop, **box)
    spec = ControllerSpec(**law_fields, **common) if base.oscillates else dataclasses.replace(base, **common)
    try:
        controller = spec.controller(None if family is None else family.V)
    except InputError as exc:
        raise ParameterError(f"parameters: {exc}") from None
    return spec, Law(controller, spec.law_params(v_params)), rate_hz


def _checked_io(values: dict[str, Any]) -> tuple[tuple[float, float, float], str]:
    """The goal and the pose source; the topics, flags and log folder checked."""
    goal = values["goal"]
    if not (
        isinstance(goal, (list, tuple))
        and len(goal) == 3
        and all(isinstance(g, (int, float)) and not isinstance(g, bool) and math.isfinite(g) for g in goal)
    ):
        raise ParameterError(f"parameter 'goal' must be 3 finite numbers [x, y, yaw], got {goal!r}")
    pose_source = _choice(values, "pose_source", ("odom", "pose"))
    for name in ("stamped", "update_on_pose", "drive_at_start"):
        if not isinstance(values[name], bool):
            raise ParameterError(f"parameter '{name}' must be true or false, got {values[name]!r}")
    for name in ("pose_topic", "cmd_topic", "log_dir", "goal_topic", "state_topic"):
        if not isinstance(values[name], str):
            raise ParameterError(f"parameter '{name}' must be a string, got {values[name]!r}")
    for name in ("cmd_topic", "state_topic"):
        if not values[name]:
            raise ParameterError(f"parameter '{name}' must be a topic name, got ''")
    if not values["drive_at_start"] and not values["goal_topic"]:
        raise ParameterError(
            "parameter 'drive_at_start' false waits for a goal on goal_topic, which is empty: "
            "set goal_topic (default /goal_pose) or drive_at_start true"
        )
    if not values["log_dir"]:
        raise ParameterError("parameter 'log_dir' must be a writable folder, got ''")
    return tuple(float(g) for g in goal), pose_source


def resolve(
    given: dict[str, Any], environ: dict[str, str] | None = None, preset_named: bool | None = None
) -> Config:
    """Validate the parameters the node was given (None: not given) and fill the rest from the
    V file, the preset and the defaults. Raises ParameterError naming the first bad parameter; a V
    file without a controller section unless the preset was named (``preset_named``, default:
    whether ``given`` has one; the node passes whether -p or a params file gave it)."""
    environ = os.environ if environ is None else environ
    values, base, v_params, v_doc, source, robot, family = _filled(given, environ, preset_named)
    spec, law, rate_hz = _controller(values, base, family, v_params, robot)
    goal, pose_source = _checked_io(values)
    return Config(
        law=law,
        spec=spec,
        v_doc=v_doc,
        source=source,
        goal=goal,
        pose_source=pose_source,
        pose_topic=values["pose_topic"] or ("/odom" if pose_source == "odom" else "/pose"),
        cmd_topic=values["cmd_topic"],
        stamped=values["stamped"],
        rate_hz=rate_hz,
        update_on_pose=values["update_on_pose"],
        pose_timeout=_number(values, "pose_timeout", 0.0, 10.0),
        marker_offset=_number(values, "marker_offset", *MARKER_OFFSET_RANGE, open_lo=False),
        log_dir=values["log_dir"],
        executor=_choice(values, "executor", ("single", "events")),
        drive_at_start=values["drive_at_start"],
        goal_topic=values["goal_topic"],
        state_topic=values["state_topic"],
    )

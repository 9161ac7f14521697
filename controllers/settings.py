"""The simulator's options (docs/math.md section 2, docs/robot-profile.md): the plant it runs
(``robot``), the controller it runs on it (named here, made a ``controllers.controller.Controller``
by :func:`controller_of`: the node's own), the numerics and the logging. The loop compiles once
per structure, the numbers traced (``controllers.simulator.split_settings``);
:func:`controller_settings` gives the Settings of a controller (``controllers.spec``)."""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass
from typing import Any, Callable

from lyapopt.errors import InputError
from lyapopt.stoprule import StopRule
from lyapopt.validate import number_in

from .controller import Controller, GradientLaw, Law, Mode, Saturation, law_type, named
from .estimator import latency_updates
from .plant import latency_slots, pose_every, unchecked
from .profiles import BURGER, RobotProfile

PRECISIONS = ("float64", "float32")
LOG_INTERVAL = 0.01  # s, the default block: one logged sample and one metrics reduction per 10 ms


def block_for(dt_ctrl: float) -> int:
    """Controller updates per block: LOG_INTERVAL of updates (at least one), the block that
    ``lyapopt simulate``, ``tune`` and ``compare`` use, so that their numbers agree."""
    return max(1, int(round(LOG_INTERVAL / dt_ctrl)))


class RoundedToPeriod(UserWarning):
    """A latency or pose rate of the robot profile that the simulator rounds to whole controller
    periods by more than 1 % of its value."""


@dataclass(frozen=True)
class Settings:
    """Options of a simulation: its structure keys the compile, its numbers are traced
    (docs/architecture.md, "Compiles")."""

    # the three below take a type or its name (names map to types here, once)
    controller: type[Law] = GradientLaw  # the law's type (controllers.controller.LAWS)
    mode: Mode = Mode.SAMPLING
    dt_ctrl: float = 5e-4  # s, controller period
    horizon: float = 60.0  # s
    robot: RobotProfile = BURGER
    saturation: Saturation = Saturation.CLIP  # CLIP: the firmware's per-wheel clip; TIME_SCALE: slow the law's time
    heading_margin: float = math.inf  # rad: the law's heading turns back by 2 pi beyond pi + this
    estimator_gain: float | None = None  # None: the law sees the pose received; else controllers.estimator
    # the profile the controller saturates and predicts with, as the node does (None: the plant ``robot``)
    controller_profile: RobotProfile | None = None
    tol_position: float = 0.005  # m
    tol_heading: float = 0.05  # rad
    stop: StopRule = StopRule()  # when the controller stops and how it brakes (controllers.stopping)
    block: int = 20  # controller updates per scan block (= logging interval)
    log: bool = False  # return one trajectory sample per block
    precision: str = "float64"  # of the control law and the step increments (the state is float64)
    chunk: int = 128  # runs simulated in lock step; 128 keeps the loop state in L1 (benchmarks/README.md)
    # without log: a chunk stops once nothing moves (same result); False: every block of the horizon
    # (a lax.scan, as reverse-mode differentiation needs; log=True runs it too)
    stop_settled: bool = True
    # sampling mode: None, a(x) on the grid j eps; s, the node's restart rule (Controller.sampling_restart)
    sampling_restart: float | None = None
    # the latency lines' length in controller periods + 1 (None: each latency's own); plants whose
    # latencies it holds share one compile (controllers.plant.split; tune sets it for its plants)
    latency_slots: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "controller", law_type(self.controller))
        object.__setattr__(self, "mode", named(Mode, self.mode, "mode"))
        object.__setattr__(self, "saturation", named(Saturation, self.saturation, "saturation"))
        if not isinstance(self.robot, RobotProfile):
            raise InputError(f"robot must be a RobotProfile, got {type(self.robot).__name__}")
        number_in(self.dt_ctrl, "dt_ctrl", 1e-6, 1.0, unit="s")
        number_in(self.horizon, "horizon", 1e-3, 1e5, unit="s")
        if self.controller_profile is not None and not isinstance(self.controller_profile, RobotProfile):
            raise InputError(f"controller_profile must be a RobotProfile, got {type(self.controller_profile).__name__}")
        controller_of(self, None)  # the controller's own checks (mode, saturation, estimator, stop rule)
        if self.precision not in PRECISIONS:
            raise InputError(f"precision must be float64 or float32, got {self.precision!r}")
        for name, value in (
            ("pose.latency", self.robot.pose.latency),
            ("command_latency", self.robot.command_latency),
        ):
            if value > 0 and self.delay_steps(value) == 0:
                raise InputError(
                    f"robot profile: {name} = {value:g} s rounds to 0 controller periods; it must be 0 or "
                    f">= dt_ctrl / 2 = {self.dt_ctrl / 2:g} s"
                )
            simulated = self.delay_steps(value) * self.dt_ctrl
            if abs(simulated - value) > 0.01 * value:
                warnings.warn(
                    f"robot profile: {name} = {value:g} s is simulated as {self.delay_steps(value)} controller "
                    f"periods = {simulated:g} s (dt_ctrl = {self.dt_ctrl:g} s)",
                    RoundedToPeriod,
                    stacklevel=3,
                )
        rate = self.robot.pose.rate_hz
        if rate is not None and abs(1.0 / (self.pose_every * self.dt_ctrl) - rate) > 0.01 * rate:
            warnings.warn(
                f"robot profile: pose.rate_hz = {rate:g} Hz is simulated as a pose every {self.pose_every} "
                f"controller periods = {1.0 / (self.pose_every * self.dt_ctrl):g} Hz (dt_ctrl = {self.dt_ctrl:g} s)",
                RoundedToPeriod,
                stacklevel=3,
            )
        if not isinstance(self.stop_settled, bool):
            raise InputError(f"stop_settled must be True or False, got {self.stop_settled!r}")
        for name in ("block", "chunk"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise InputError(f"{name} must be an integer >= 1, got {value}")
        if self.latency_slots is not None:
            need = latency_slots((self.robot,), self.dt_ctrl)
            if not (isinstance(self.latency_slots, int) and self.latency_slots >= need):
                raise InputError(
                    f"latency_slots must be an integer >= {need} (the robot's latencies in controller "
                    f"periods + 1), got {self.latency_slots!r}"
                )

    @property
    def steps(self) -> int:
        return self.blocks * self.block

    @property
    def blocks(self) -> int:
        return int(math.ceil(round(self.horizon / self.dt_ctrl, 6) / self.block))

    def delay_steps(self, seconds: float) -> int:
        """A latency in whole controller periods, rounded half up."""
        return latency_updates(seconds, self.dt_ctrl)

    @property
    def pose_every(self) -> int:
        """Controller updates per pose of the profile's pose model (>= 1; 1: a pose every update)."""
        return pose_every(self.robot, self.dt_ctrl)


def controller_settings(controller: Any, robot: RobotProfile, horizon: float, **overrides: Any) -> Settings:
    """The Settings a controller (a ``controllers.spec.ControllerSpec``, or a V file's
    ``controller`` section, read by ``ControllerSpec.from_json``) runs under on ``robot``: its
    mode, period, tolerances, saturation, heading rule and pose estimate, the estimate predicting
    with the controller's own profile (as the robot node does, whatever ``robot`` is), the logging
    block of ``block_for``. ``overrides`` replace any field (a shorter period, log=True, ...)."""
    from .spec import ControllerSpec

    spec = controller if isinstance(controller, ControllerSpec) else ControllerSpec.from_json(controller)
    fields: dict[str, Any] = dict(
        controller=spec.law,
        dt_ctrl=spec.period,
        horizon=horizon,
        robot=robot,
        mode=spec.mode,
        saturation=spec.saturation,
        estimator_gain=spec.estimator_gain,
        heading_margin=spec.heading_margin,
        tol_position=spec.tol_position,
        tol_heading=spec.tol_heading,
        stop=spec.stop,
        block=block_for(spec.period),
        controller_profile=spec.profile,
    )
    unknown = set(overrides) - set(Settings.__dataclass_fields__)
    if unknown:
        raise InputError(f"controller_settings: unknown Settings field(s) {', '.join(sorted(unknown))}")
    return Settings(**(fields | overrides))


def of_mode(mode: Mode | str, saturation: Saturation | str, estimator_gain: float | None) -> dict[str, Any]:
    """The mode, saturation and estimator gain a mode runs with, as Settings fields: continuous
    mode keeps the saturation and the estimator asked for, sampling mode clips and has no
    estimator (the one place that rule is written for the callers that set both modes)."""
    mode = named(Mode, mode, "mode")
    if mode is Mode.CONTINUOUS:
        return dict(mode=mode, saturation=named(Saturation, saturation, "saturation"), estimator_gain=estimator_gain)
    return dict(mode=mode, saturation=Saturation.CLIP, estimator_gain=None)


def law_of(settings: Settings, V: Callable | None) -> Law:
    """The control law a Settings runs: its law type with V (ignored by the baselines)."""
    return settings.controller.of(V)


def controller_of(settings: Settings, V: Callable | None, checked: bool = True) -> Controller:
    """The controller a Settings runs: its own profile (``controller_profile``, else the plant's)
    saturates and predicts; the plant is ``settings.robot``. ``checked=False``: inside the
    simulator's compiled loop, its numbers traced (checked when the Settings was made)."""
    make = Controller if checked else functools.partial(unchecked, Controller, None)
    return make(
        law=law_of(settings, V),
        mode=settings.mode,
        saturation=settings.saturation,
        profile=settings.controller_profile or settings.robot,
        period=settings.dt_ctrl,
        tol_position=settings.tol_position,
        tol_heading=settings.tol_heading,
        heading_margin=settings.heading_margin,
        estimator_gain=settings.estimator_gain,
        stop=settings.stop,
        sampling_restart=settings.sampling_restart,
    )

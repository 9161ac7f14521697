"""A recorded trial against the simulator (docs/deploy.md, "Comparing with the simulator"): the
controller a trial ran (from its log, or for a recording from the preset or V file the node was
given), where a recording's trial starts, the trial read as a path and its metrics, the same
controller re-simulated from the same start, and the distance between the two paths.

``lyapopt compare`` is the command line over these; the robot node fills its own parameters from
:func:`configured` too, so a recording is re-simulated with the controller the node ran."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np

from lyapopt.errors import InputError
from lyapopt.validate import number_in

from ..controller import Mode, Saturation, named
from ..laws import reached
from ..settings import block_for, controller_settings
from ..simulator import Metrics, simulate
from ..spec import ControllerSpec

DEFAULT_RATE_HZ = 500.0  # Hz, the node's controller rate unless the V file or a parameter sets one
RATE_HZ_RANGE = (1.0, 10000.0)  # Hz, the rates the node runs at (its rate_hz parameter's range)
MARKER_OFFSET_RANGE = (-1.0, 1.0)  # m, the pose's point ahead of the axle centre (marker_offset)
METRICS = Metrics._fields  # the simulator's metrics, in its order


class Run(NamedTuple):
    """A trajectory: times (s) of the states x (N, 3) and of the commands u (M, 2)."""

    t_x: np.ndarray
    x: np.ndarray
    t_u: np.ndarray
    u: np.ndarray


class Configured(NamedTuple):
    """The controller a preset and a V file name, as the node runs it unless told otherwise."""

    family: Any  # V's family (lyapopt.candidates); None: a law without V (a peer file)
    params: dict[str, np.ndarray]  # V's parameters
    spec: ControllerSpec  # the controller (its period: 1 / rate_hz)
    v_doc: dict[str, Any] | None  # family, family_options, params: what rebuilds V (None: no V)
    source: str  # "preset P3" or the V file's path
    rate_hz: float

    @property
    def robot(self):
        """The profile the controller saturates and predicts with."""
        return self.spec.profile


def configured(preset: str = "P1", spec: str = "") -> Configured:
    """The V and controller of the V file ``spec`` where it has a ``controller`` section
    (``controllers.spec.file_spec``), else the preset's (docs/math.md section 5, ``Preset.spec``)
    with the file's V; the rate the file's period, else DEFAULT_RATE_HZ. A peer file
    (``controllers.spec.load_peer``) gives its law without V (family None, v_doc None). Raises
    ValueError for an unknown preset and lyapopt.vfile.VFileError for a bad file."""
    from lyapopt import vfile
    from lyapopt.candidates import VALPHA

    from ..presets import get_preset
    from ..spec import check_unicycle, file_spec, is_peer_file, load_peer

    p = get_preset(preset)
    family, params, source = VALPHA, p.valpha_params(), f"preset {p.name}"
    v_doc = {"family": VALPHA.name, "family_options": {}, "params": {"alpha": p.alpha}}
    controller = p.spec(1.0 / DEFAULT_RATE_HZ)
    if spec and is_peer_file(spec):  # a tuned peer: its law and gains, no V
        controller = load_peer(spec)
        return Configured(None, {}, controller, None, spec, 1.0 / controller.period)
    if spec:
        vf = vfile.load(spec)
        check_unicycle(vf, spec)
        family, params, source = vf.family, vf.params, spec
        v_doc = {
            "family": vf.family.name,
            "family_options": dict(vf.family.options),
            "params": {k: np.asarray(v).tolist() for k, v in vf.params.items()},
        }
        if "controller" in vf.raw:
            controller = file_spec(vf)
    return Configured(family, params, controller, v_doc, source, 1.0 / controller.period)


def recorded_config(
    preset: str = "P1",
    spec: str = "",
    rate_hz: float | None = None,
    goal: tuple[float, float, float] = (0.0, 0.0, 0.0),
    marker_offset: float = 0.0,
) -> dict[str, Any]:
    """The parameters of a recording made by a node given only these (a rosbag2 recording does not
    carry them): the keys of a trial log's parameters that compare reads, the controller as
    ``ControllerSpec.to_json`` writes it."""
    c = configured(preset, spec)
    rate = number_in(c.rate_hz if rate_hz is None else rate_hz, "rate_hz", *RATE_HZ_RANGE, unit="Hz")
    if len(goal) != 3 or not all(math.isfinite(g) for g in goal):
        raise InputError(f"goal must be 3 finite numbers x, y, yaw, got {goal}")
    marker_offset = number_in(marker_offset, "marker_offset", *MARKER_OFFSET_RANGE, unit="m")
    return {
        "source": c.source,
        "V": c.v_doc,
        "controller": dataclasses.replace(c.spec, period=1.0 / rate).to_json(),
        "goal": [float(g) for g in goal],
        "rate_hz": rate,
        "marker_offset": marker_offset,
    }


def trial_spec(config: dict[str, Any]) -> ControllerSpec:
    """The controller of a trial's parameters (a trial log's header or :func:`recorded_config`,
    docs/deploy.md): their ``controller`` object, read by ``ControllerSpec.from_json``."""
    if "controller" not in config:
        raise InputError("the trial's parameters have no 'controller' object: not a trial of the controller node")
    return ControllerSpec.from_json(config["controller"], "trial.controller")


def with_mode(config: dict[str, Any], mode: str) -> dict[str, Any]:
    """A trial's parameters with its controller's mode replaced (``lyapopt compare --mode``): in
    sampling mode the controller clips and has no estimator (``controllers.settings.of_mode``)."""
    section = dict(config["controller"], mode=named(Mode, mode, "--mode").value)
    if section["mode"] == Mode.SAMPLING.value:
        section.pop("saturation", None)
        section.pop("estimator_gain", None)
    return {**config, "controller": section}


def trial_start(t_cmd: np.ndarray, u: np.ndarray, first_pose: int, config: dict[str, Any], what: str) -> int:
    """The stamp (ns) from which a recording is re-simulated: its first non-zero command, the node's
    first, where a pose precedes it. Where the poses begin later, the first command a whole number
    of oscillation periods 2 pi / omega later for which a pose exists: the law's phase there is its
    phase at the start (docs/deploy.md, "Comparing with the simulator"); under time scaling the
    phase runs slower than the clock, so such a recording is refused."""
    moving = np.flatnonzero(np.any(u != 0, axis=1))
    if moving.size == 0:
        raise InputError(f"{what}: no non-zero command: nothing to compare")
    first = int(t_cmd[moving[0]])
    if first >= first_pose:
        return first
    spec = trial_spec(config)
    if not spec.oscillates:  # a law without memory of its start: any command with a pose before it
        later = t_cmd[moving[0] :]
        if later[-1] >= first_pose:
            return int(later[np.argmax(later >= first_pose)])
        raise InputError(f"{what}: no command has a pose before it (the poses begin after the last one): nothing to compare")
    if spec.mode is Mode.CONTINUOUS and spec.saturation is Saturation.TIME_SCALE:
        raise InputError(
            f"{what}: the poses begin {(first_pose - first) * 1e-9:.3f} s after the first command, and "
            "under time scaling the law's phase there is unknown: record the poses from before the node starts"
        )
    period = 2 * math.pi / spec.gains.omega * 1e9
    half_tick = 0.5e9 / config["rate_hz"]
    later = t_cmd[moving[0] :]
    for n in range(1, int((int(later[-1]) - first) // period) + 1):
        at = int(np.argmin(np.abs(later - (first + n * period))))
        if abs(later[at] - (first + n * period)) <= half_tick and later[at] >= first_pose:
            return int(later[at])
    raise InputError(
        f"{what}: no command a whole number of oscillation periods ({period * 1e-9:g} s) after the first "
        f"one has a pose before it (the poses begin {(first_pose - first) * 1e-9:.3f} s after it): nothing to compare"
    )


def bag_run(rec, config: dict[str, Any], robot, what: str) -> tuple[float, Run, dict[str, float]]:
    """A recording (``controllers.field.recordings.Recording``) as the trial of ``config``: (its start,
    s of the recording's clock; the states from the poses in goal coordinates and the commands,
    t = 0 at :func:`trial_start`; the metrics). ``robot``: the profile that moves the recorded
    commands for the motion metrics (None: as they are; a recording does not say which robot)."""
    from ..frames import goal_state
    from ..robot import held_motion
    from .trial import metrics_of

    t0 = trial_start(rec.t_cmd, rec.u, rec.t_pose[0], config, what)
    x = np.array([goal_state(*p, tuple(config["goal"]), config["marker_offset"]) for p in rec.pose])
    # from the last pose before the first command to the last command (then the node stopped)
    start = int(np.searchsorted(rec.t_pose, t0, side="right")) - 1
    stop = int(np.searchsorted(rec.t_pose, rec.t_cmd[-1], side="right"))
    stop = max(stop, min(start + 2, len(rec.t_pose)))  # never less than a path
    if stop - start < 2:
        raise InputError(f"{what}: fewer than 2 poses from the first command on: no path to compare")
    t_x = (rec.t_pose[start:stop] - t0) * 1e-9
    x = x[start:stop]
    t_x[0] = 0.0  # the last pose before the first command is the start
    keep = rec.t_cmd >= t0
    t_u, u = (rec.t_cmd[keep] - t0) * 1e-9, rec.u[keep]
    spec = trial_spec(config)
    inside = np.asarray(reached(x.T, spec.tol_position, spec.tol_heading))
    # a recording does not say when the node decided to stop: the first pose within the tolerance
    t_goal = t_x[np.argmax(inside)] if inside.any() else math.inf
    status = np.where(t_u >= t_goal, "reached", "run")
    u_applied = u if robot is None else held_motion(t_u, u, robot)
    metrics = metrics_of(t_u, u, u, status, max(t_u[-1], t_x[-1]), x[-1], u_applied)
    # t_conv: since when the poses are within the tolerance for good (the last pose inside)
    outside = np.flatnonzero(~inside)
    entered = 0 if outside.size == 0 else outside[-1] + 1
    metrics["t_conv"] = t_x[entered] if inside[-1] else math.inf
    metrics["saturated_fraction"] = math.nan  # the commands before saturation are not recorded
    return t0 * 1e-9, Run(t_x, x, t_u, u), metrics


def log_run(log) -> tuple[Run, dict[str, float]]:
    """A trial log of the node (``controllers.field.trial.read_trial``) as a path and its metrics: the
    motion metrics of the published commands as the trial's profile moves them (the simulator's
    definition: the node logs what it published, the robot drove what arrived)."""
    from ..robot import held_motion
    from .trial import metrics_of, within

    c, cfg = log.columns, log.config
    x = np.stack([c["x1"], c["x2"], c["x3"]], axis=1)
    u = np.stack([c["u1"], c["u2"]], axis=1)
    u_raw = np.stack([c["u1_raw"], c["u2_raw"]], axis=1)
    u_applied = inside = None
    if "controller" in cfg:  # a trial log of the controller node (not of the excitation drive)
        spec = trial_spec(cfg)
        if spec.robot is not None:
            u_applied = held_motion(c["t"], u, spec.robot)
        inside = np.array([within(tuple(xi), spec.tol_position, spec.tol_heading) for xi in x])
    metrics = metrics_of(c["t"], u_raw, u, c["status"], c["t"][-1], x[-1], u_applied, inside)
    return Run(c["t"], x, c["t"], u), metrics


def controller_period(config: dict[str, Any]) -> tuple[float, int]:
    """The controller period (s) and updates per block of a trial's re-simulation: in sampling
    mode 2 pi / omega must be a whole number of periods (the simulator's rule), so the rate is
    rounded to the nearest such."""
    dt = 1.0 / config["rate_hz"]
    target_block = block_for(dt)
    spec = trial_spec(config)
    if spec.mode is not Mode.SAMPLING:
        return dt, target_block
    per_period = max(1, round(2 * math.pi / spec.gains.omega / dt))
    block = max(b for b in range(1, target_block + 1) if per_period % b == 0)
    return 2 * math.pi / spec.gains.omega / per_period, block


def resimulate(config: dict[str, Any], x0: np.ndarray, horizon: float, robot) -> tuple[dict[str, float], Run]:
    """``controllers.simulate`` from x0 on ``robot`` with the trial's V, gains, mode, period,
    limits and tolerances; the controller saturates and predicts with the trial's own profile
    (the node's), whatever the robot is. The Run's commands are the published ones, as a trial
    records them."""
    from lyapopt.candidates import get_family

    v = config["V"]
    family, params = None, {}
    if v is not None:  # None: a law without V (a peer file)
        family = get_family(v["family"], **v.get("family_options", {}))
        params = family.validate(v["params"])
    dt, block = controller_period(config)
    spec = dataclasses.replace(trial_spec(config), period=dt)
    # a trial without its profile (an old log): the controller predicted with the plant's
    model = spec.robot
    settings = controller_settings(spec, robot, max(horizon, dt * block), block=block, log=True, controller_profile=model)
    metrics, traj = simulate(
        settings,
        np.asarray(x0, float)[None],
        V=None if family is None else family.V,
        v_params={k: np.asarray(a)[None] for k, a in params.items()},
        gains=spec.gains,
    )
    t, x, u = (np.asarray(a)[0] for a in (traj.t, traj.x, traj.u_published))
    return {k: float(np.asarray(getattr(metrics, k))[0]) for k in METRICS}, Run(t, x, t, u)


def deviation(real: Run, sim: Run) -> dict[str, float]:
    """Distance between the real and the simulated position at the real pose times (m): the
    simulation, which starts from the real start in the goal frame, interpolated at each real
    pose time up to the end of both."""
    keep = (real.t_x >= sim.t_x[0]) & (real.t_x <= sim.t_x[-1])
    t = real.t_x[keep]
    if t.size == 0:
        return {"max_m": math.nan, "rms_m": math.nan}
    xs = np.stack([np.interp(t, sim.t_x, sim.x[:, i]) for i in range(2)], axis=1)
    d = np.hypot(*(real.x[keep, :2] - xs).T)
    return {"max_m": float(d.max()), "rms_m": float(np.sqrt(np.mean(d**2)))}


LAW_CHECK_SECONDS = 1.0  # s, the first part of a trial whose commands must be the law's
LAW_CHECK_LIMIT = 0.1  # rms of the command difference over the bounds above which they are not


def law_check(real: Run, sim: Run, bounds: tuple[float, float], seconds: float = LAW_CHECK_SECONDS) -> dict[str, Any]:
    """Whether a trial's published commands are the re-simulated law's (docs/deploy.md, "Comparing
    with the simulator"): over its first ``seconds``, at each simulated update, the recorded command
    then in force against the simulated one, each input over its bound (``bounds``: max_linear,
    max_angular); rms over both inputs, and the largest. The two start from the same pose, so in
    the first second they differ only by the plant's effect on the poses the law reads."""
    keep = sim.t_u <= min(seconds, real.t_u[-1]) if real.t_u.size else np.zeros(sim.t_u.shape, bool)
    t = sim.t_u[keep]
    if t.size == 0:
        return {"seconds": seconds, "rms": math.nan, "max": math.nan, "limit": LAW_CHECK_LIMIT, "matches": False}
    held = np.clip(np.searchsorted(real.t_u, t, side="right") - 1, 0, len(real.t_u) - 1)
    d = (real.u[held] - sim.u[keep]) / np.asarray(bounds, float)
    rms = float(np.sqrt(np.mean(d**2)))
    return {
        "seconds": seconds,
        "rms": rms,
        "max": float(np.max(np.abs(d))),
        "limit": LAW_CHECK_LIMIT,
        "matches": bool(rms <= LAW_CHECK_LIMIT),
    }

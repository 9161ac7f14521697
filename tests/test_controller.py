"""One contract for every law of the registry (``controllers.controller.LAWS``): its published
commands stay inside the controller's profile (box and wheel diamond), it converges from the
published start (docs/math.md section 5) on the Burger, and the robot node's update
(``lyapopt_tb3.law``) and the simulator agree update for update, because both call
``controllers.controller.update``. Plus the controller's own checks and types."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from controllers import BURGER, IDEAL, Settings, get_preset, simulate
from controllers.controller import (
    LAWS,
    Controller,
    GradientLaw,
    LawParams,
    Mode,
    Saturation,
    init,
    named,
    update,
)
from controllers.laws import AicardiGains, AstolfiGains, GracefulGains
from controllers.presets import PUBLISHED_START
from controllers.simulator import controller_of
from lyapopt.candidates import VALPHA
from lyapopt.errors import InputError

P1 = get_preset("P1")
_GRACEFUL = json.loads((Path(__file__).resolve().parents[1] / "examples/peers/graceful.json").read_text())["controller"]
# the Burger's limits without the driver's truncation, which the controller's saturation applies
# for a robot that has it (a dead zone that stops Aicardi's law short of 5 mm on any plant)
LIMITS = BURGER.replace(name="burger-limits", truncate=0.0)
# each law of the registry with gains that converge from the published start, its mode, and the
# horizon within which it does on the Burger (s)
CASES = {
    "gradient": (P1.gains(), "sampling", 70.0),  # measured 55.8 s (P1 continuous: over 150 s)
    "astolfi": (AstolfiGains(3.0, 8.0, -1.5), "continuous", 20.0),
    "aicardi": (AicardiGains(1.0, 2.0, 1.0), "continuous", 20.0),
    # the tuned peer's (examples/peers/graceful.json): nav2's defaults never reach the wheel limit
    "graceful": (GracefulGains(**{k: v for k, v in _GRACEFUL.items() if k in GracefulGains._fields}), "continuous", 20.0),
}


def test_every_law_of_the_registry_has_a_case():
    assert set(CASES) == set(LAWS)


def _run(name: str, robot, horizon: float, dt: float = 2e-3, log: bool = True):
    """The law configured for the Burger (its profile saturates the commands) on the plant ``robot``."""
    gains, mode, _ = CASES[name]
    settings = Settings(
        controller=name, mode=mode, dt_ctrl=dt, horizon=horizon, robot=robot, block=1, log=log,
        tol_position=P1.tol_position, tol_heading=P1.tol_heading, controller_profile=LIMITS,
    )  # fmt: skip
    kw = dict(V=VALPHA.V, v_params={"alpha": np.array([P1.alpha])}) if name == "gradient" else {}
    m, tr = simulate(settings, np.array([PUBLISHED_START]), gains=gains, **kw)
    return settings, m, tr


@pytest.mark.parametrize("name", sorted(LAWS))
def test_the_law_converges_from_the_published_start_within_the_burger_limits(name):
    """On an ideal plant (the Burger's driver truncates commands below 0.01 m/s, which stops
    Aicardi's law short of a 5 mm tolerance: a property of that plant, not of the contract)."""
    _, _, horizon = CASES[name]
    settings, m, tr = _run(name, IDEAL, horizon, log=False)
    assert math.isfinite(float(m.t_conv[0])), f"{name} must converge within {horizon} s"
    assert float(m.final_error[0]) <= P1.tol_position
    # what the robot did stays within the box (the published command is inside it by construction)
    assert float(m.max_u1[0]) <= BURGER.max_linear * (1 + 1e-12)
    assert float(m.max_u2[0]) <= BURGER.max_angular * (1 + 1e-12)


def _node_commands(settings, params, t, x) -> np.ndarray:
    """The node's jitted update over the simulator's poses x at times t: rows (u_raw, u)."""
    from lyapopt_tb3.law import Law, LawState, make_update

    step = make_update(Law(controller_of(settings, VALPHA.V), params))
    state, out = LawState(), []
    for k in range(len(t)):
        state, up = step(state, x[k], float(t[k]))
        out.append((*up.u_raw, *up.u))
    return np.array(out)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_the_node_and_the_simulator_run_the_same_update(name):
    """The node's jitted update over the simulator's poses and times gives the simulator's raw
    and published commands to 1e-12, and stops at the same update; every published command is
    inside the box and the wheel diamond of the controller's profile."""
    settings, m, tr = _run(name, BURGER, 4.0)
    t, x, u_raw, _ = (np.asarray(a)[0] for a in tr[:4])
    gains = CASES[name][0]
    v_params = {"alpha": np.asarray(P1.alpha)} if name == "gradient" else jnp.zeros(())
    out = _node_commands(settings, LawParams(v_params, gains), t, x)
    np.testing.assert_allclose(out[:, 0:2], u_raw, rtol=0, atol=1e-12)
    pub = out[:, 2:4]
    assert np.all(np.abs(pub[:, 0]) <= BURGER.max_linear) and np.all(np.abs(pub[:, 1]) <= BURGER.max_angular)
    wheel = np.abs(pub[:, 0]) + 0.5 * BURGER.separation * np.abs(pub[:, 1])
    assert wheel.max() <= BURGER.wheel_limit * (1 + 1e-12)
    assert np.any(np.abs(u_raw[:, 0]) + 0.08 * np.abs(u_raw[:, 1]) > BURGER.wheel_limit), "must cover saturation"


def test_the_node_and_the_simulator_agree_through_the_wheel_dynamics():
    """The stop rule predicting through a profile with wheel dynamics (a lag, the Gazebo limiter)
    and the estimator carrying 10 ms of command latency (5 commands in flight): the node's update over
    the simulator's poses gives the law's commands to 1e-12 (the pose arrives at every update, so
    the logged true pose is the one the controller saw)."""

    robot = BURGER.replace(name="burger+dynamics", command_latency=0.01, wheel_time_constant=0.05, linear_acceleration=1.0)
    settings = Settings(
        mode="continuous", dt_ctrl=2e-3, horizon=4.0, robot=robot, block=1, log=True, estimator_gain=1.0,
        saturation="time_scale", heading_margin=0.5, tol_position=P1.tol_position, tol_heading=P1.tol_heading,
    )  # fmt: skip
    _, tr = simulate(settings, np.array([PUBLISHED_START]), V=VALPHA.V, v_params={"alpha": np.array([P1.alpha])}, gains=P1.gains())
    t, x, u_raw, _ = (np.asarray(a)[0] for a in tr[:4])
    out = _node_commands(settings, LawParams({"alpha": np.asarray(P1.alpha)}, P1.gains()), t, x)
    np.testing.assert_allclose(out[:, 0:2], u_raw, rtol=0, atol=1e-12)
    assert np.ptp(u_raw[:, 0]) > 0.1  # the law moved (the estimate through the dynamics fed it)


def test_the_controller_saturates_with_its_own_profile_not_the_plant():
    """The controller configured for the Burger on an ideal plant publishes Burger-limited
    commands (what the node would publish); configured for the ideal box it does not."""
    base = dict(mode="continuous", dt_ctrl=2e-3, horizon=3.0, robot=IDEAL, block=1, log=True)
    kw = dict(V=VALPHA.V, v_params={"alpha": np.array([P1.alpha])}, gains=P1.gains())
    x0 = np.array([PUBLISHED_START])
    _, own = simulate(Settings(**base, controller_profile=BURGER), x0, **kw)
    _, ideal = simulate(Settings(**base), x0, **kw)
    wheel = lambda u: np.abs(u[..., 0]) + 0.08 * np.abs(u[..., 1])  # noqa: E731
    assert wheel(np.asarray(own.u)).max() <= BURGER.wheel_limit * (1 + 1e-12)
    assert wheel(np.asarray(ideal.u)).max() > 1.2 * BURGER.wheel_limit


def test_one_update_by_hand():
    """P1 continuous at the published start, first update, on the ideal box: a = -gamma F^-1 grad V,
    u_raw = a_1 + k1 sqrt(omega |a_12|) sign(a_12), a_2 (cos 0 = 1, sin 0 = 0), then clipped."""
    from controllers.laws import bracket_coefficients

    ctrl = Controller(GradientLaw(VALPHA.V), Mode.CONTINUOUS, profile=IDEAL, period=2e-3)
    x = jnp.array(PUBLISHED_START)[:, None]
    params = LawParams({"alpha": jnp.array([P1.alpha])}, type(P1.gains())(*(jnp.array([g]) for g in P1.gains())))
    _, out = update(ctrl, params, init(ctrl, x), x, 0.0, True)
    grad = np.asarray(jnp.array([-1.0, -1.0, 0.0]))  # V_1 = x1^2 + x2^2 + x3^2 (alpha = 1) at (-1/2, -1/2, 0)
    a = np.asarray(bracket_coefficients(jnp.asarray(grad), jnp.array(PUBLISHED_START), P1.gamma))
    np.testing.assert_allclose(np.asarray(out.a)[:, 0], a, rtol=1e-12)
    u1 = a[0] + P1.k1 * math.sqrt(P1.omega * abs(a[2])) * np.sign(a[2])
    np.testing.assert_allclose(np.asarray(out.u_raw)[:, 0], [u1, a[1]], rtol=1e-12, atol=1e-15)
    expected = np.clip([u1, a[1]], [-IDEAL.max_linear, -IDEAL.max_angular], [IDEAL.max_linear, IDEAL.max_angular])
    np.testing.assert_allclose(np.asarray(out.u)[:, 0], expected, rtol=1e-12, atol=1e-15)


def test_names_map_to_types_only_at_the_edges():
    assert named(Mode, "sampling", "mode") is Mode.SAMPLING and named(Mode, Mode.CONTINUOUS, "mode") is Mode.CONTINUOUS
    assert named(Saturation, "time_scale", "saturation") is Saturation.TIME_SCALE
    with pytest.raises(InputError, match="mode must be sampling or continuous, got 'cont'"):
        named(Mode, "cont", "mode")
    ctrl = Controller(GradientLaw(VALPHA.V), "continuous", "time_scale")
    assert ctrl.mode is Mode.CONTINUOUS and ctrl.saturation is Saturation.TIME_SCALE


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(mode="sampling", saturation="time_scale"), "time_scale needs the gradient controller in continuous"),
        (dict(mode="sampling", estimator_gain=1.0), "estimator_gain needs the gradient controller in continuous"),
        (dict(estimator_gain=1.5), r"estimator_gain must be a number in \(0, 1\]"),
        (dict(period=0.0), r"period must be in \[1e-06, 1\] s"),
        (dict(tol_position=0.0), "tol_position must be a finite number > 0 m"),
        (dict(heading_margin=-1.0), "heading_margin must be >= 0"),
        (dict(profile="burger"), "the controller's profile must be a RobotProfile"),
        (dict(saturation="clamp"), "saturation must be clip or time_scale, got 'clamp'"),
    ],
)
def test_a_bad_controller_is_refused_when_it_is_made(kwargs, message):
    with pytest.raises(InputError, match=message):
        Controller(GradientLaw(VALPHA.V), **kwargs)


def test_the_baselines_take_no_time_scaling():
    with pytest.raises(InputError, match="time_scale needs the gradient controller"):
        Controller(LAWS["astolfi"](), Mode.CONTINUOUS, Saturation.TIME_SCALE)


class _TurnThenDriveGains(NamedTuple):
    k_v: jax.Array
    k_w: jax.Array


@dataclasses.dataclass(frozen=True)
class _TurnThenDrive:
    """A user's law (docs/architecture.md, "Adding a law"): u = (-k_v (x1 cos x3 + x2 sin x3), -k_w x3)."""

    name = "turn-then-drive (test)"
    gains_type = _TurnThenDriveGains
    oscillates = False

    @classmethod
    def of(cls, V):
        return cls()

    def command(self, params, x, t):
        g = params.gains
        return jnp.stack([-g.k_v * (x[0] * jnp.cos(x[2]) + x[1] * jnp.sin(x[2])), -g.k_w * x[2]])


def test_a_users_law_runs_in_the_simulator_by_type_and_once_registered_by_name():
    """Any type following the Law protocol runs (no closed list of laws): its first command is its
    own formula at the start; registered, its name works where names are taken; a type lacking
    the protocol is refused naming what it lacks."""
    from controllers.controller import LAWS, law_type, register_law
    from controllers.profiles import IDEAL
    from controllers.simulator import Settings, simulate
    from lyapopt.errors import InputError

    x0 = np.array([[0.3, -0.2, 0.4]])
    gains = _TurnThenDriveGains(0.5, 1.0)
    settings = Settings(controller=_TurnThenDrive, robot=IDEAL, horizon=0.02, block=1, log=True, dt_ctrl=0.002)
    _, traj = simulate(settings, x0, gains=gains)
    want = [-0.5 * (0.3 * np.cos(0.4) - 0.2 * np.sin(0.4)), -0.4]
    np.testing.assert_allclose(np.asarray(traj.u_raw)[0, 0], want, rtol=1e-12)
    assert law_type(_TurnThenDrive) is _TurnThenDrive
    try:
        register_law(_TurnThenDrive)
        assert law_type("turn-then-drive (test)") is _TurnThenDrive
    finally:
        LAWS.pop(_TurnThenDrive.name, None)

    class NoCommand:
        name, gains_type, oscillates = "x", _TurnThenDriveGains, False

        @classmethod
        def of(cls, V):
            return cls()

    with pytest.raises(InputError, match="law NoCommand lacks command"):
        Settings(controller=NoCommand)

"""The robot node's pure parts (deploy/lyapopt_tb3): the control update against the simulator
(parity to 1e-12, docs/math.md section 2), the trial metrics against the simulator's Metrics, pose
conversions (docs/robot.md, "Pose sources"), parameter validation and the trial log format."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st
from lyapopt_tb3 import convert
from lyapopt_tb3.law import Law, LawState, make_update
from lyapopt_tb3.params import PARAMETERS, ParameterError, default_stamped, resolve

from controllers import IDEAL, GradientGains, get_preset
from controllers.field import trial
from controllers.presets import simulate_preset
from controllers.profiles import BURGER as DEFAULT_ROBOT
from controllers.profiles import (
    BURGER_CLAMP as BURGER,  # the parity of node and simulator, on the former model
)
from controllers.robot import applied, drive, published, unicycle_step
from controllers.spec import ControllerSpec, file_spec
from lyapopt import vfile
from lyapopt.candidates import VALPHA
from lyapopt.problem import Problem

# the former burger-instant (no motor loop, no refusal): the parity below was measured on it
BURGER_INSTANT = BURGER.replace(name="burger-instant", wheel_acceleration=None)

ROOT = Path(__file__).resolve().parents[1]


def node_law(V, v_params, gains, mode, robot, tol_position, tol_heading, saturation="clip",
             heading_margin=math.inf, estimator_gain=None, period=5e-4, stop=None) -> Law:
    """The node's Law as params.resolve makes it, from the fields the tests vary."""
    from controllers.controller import Controller, GradientLaw, LawParams
    from lyapopt.stoprule import StopRule

    ctrl = Controller(
        GradientLaw(V), mode, saturation, robot, period, tol_position, tol_heading, heading_margin,
        estimator_gain, StopRule() if stop is None else stop,
    )
    return Law(ctrl, LawParams(v_params, gains))


def _simulated(preset: str, mode: str, dt: float, horizon: float, robot=IDEAL, saturation="clip"):
    """One simulator run logged at every update: (metrics, t, x, u_raw, u, final state)."""
    m, tr = simulate_preset(
        preset, mode=mode, dt_ctrl=dt, horizon=horizon, block=1, log=True, robot=robot, saturation=saturation
    )
    t, x, u_raw, u = (np.asarray(a)[0] for a in tr[:4])
    x_end = np.asarray(unicycle_step(x[-1], u[-1], dt))
    return m, t, x, u_raw, u, x_end


def _law(preset: str, mode: str, robot=IDEAL, saturation="clip", period=5e-4) -> Law:
    p = get_preset(preset)
    return node_law(
        VALPHA.V,
        p.valpha_params(),
        GradientGains(p.gamma, p.k1, p.k2, p.omega),
        mode,
        robot,
        p.tol_position,
        p.tol_heading,
        saturation,
        period=period,
    )


def _replay(law: Law, t, x):
    """The node's update over the simulator's poses and times."""
    update, state, out = make_update(law), LawState(), []
    for k in range(len(t)):
        state, up = update(state, x[k], float(t[k]))
        out.append((*up.u_raw, *up.u, up.reached))
    return np.array(out)


@pytest.mark.parametrize("mode", ["sampling", "continuous"])
def test_node_update_equals_the_simulator_command(mode):
    """Same pose, same time, same held a: the same command to 1e-12, raw and saturated, over
    3 s at 0.5 ms (six sampling periods, saturation active at the start)."""
    m, t, x, u_raw, u, _ = _simulated("P1", mode, 5e-4, 3.0)
    out = _replay(_law("P1", mode), t, x)
    assert np.max(np.abs(out[:, 0:2] - u_raw)) <= 1e-12
    assert np.max(np.abs(out[:, 2:4] - u)) <= 1e-12
    assert np.any(np.abs(u_raw[:, 1]) > 2.84), "the test must cover saturation"


@pytest.mark.parametrize("mode", ["sampling", "continuous"])
def test_node_under_burger_publishes_what_the_simulated_firmware_turns_into_the_motion(mode):
    """Under burger-instant (the firmware path, wheels at once) the node publishes the box-and-wheel-clipped command; through the
    firmware path (truncation, per-wheel clamp, quantum) it is the simulator's motion to 1e-12."""
    m, t, x, u_raw, u, _ = _simulated("P1", mode, 5e-4, 3.0, robot=BURGER_INSTANT)
    out = _replay(_law("P1", mode, robot=BURGER_INSTANT), t, x)
    assert np.max(np.abs(out[:, 0:2] - u_raw)) <= 1e-12
    pub = out[:, 2:4]
    np.testing.assert_allclose(pub, np.asarray(published(u_raw.T, BURGER_INSTANT)).T, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(applied(pub.T, BURGER_INSTANT)).T, u, rtol=0, atol=1e-12)
    wheels = np.abs(np.stack([pub[:, 0] + 0.08 * pub[:, 1], pub[:, 0] - 0.08 * pub[:, 1]]))
    assert wheels.max() <= BURGER_INSTANT.wheel_limit * (1 + 1e-12), "the firmware must never clip the command"
    assert np.any(np.abs(u_raw[:, 0]) + 0.08 * np.abs(u_raw[:, 1]) > BURGER_INSTANT.wheel_limit), (
        "must cover clipping"
    )


def test_node_under_time_scaling_runs_the_simulator_law():
    """saturation time_scale (continuous, burger): the law's own time slows by the factor its
    command exceeds the wheels; the node's raw and published commands equal the simulator's to
    1e-12, and no published command leaves the wheel diamond."""
    m, t, x, u_raw, u, _ = _simulated("P3", "continuous", 5e-4, 3.0, robot=BURGER_INSTANT, saturation="time_scale")
    out = _replay(_law("P3", "continuous", robot=BURGER_INSTANT, saturation="time_scale"), t, x)
    assert np.max(np.abs(out[:, 0:2] - u_raw)) <= 1e-12
    pub = out[:, 2:4]
    np.testing.assert_allclose(np.asarray(applied(pub.T, BURGER_INSTANT)).T, u, rtol=0, atol=1e-12)
    wheels = np.abs(pub[:, 0]) + 0.08 * np.abs(pub[:, 1])
    assert wheels.max() <= BURGER_INSTANT.wheel_limit * (1 + 1e-12)
    # the direction of the raw command is kept (only its size and the law's clock change)
    big = np.hypot(*u_raw.T) > 1e-6
    cross = pub[big, 0] * u_raw[big, 1] - pub[big, 1] * u_raw[big, 0]
    assert np.max(np.abs(cross)) < 1e-12 and np.all(pub[big, 0] * u_raw[big, 0] >= 0)
    assert np.any(np.abs(u_raw[:, 0]) + 0.08 * np.abs(u_raw[:, 1]) > 1.5 * BURGER_INSTANT.wheel_limit), (
        "must cover scaling"
    )


@pytest.mark.parametrize("margin", [math.inf, 0.0, 0.5])
def test_the_node_sees_the_simulator_heading_through_pi(margin):
    """The quadratic tuned law of examples/tuned_quadratic.json (time scaling, burger) from
    (0.5, 0.5, pi/2), whose heading passes pi: the node, given the pose's wrapped heading, sees the
    simulator's heading (``law_heading``: on through pi, a whole turn back beyond pi + margin),
    commands equal to 1e-12 raw and published, and it stops at the simulator's update."""
    from controllers import Settings, simulate
    from controllers.laws import wrap
    from lyapopt.candidates import get_family

    doc = json.loads((ROOT / "examples" / "tuned_quadratic.json").read_text())
    c, family = doc["controller"], get_family(doc["family"])
    params = family.validate(doc["params"])
    gains = ControllerSpec.from_json(c).gains
    settings = Settings(
        mode="continuous",
        dt_ctrl=0.002,
        horizon=9.0,
        robot=BURGER_INSTANT,
        saturation="time_scale",
        heading_margin=margin,
        block=1,
        log=True,
    )
    m, tr = simulate(
        settings,
        np.array([[0.5, 0.5, math.pi / 2]]),
        V=family.V,
        v_params={k: np.asarray(v)[None] for k, v in params.items()},
        gains=gains,
    )
    t, x, u_raw, u = (np.asarray(a)[0] for a in tr[:4])
    assert np.max(np.abs(x[:, 2])) > math.pi + 0.3, "the heading must pass pi"
    law = node_law(family.V, params, gains, "continuous", BURGER_INSTANT, 0.005, 0.05, "time_scale", margin, period=0.002)
    pose = x.copy()
    pose[:, 2] = np.asarray(wrap(x[:, 2], np))  # what goal_state gives the node
    out = _replay(law, t, pose)
    # the pose's wrapped heading is the unwound one less whole turns to 1e-15 rad (rounding of
    # arctan2 and of 2 pi k at |x3| up to 7 rad), which oscillation terms of up to 50 rad/s carry
    # into the 12th digit: 1e-12 relative to the run's largest raw command
    assert np.max(np.abs(out[:, 0:2] - u_raw)) <= 1e-12 * np.max(np.abs(u_raw))
    np.testing.assert_allclose(np.asarray(applied(out[:, 2:4].T, BURGER_INSTANT)).T, u, rtol=0, atol=1e-12)
    first = np.flatnonzero(out[:, 4])
    assert first.size == 1 and t[first[0]] == pytest.approx(float(m.t_stop[0]), abs=1e-12)


@pytest.mark.parametrize("margin", [math.inf, 0.5])
def test_the_node_runs_the_lateral_law_update_for_update(margin):
    """The default tuned law, examples/tuned.json (lateral V, time scaling), on burger-instant from
    (0.5, 0.5, 3), whose heading passes pi. Its own time tau integrates
    1 / s(u(x, tau)), and this law amplifies differences in tau: replayed free-running, the node
    drifts from the simulator's rounding (1e-13 of the command per update) to 1e-7 after 6 s, and
    so does a third implementation (a NumPy loop over the per-point law), while both follow the
    simulator's own recurrence tau_(k+1) = tau_k + h / s_k to 1e-12 when fed its s_k. So the node
    is checked update for update: each update starts from the simulator's law time and scale of the
    update before (that recurrence over the logged commands), sees the wrapped heading, and its raw
    and published commands equal the simulator's to 1e-12 of the largest; it stops at the
    simulator's update."""
    from controllers import Settings, simulate
    from controllers.laws import wrap
    from controllers.robot import time_scale
    from controllers.stopping import StopRule, approach_scale
    from lyapopt import vfile

    vf = vfile.load(str(ROOT / "examples" / "tuned.json"))
    assert vf.family.name == "lateral"
    gains = file_spec(vf).gains
    settings = Settings(
        mode="continuous", dt_ctrl=0.002, horizon=9.0, robot=BURGER_INSTANT, saturation="time_scale",
        heading_margin=margin, block=1, log=True,
    )  # fmt: skip
    m, tr = simulate(
        settings, np.array([[0.5, 0.5, 3.0]]), V=vf.family.V,
        v_params={k: np.asarray(v)[None] for k, v in vf.params.items()}, gains=gains,
    )  # fmt: skip
    t, x, u_raw, u = (np.asarray(a)[0] for a in tr[:4])
    assert np.max(np.abs(x[:, 2])) > math.pi + 0.3, "the heading must pass pi"
    assert math.isfinite(float(m.t_conv[0]))
    # the law's s: its command over the limits, or the stop rule's approach near the goal if slower
    approach = approach_scale(jnp.asarray(u_raw.T), jnp.asarray(x.T), StopRule(), BURGER_INSTANT.separation)
    scale = np.maximum(np.asarray(time_scale(jnp.asarray(u_raw.T), BURGER_INSTANT)), np.asarray(approach))
    tau = np.concatenate([[0.0], np.cumsum(0.002 / scale)[:-1]])  # the simulator's recurrence
    law = node_law(vf.family.V, vf.params, gains, "continuous", BURGER_INSTANT, 0.005, 0.05, "time_scale", margin, period=0.002)
    update, state, out, clock = make_update(law), LawState(), [], []
    # where the law time, its scale and the previous update's time sit in the node's flat state
    probe, _ = update(LawState(), x[0], 0.0)
    zero = update.unpack(np.zeros_like(probe.ctrl))
    where = {f: np.flatnonzero(update.pack(zero._replace(**{f: jnp.ones_like(getattr(zero, f))}))) for f in ("tau", "scale", "t_prev")}
    assert all(i.size == 1 for i in where.values()), where
    for k in range(len(t)):
        if k:
            flat = state.ctrl.copy()
            flat[where["tau"]], flat[where["scale"]], flat[where["t_prev"]] = tau[k - 1], scale[k - 1], t[k - 1]
            state = state._replace(ctrl=flat)
        pose = np.array([x[k, 0], x[k, 1], float(wrap(x[k, 2], np))])
        state, up = update(state, pose, float(t[k]))
        out.append((*up.u_raw, *up.u, up.reached))
        clock.append((float(state.ctrl[where["tau"]][0]), float(state.ctrl[where["scale"]][0])))
    out, clock = np.array(out), np.array(clock)
    # the node's own step of the recurrence, from the simulator's previous law time and scale
    np.testing.assert_allclose(clock[:, 0], tau, rtol=0, atol=1e-12)
    first = np.flatnonzero(out[:, 4])
    assert first.size == 1 and t[first[0]] == pytest.approx(float(m.t_stop[0]), abs=1e-12)
    moving = ~out[:, 4].astype(bool) & (np.cumsum(out[:, 4]) == 0)
    np.testing.assert_allclose(clock[moving, 1], scale[moving], rtol=1e-12)
    assert np.max(np.abs(out[:, 0:2] - u_raw)) <= 1e-12 * np.max(np.abs(u_raw))
    np.testing.assert_allclose(np.asarray(applied(out[:, 2:4].T, BURGER_INSTANT)).T, u, rtol=0, atol=1e-12)


def _tuned_law_doc():
    from lyapopt.candidates import get_family

    doc = json.loads((ROOT / "examples" / "tuned.json").read_text())
    c, family = doc["controller"], get_family(doc["family"])
    return c, family, family.validate(doc["params"])


@pytest.mark.parametrize(
    "latency, saturation, pose_latency",
    [(0.01, "time_scale", 0.0), (0.0, "time_scale", 0.0), (0.006, "clip", 0.0), (0.01, "time_scale", 0.02)],
)
@pytest.mark.parametrize("gain", [1.0, 0.3])
def test_the_node_estimator_runs_the_simulator_estimator(gain, latency, saturation, pose_latency):
    """The estimator (controllers.estimator) under 10 ms, 6 ms or no command latency, with time
    scaling or clipping, poses at 20 Hz (also 20 ms late: the estimate of then is corrected and
    carried to now) and a wheel acceleration limit it does not predict (so fresh poses
    correct it): given the poses the simulator's controller received and whether each was fresh,
    the node's raw and published commands equal the simulator's to 1e-12, it stops at the
    simulator's update, and the pose it acts on is closer to the robot's than the pose received."""
    from controllers import Settings, simulate

    c, family, params = _tuned_law_doc()
    gains = ControllerSpec.from_json(c).gains
    robot = BURGER.replace(
        command_latency=latency, pose_rate_hz=20.0, wheel_acceleration=3.0, pose_latency=pose_latency
    )
    n, lag = round(latency / 0.002), round(pose_latency / 0.002)
    settings = Settings(
        mode="continuous", dt_ctrl=0.002, horizon=12.0, robot=robot, saturation=saturation,
        heading_margin=0.5, estimator_gain=gain, block=1, log=True,
    )  # fmt: skip
    m, tr = simulate(
        settings, np.array([[-0.5, 0.5, -math.pi / 2]]), V=family.V,
        v_params={k: np.asarray(v)[None] for k, v in params.items()}, gains=gains,
    )  # fmt: skip
    t, x, u_raw, u = (np.asarray(a)[0] for a in tr[:4])
    converged = math.isfinite(float(m.t_conv[0]))
    assert converged or saturation == "clip", "the run must converge"  # the tuned law clipped: slower
    law = node_law(family.V, params, gains, "continuous", robot, 0.005, 0.05, saturation, 0.5, gain, 0.002)
    assert law.controller.in_flight == n and law.controller.pose_delay == lag
    update, state, out, seen = make_update(law), LawState(), [], []
    every = settings.pose_every
    pose = x[0]
    for k in range(len(t)):
        fresh = (k - lag) % every == 0
        pose = x[max(k - lag, 0)] if fresh else pose
        state, up = update(state, pose, float(t[k]), fresh)
        out.append((*up.u_raw, *up.u, up.reached))
        seen.append((*up.x_law[:2], *pose[:2]))
    out = np.array(out)
    assert np.max(np.abs(out[:, 0:2] - u_raw)) <= 1e-12 * np.max(np.abs(u_raw))
    # the node's published commands, n updates late, through the wheels: the simulator's motion
    arrived = np.concatenate([np.zeros((n, 2)), out[: len(out) - n, 2:4]])
    _, motion = jax.lax.scan(lambda w, c: drive(c, w, robot, 0.002)[::-1], jnp.zeros(4), jnp.asarray(arrived))
    np.testing.assert_allclose(np.asarray(motion), u, rtol=0, atol=1e-12)
    first = np.flatnonzero(out[:, 4])
    if converged:
        assert first.size == 1 and t[first[0]] == pytest.approx(float(m.t_stop[0]), abs=1e-12)
    else:
        first = [len(t)]
    # the law's pose against the true pose when its command arrives (n updates on), while moving:
    # the estimate's error is the unpredicted wheel acceleration, the held pose's up to 60 ms of motion
    seen, moving = np.array(seen)[: len(seen) - n], slice(0, first[0] - n)
    err = np.hypot(*(seen[:, 0:2] - x[n:, :2]).T)[moving]
    held = np.hypot(*(seen[:, 2:4] - x[n:, :2]).T)[moving]
    # (measured with the lateral law of examples/tuned.json, time scaling: mean 0.07 to 0.10 mm
    # (gain 1), 0.47 to 0.50 mm (gain 0.3: it trusts each pose less) against 3.9 to 8.7 mm; the
    # largest 2.9 to 3.8 mm (gain 1), 5.0 to 5.7 mm (gain 0.3) against 9.6 to 15.6 mm, where the
    # wheels spin up at the start; clipping switches the wheels all the time, so the unpredicted
    # acceleration costs more: mean 0.31 mm (gain 1), 1.68 mm (gain 0.3) against 3.1 mm, the
    # largest 6.0 and 10.3 against 10.0 mm; there only the parity is asserted)
    if saturation == "time_scale":
        mean_bound, max_bound = (0.05, 0.5) if gain == 1.0 else (0.2, 0.6)
        assert np.mean(err) < mean_bound * np.mean(held) and np.max(err) < max_bound * np.max(held)


def test_law_heading_known_answers():
    """On through pi from the branch of the last heading; a whole turn back past pi + margin."""
    from controllers.laws import law_heading, reached

    pi = math.pi
    cases = [  # measured (wrapped), previous, margin -> seen
        (-pi + 0.1, pi - 0.05, math.inf, pi + 0.1),
        (-pi + 0.1, pi - 0.05, 0.2, pi + 0.1),
        (-pi + 0.1, pi - 0.05, 0.05, -pi + 0.1),
        (-pi + 0.1, 2 * pi, math.inf, 3 * pi + 0.1 - 2 * pi),
        (0.3, 4 * pi + 0.2, math.inf, 4 * pi + 0.3),
        (0.3, 4 * pi + 0.2, 1.0, 0.3),
        (0.3, 0.2, 0.0, 0.3),
    ]
    for measured, previous, margin, seen in cases:
        assert float(law_heading(measured, previous, margin)) == pytest.approx(seen, abs=1e-12), (
            measured,
            previous,
            margin,
        )
    # the stopping rule counts whole turns as none
    assert bool(reached(np.array([0.0, 0.0, 2 * pi + 0.01]), 0.005, 0.05))
    assert not bool(reached(np.array([0.0, 0.0, pi]), 0.005, 0.05))


def test_node_stops_where_the_simulator_stops():
    """P3 in sampling mode to convergence at 2 ms under the default stop rule: the node decides to
    stop at the simulator's update, then publishes the braking ramp (the faster wheel a h slower
    each update) down to zero and holds zero; every command equal to 1e-12."""
    m, t, x, u_raw, u, _ = _simulated("P3", "sampling", 2e-3, 50.0)
    out = _replay(_law("P3", "sampling", period=2e-3), t, x)
    first = np.flatnonzero(out[:, 4])
    assert first.size == 1 and t[first[0]] == pytest.approx(float(m.t_stop[0]), abs=1e-12)
    assert 40.0 < t[first[0]] < 50.0
    assert np.all(out[first[0] :, 0:2] == 0.0)  # the law is off
    wheel = np.abs(out[first[0] :, 2]) + 0.08 * np.abs(out[first[0] :, 3])
    assert np.all(np.diff(wheel) <= 1e-15) and np.all(wheel[np.flatnonzero(wheel == 0)[0] :] == 0)
    assert np.max(np.abs(out[:, 2:4] - u)) <= 1e-12


def test_sampling_holds_a_over_each_period():
    """a is refreshed at t = j eps only: within a period a pose change does not change a."""
    update = make_update(_law("P1", "sampling"))
    s0, up0 = update(LawState(), np.array([-0.5, -0.5, 0.0]), 0.0)
    s1, up1 = update(s0, np.array([0.3, 0.2, 0.1]), 0.999)
    s2, up2 = update(s1, np.array([0.3, 0.2, 0.1]), 1.0)
    assert up1.a == up0.a and float(update.unpack(s1.ctrl).period[0]) == 0
    assert up2.a != up0.a and float(update.unpack(s2.ctrl).period[0]) == 1


def test_non_finite_command_is_an_error_not_a_message():
    law = _law("P1", "continuous")
    update = make_update(law)
    with pytest.raises(FloatingPointError, match="non-finite"):
        update(LawState(), np.array([np.nan, 0.0, 0.0]), 0.0)


def test_trial_metrics_equal_the_simulator_metrics():
    """The node's JSON summary uses the simulator's definitions: over the simulator's own updates
    the accumulator reproduces its Metrics."""
    m, t, x, u_raw, u, x_end = _simulated("P3", "sampling", 2e-3, 50.0)
    status = np.where(t >= float(m.t_stop[0]), "reached", "run")
    p = get_preset("P3")
    inside = np.array([trial.within(tuple(xi), p.tol_position, p.tol_heading) for xi in x])
    got = trial.metrics_of(t, u_raw, u, status, len(t) * 2e-3, x_end, inside=inside)
    assert set(got) >= set(m._fields)
    for name in m._fields:
        want = float(np.asarray(getattr(m, name))[0])
        assert got[name] == pytest.approx(want, rel=1e-9, abs=1e-12), name
    assert got["saturated_fraction"] > 0.01 and got["t_conv"] < 50


@given(st.floats(-math.pi + 1e-9, math.pi))
def test_yaw_round_trips_through_the_quaternion(yaw):
    assert convert.yaw_from_quaternion(*convert.quaternion_from_yaw(yaw)) == pytest.approx(yaw, abs=1e-12)


@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: sum(v * v for v in q) > 1e-3))
@example(q=[0.0, 0.75, 0.0, 0.75])  # a pitch of 90 degrees: skipped
@example(q=[0.1, -0.2, 0.6, 0.7])
def test_the_yaw_of_a_quaternion_is_scipys_z_angle(q):
    """controllers.frames.yaw_of_quaternion (the node's, the recordings' and the physics plant's
    one yaw) against the kept library: scipy's Z angle of the ZYX Euler angles, tilted or not
    (away from the gimbal lock at a pitch of +-90 degrees)."""
    from scipy.spatial.transform import Rotation

    from controllers.frames import yaw_of_quaternion

    q = np.asarray(q) / np.linalg.norm(q)
    x, y, z, w = q
    assume(abs(2 * (w * y - z * x)) < 0.999)  # the pitch off +-90 degrees, where yaw and roll are one angle
    want = Rotation.from_quat(q).as_euler("ZYX")[0]
    got = float(yaw_of_quaternion(*q))
    assert abs(math.remainder(got - want, 2 * math.pi)) < 1e-9
    assert convert.yaw_from_quaternion(*q) == got


def test_goal_frame_known_answers():
    # goal at (1, 2) facing +y: a pose 1 m further along +y, facing +y, is x = (1, 0, 0)
    assert convert.goal_state(1.0, 3.0, math.pi / 2, (1.0, 2.0, math.pi / 2)) == pytest.approx(
        (1.0, 0.0, 0.0), abs=1e-15
    )
    # 1 m to the goal's left (-x in the world) is x2 = +1
    assert convert.goal_state(0.0, 2.0, math.pi / 2, (1.0, 2.0, math.pi / 2)) == pytest.approx(
        (0.0, 1.0, 0.0), abs=1e-15
    )
    # heading error wrapped to (-pi, pi]
    assert convert.goal_state(0.0, 0.0, -3.0, (0.0, 0.0, 3.0))[2] == pytest.approx(
        2 * math.pi - 6.0, abs=1e-12
    )
    # a marker 0.1 m ahead of the axle of a robot at the goal facing 30 degrees
    yaw = math.radians(30)
    x = convert.goal_state(0.1 * math.cos(yaw), 0.1 * math.sin(yaw), yaw, (0.0, 0.0, 0.0), marker_offset=0.1)
    assert x == pytest.approx((0.0, 0.0, yaw), abs=1e-15)


@pytest.mark.parametrize(
    "pose",
    [(math.nan, 0, 0, 0, 0, 1), (0, math.inf, 0, 0, 0, 1), (0, 0, 0, 0, math.nan, 1), (0, 0, 0, 0, 0, 0)],
)
def test_invalid_poses_are_rejected(pose):
    assert not convert.valid_pose(*pose)
    assert convert.valid_pose(0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def test_defaults_come_from_the_preset():
    c = resolve({"preset": "P3"}, environ={})
    p = get_preset("P3")
    assert c.law.params.gains == GradientGains(p.gamma, p.k1, p.k2, p.omega)
    assert (c.law.controller.tol_position, c.law.controller.tol_heading, c.law.controller.mode.value) == (0.03, 0.05, "sampling")
    assert (c.law.controller.profile.max_linear, c.law.controller.profile.max_angular) == (0.22, 2.84) and c.law.controller.profile == DEFAULT_ROBOT
    assert (c.rate_hz, c.pose_topic, c.stamped) == (500.0, "/odom", True)
    assert c.to_json()["V"] == {"family": "valpha", "family_options": {}, "params": {"alpha": 4.0}}
    assert resolve({"pose_source": "pose"}, environ={}).pose_topic == "/pose"


CONTINUOUS_SECTION = dict(
    gamma=0.1, k1=1.0, k2=4.0, omega=math.pi, mode="continuous", period=0.004,
    max_linear=0.2, max_angular=2.0, tol_position=0.01, tol_heading=0.04,
)  # fmt: skip


def _v_file(tmp_path, **controller):
    doc = vfile.build_document(
        VALPHA,
        {"alpha": np.array(2.0)},
        Problem(),
        0.1,
        1e-6,
        {"kappa_max": 16.0, "kappa": 4.0, "satisfied": True},
        {"lyapopt_version": "0.1.0", "date": "2026-01-01T00:00:00+00:00", "command": "test", "seed": 0},
    )
    if controller:  # the gradient law's section, the default stop rule written out (as vfile.controller_section wrote it)
        doc["controller"] = ControllerSpec.from_json({"law": "gradient", "stop": {}, **controller}).to_json()
    path = tmp_path / "V.json"
    vfile.write(str(path), doc)
    return str(path)


def test_the_v_file_controller_section_gives_the_defaults(tmp_path):
    section = dict(CONTINUOUS_SECTION)
    c = resolve({"spec": _v_file(tmp_path, **section)}, environ={})
    assert c.law.params.gains == GradientGains(0.1, 1.0, 4.0, math.pi)
    assert (c.law.controller.mode.value, c.rate_hz, c.law.controller.tol_position, c.law.controller.tol_heading) == ("continuous", 250.0, 0.01, 0.04)
    assert (c.law.controller.profile.max_linear, c.law.controller.profile.max_angular) == (0.2, 2.0)
    assert c.law.controller.profile.wheel_limit == DEFAULT_ROBOT.wheel_limit  # no profile in the file: burger with its box
    assert float(c.law.params.v_params["alpha"]) == 2.0
    # a given parameter beats the file
    assert resolve({"spec": c.source, "rate_hz": 100.0, "k1": 2.0, "k2": 2.0}, environ={}).rate_hz == 100.0


def test_the_heading_margin_travels_from_the_v_file_to_the_node(tmp_path):
    section = dict(CONTINUOUS_SECTION)
    unwound = _v_file(tmp_path, **section)
    assert "heading_margin" not in vfile.load(unwound).raw["controller"]  # inf is the key's absence
    assert file_spec(vfile.load(unwound)).heading_margin == math.inf
    assert resolve({"spec": unwound}, environ={}).law.controller.heading_margin == math.inf
    (tmp_path / "w").mkdir()
    wrapped = _v_file(tmp_path / "w", **section, heading_margin=0.25)
    c = resolve({"spec": wrapped}, environ={})
    assert c.law.controller.heading_margin == 0.25 and c.to_json()["controller"]["heading_margin"] == 0.25
    assert resolve({"spec": wrapped, "heading_margin": -1.0}, environ={}).law.controller.heading_margin == math.inf
    assert resolve({"heading_margin": 0.0}, environ={}).law.controller.heading_margin == 0.0
    assert "heading_margin" not in resolve({}, environ={}).to_json()["controller"]  # the heading unwound
    with pytest.raises(ParameterError, match="parameter 'heading_margin' must be a number"):
        resolve({"heading_margin": math.nan}, environ={})
    for bad in (-0.1, "0.3", math.inf):
        doc = vfile.load(wrapped)
        with pytest.raises(
            vfile.VFileError, match=r"controller.heading_margin' must be a number in \[0, inf\)"
        ):
            ControllerSpec.from_json({**doc.raw["controller"], "heading_margin": bad})


def test_the_estimator_gain_travels_from_the_v_file_to_the_node(tmp_path):
    section = dict(CONTINUOUS_SECTION)
    plain = _v_file(tmp_path, **section)
    assert "estimator_gain" not in vfile.load(plain).raw["controller"]
    assert file_spec(vfile.load(plain)).estimator_gain is None
    c = resolve({"spec": plain}, environ={})
    assert c.law.controller.estimator_gain is None and c.law.controller.in_flight == 0 and "estimator_gain" not in c.to_json()["controller"]
    (tmp_path / "e").mkdir()
    estimating = _v_file(tmp_path / "e", **section, estimator_gain=0.5)
    c = resolve({"spec": estimating, "robot": "burger"}, environ={})
    assert c.law.controller.estimator_gain == 0.5 and c.law.controller.period == 0.004 and c.to_json()["controller"]["estimator_gain"] == 0.5
    assert resolve({"spec": estimating, "estimator_gain": 0.0}, environ={}).law.controller.estimator_gain is None
    # 10 ms of command latency at 500 Hz: five commands on their way
    latent = dataclasses.replace(
        resolve({"spec": estimating, "rate_hz": 500.0}, environ={}).law.controller,
        profile=BURGER.replace(command_latency=0.01),
    )
    assert latent.in_flight == 5
    with pytest.raises(ParameterError, match="'estimator_gain' > 0 needs mode continuous"):
        resolve({"spec": estimating, "mode": "sampling"}, environ={})
    with pytest.raises(ParameterError, match="needs update_on_pose false"):
        resolve({"spec": estimating, "update_on_pose": True}, environ={})
    for bad in (0.0, 1.5, True, "0.5"):
        doc = vfile.load(estimating)
        with pytest.raises(
            vfile.VFileError, match=r"controller.estimator_gain' must be a number in \(0, 1\]"
        ):
            ControllerSpec.from_json({**doc.raw["controller"], "estimator_gain": bad})
    with pytest.raises(vfile.VFileError, match="estimator_gain' needs mode 'continuous', got mode 'sampling'"):
        ControllerSpec.from_json({**vfile.load(estimating).raw["controller"], "mode": "sampling"})


def test_the_launch_parameters_run_the_tuned_file():
    """deploy/config/burger.yaml with examples/tuned.json (the documented launch): it resolves,
    with the file's estimator and the timer-only updates the estimator needs."""
    yaml = pytest.importorskip("yaml")  # comes with the ROS wheels
    doc = yaml.safe_load((ROOT / "deploy" / "config" / "burger.yaml").read_text())
    given = dict(doc["lyapopt_tb3"]["ros__parameters"], spec=str(ROOT / "examples" / "tuned.json"))
    c = resolve(given, environ={})
    assert c.law.controller.estimator_gain == 1.0 and c.update_on_pose is False and c.law.controller.mode.value == "continuous"
    assert resolve({**given, "spec": ""}, environ={}).update_on_pose is True  # the preset: no estimator


def test_after_stale_poses_the_estimate_restarts_at_the_pose():
    """The robot was held at zero: no command is on its way but zero, and the estimate is the pose
    that resumes the run, its heading on the branch of the law's last heading; the past the next
    late pose corrects is that pose, still, since the last update."""
    from controllers.controller import init
    from controllers.controller import resumed as controller_resumed

    law = node_law(VALPHA.V, {"alpha": 2.0}, GradientGains(1.0, 1.0, 4.0, 1.0), "continuous",
                   BURGER.replace(command_latency=0.004, pose_latency=0.004), 0.005, 0.05, estimator_gain=1.0,
                   period=0.002)  # fmt: skip
    ctrl = law.controller
    assert (ctrl.in_flight, ctrl.pose_delay) == (2, 2)
    state = init(ctrl, jnp.zeros((3, 1)))._replace(
        t_prev=jnp.array(4.0), heading=jnp.array([2 * math.pi + 3.0]), estimate=jnp.ones((3, 1)),
        acting=jnp.array([[0.1], [1.0]]), sent=jnp.full((2, 2, 1), 0.3), past=jnp.full((2, 3, 1), 5.0),
        past_acting=jnp.full((2, 2, 1), 0.2), past_t=jnp.array([3.996, 3.998]),
    )  # fmt: skip
    new = controller_resumed(ctrl, state, jnp.array([[0.2], [-0.1], [-3.0]]))
    assert np.all(new.sent == 0) and np.all(new.acting == 0) and np.all(new.past_acting == 0)
    np.testing.assert_allclose(new.estimate[:, 0], [0.2, -0.1, -3.0 + 4 * math.pi], rtol=0, atol=1e-12)
    assert new.heading == state.heading and new.tau == state.tau
    np.testing.assert_array_equal(new.past, jnp.broadcast_to(new.estimate, (2, 3, 1)))
    np.testing.assert_array_equal(new.past_t, jnp.full((2,), 4.0))


def test_a_v_file_without_controller_section_takes_the_preset_gains(tmp_path):
    c = resolve({"spec": _v_file(tmp_path), "preset": "P3"}, environ={})
    p = get_preset("P3")
    assert c.law.params.gains == GradientGains(p.gamma, p.k1, p.k2, p.omega) and c.law.controller.tol_position == 0.03
    assert float(c.law.params.v_params["alpha"]) == 2.0 and c.source.endswith("V.json")


@pytest.mark.parametrize(
    "given, name, allowed",
    [
        ({"rate_hz": 0.0}, "rate_hz", "[1, 10000]"),
        ({"rate_hz": math.nan}, "rate_hz", "[1, 10000]"),
        ({"pose_timeout": -1.0}, "pose_timeout", "(0, 10]"),
        ({"max_linear": 0.0}, "max_linear", "(0, 10]"),
        ({"k1": 1.0}, "'k1' * 'k2'", "equal 4"),
        ({"gamma": -0.05}, "gamma", "a finite number > 0"),
        ({"tol_heading": 4.0}, "tol_heading", "(0, 3.14159]"),
        ({"goal": [0.0, 0.0]}, "goal", "3 finite numbers"),
        ({"robot": "turtle"}, "robot", "unknown profile 'turtle'"),
        ({"robot": 3}, "robot", "must be a string"),
        ({"goal": [0.0, math.inf, 0.0]}, "goal", "3 finite numbers"),
        ({"mode": "fast"}, "mode", "sampling, continuous"),
        ({"pose_source": "gps"}, "pose_source", "odom, pose"),
        ({"preset": "P9"}, "preset", "P1, P2, P3, P4"),
        ({"spec": "/nonexistent/V.json"}, "spec", "cannot read"),
        ({"marker_offset": 2.0}, "marker_offset", "[-1, 1]"),
        ({"cmd_topic": ""}, "cmd_topic", "topic name"),
        ({"rate": 1.0}, "rate", "unknown parameter"),
        ({"estimator_gain": 1.5}, "estimator_gain", "[0, 1]"),
        ({"estimator_gain": -0.1}, "estimator_gain", "[0, 1]"),
        ({"stop_margin": 0.005}, "parameter 'stop_margin'", "below the tolerance it shrinks (0.005 m)"),
        ({"stop_latency": 2.0}, "parameter 'stop_latency'", "[0, 1] s"),
        ({"stop_deceleration": -1.0}, "stop_deceleration", "[0, 1000]"),
        ({"stop": "soon"}, "parameter 'stop'", "file, default, published"),
    ],
)
def test_bad_parameters_name_themselves_and_the_range(given, name, allowed):
    with pytest.raises(ParameterError) as info:
        resolve(given, environ={})
    message = str(info.value)
    assert name in message and allowed in message and "\n" not in message


def test_the_stop_rule_travels_from_the_v_file_and_the_parameters_to_the_node(tmp_path):
    """The V file's controller.stop gives the node's rule; stop_ parameters override it;
    stop_deceleration 0 is the published rule."""
    from lyapopt.stoprule import IMMEDIATE, StopRule, stop_rule_json

    doc = json.loads((ROOT / "examples" / "tuned.json").read_text())
    doc["controller"]["stop"] = {"margin": 0.001, "latency": 0.02}
    path = tmp_path / "v.json"
    path.write_text(json.dumps(doc))
    assert resolve({"spec": str(path)}, environ={}).law.controller.stop == StopRule(margin=0.001, latency=0.02)
    over = resolve({"spec": str(path), "stop_heading_margin": 0.02}, environ={}).law.controller.stop
    assert over == StopRule(margin=0.001, latency=0.02, heading_margin=0.02)
    assert resolve({"stop_deceleration": 0.0}, environ={}).law.controller.stop == IMMEDIATE
    assert resolve({}, environ={}).law.controller.stop == StopRule()  # the preset: the default rule
    assert resolve({"spec": str(path)}, environ={}).to_json()["controller"]["stop"] == stop_rule_json(
        resolve({"spec": str(path)}, environ={}).law.controller.stop
    )
    shipped = str(ROOT / "examples" / "tuned.json")  # its look again at rest, and the parameter that sets it
    assert resolve({"spec": shipped}, environ={}).law.controller.stop.settle == 0.5
    assert resolve({"spec": shipped, "stop_settle": 0.0}, environ={}).law.controller.stop.settle == 0.0
    with pytest.raises(ParameterError, match=r"parameter 'stop_settle' must be a number in \[0, 5\] s, got 6"):
        resolve({"spec": shipped, "stop_settle": 6.0}, environ={})
    # -p stop:= names a rule, as simulate --stop does; the stop_ parameters given still override it
    assert resolve({"spec": str(path), "stop": "published"}, environ={}).law.controller.stop == IMMEDIATE
    assert resolve({"spec": str(path), "stop": "default"}, environ={}).law.controller.stop == StopRule()
    assert resolve({"spec": str(path), "stop": "file"}, environ={}).law.controller.stop == StopRule(margin=0.001, latency=0.02)
    margin = resolve({"spec": str(path), "stop": "default", "stop_margin": 0.002}, environ={}).law.controller.stop
    assert margin == StopRule(margin=0.002)


def test_a_v_file_without_gains_is_refused_unless_a_preset_is_named(tmp_path):
    """A V file as optimize-V writes it runs with a preset's sampling gains only when the preset is
    named (``-p preset:=``; the node says whether it was, ``preset_named``): otherwise one line
    naming spec and how to get gains (docs/deploy.md, "Parameters")."""
    path = _v_file(tmp_path)
    for values, named in (({"spec": path}, None), ({"spec": path, "preset": "P1"}, False)):
        with pytest.raises(ParameterError) as info:
            resolve(values, environ={}, preset_named=named)
        message = str(info.value)
        assert message.startswith(f"parameter 'spec': {path} has no controller section (gains"), message
        assert "lyapopt tune" in message and "-p preset:=P1" in message and "\n" not in message
    gains = resolve({"spec": path, "preset": "P2"}, environ={}).law.params.gains
    assert gains.gamma == get_preset("P2").gamma
    assert resolve({"spec": path, "preset": "P1"}, environ={}, preset_named=True).source == path


def test_a_v_file_without_a_stop_rule_runs_the_rule_it_was_written_under():
    """examples/tuned_quadratic.json was tuned before the stop rule existed: the node, the
    simulator's settings and compare's configuration all run it with the published immediate rule
    (ControllerSpec.from_json fills it in); the files that have a rule keep theirs."""
    from controllers.field.comparison import configured
    from controllers.settings import controller_settings
    from lyapopt.stoprule import IMMEDIATE, stop_rule_from_json, stop_rule_json

    for name in ("tuned_quadratic", "tuned", "tuned_clamp"):
        path = str(ROOT / "examples" / f"{name}.json")
        raw = json.loads(Path(path).read_text())["controller"]
        c = file_spec(vfile.load(path))
        want = IMMEDIATE if "stop" not in raw else stop_rule_from_json(raw["stop"], 1.0, 1.0, "stop")
        assert (name == "tuned_quadratic") == ("stop" not in raw)
        assert resolve({"spec": path}, environ={}).law.controller.stop == want, name
        assert c.stop == want and controller_settings(c, IDEAL, 10.0).stop == want, name
        assert controller_settings(raw, IDEAL, 10.0).stop == want, name  # the section as written
        written = stop_rule_json(want)
        assert configured("P1", path).spec.to_json()["stop"] == written, name


def test_every_parameter_is_documented():
    names = [p.name for p in PARAMETERS]
    assert len(names) == len(set(names))
    assert all(
        p.description and p.allowed and p.kind in ("string", "double", "bool", "double_array")
        for p in PARAMETERS
    )
    # doubles for every number (docs/robot.md: -p rate_hz:=500.0)
    assert {p.name for p in PARAMETERS if p.kind == "double"} >= {
        "rate_hz",
        "pose_timeout",
        "k1",
        "k2",
        "gamma",
        "omega",
    }


@pytest.mark.parametrize(
    "distro, stamped", [("humble", False), ("foxy", False), ("jazzy", True), ("rolling", True), (None, True)]
)
def test_stamped_default_follows_ros_distro(distro, stamped):
    assert default_stamped(distro) is stamped
    env = {} if distro is None else {"ROS_DISTRO": distro}
    assert resolve({}, environ=env).stamped is stamped


def test_trial_log_round_trip(tmp_path):
    config = resolve({"preset": "P2"}, environ={}).to_json()
    csv_path, json_path = trial.new_paths(str(tmp_path / "logs"))
    log = trial.TrialLog(csv_path, config)
    rows = [
        (0.0, "pose", "run", (0.1, -0.2, 0.3), (1e-3, 2e-3, 3e-3), (0.5, 3.0), (0.22, 2.84)),
        (0.002, "timer", "reached", (0.0, 0.0, 0.0), (0.0,) * 3, (0.0, 0.0), (0.0, 0.0)),
    ]
    for t, source, status, x, a, u_raw, u in rows:
        log.row(t, 100.0 + t, source, status, x, a, u_raw, u, 0.123456789012345678, 0.25)
    log.close()
    back = trial.read_trial(csv_path)
    assert back.config == config
    assert back.columns["u1_raw"].tolist() == [0.5, 0.0] and back.columns["status"].tolist() == [
        "run",
        "reached",
    ]
    assert back.columns["V"][0] == 0.123456789012345678  # repr round-trips float64 exactly
    assert trial.new_paths(str(tmp_path / "logs"))[0] != csv_path  # never overwrites
    with pytest.raises(ValueError, match="not a lyapopt-tb3 trial log"):
        (tmp_path / "other.csv").write_text("t,x\n0,1\n")
        trial.read_trial(str(tmp_path / "other.csv"))


def test_the_launch_file_passes_only_parameters_the_node_declares():
    """Every launch argument is a declared parameter of lyapopt-tb3 (or ROS's use_sim_time), with a
    default of the parameter's own default: a misspelt argument would be refused at start-up."""
    import ast
    import pathlib

    from lyapopt_tb3.params import PARAMETERS

    path = pathlib.Path(__file__).parent.parent / "deploy" / "launch" / "lyapopt_tb3.launch.py"
    tree = ast.parse(path.read_text())
    table = next(n.value for n in tree.body if isinstance(n, ast.Assign) and n.targets[0].id == "ARGUMENTS")
    arguments = {k.value: v.elts[0].value for k, v in zip(table.keys, table.values)}
    declared = {p.name: p for p in PARAMETERS}
    assert set(arguments) - set(declared) == {"use_sim_time"}
    for name in ("drive_at_start", "goal_topic", "state_topic", "spec", "preset"):
        default = declared[name].default
        text = ("true" if default else "false") if isinstance(default, bool) else str(default)
        assert arguments[name] == text, (name, arguments[name], default)


def test_the_simulated_robot_is_the_burger_unless_told_otherwise():
    """lyapopt-tb3-sim's default robot is burger (the Burger as ROS 2 drives it); box, or empty, is
    the bare box with the driver's truncation."""
    sim = pytest.importorskip("lyapopt_tb3.sim")
    from controllers.profiles import BURGER, IDEAL

    values = {p.name: p.default for p in sim.PARAMETERS}
    assert sim.sim_profile(values) == BURGER
    for box in ("box", ""):
        assert sim.sim_profile(values | {"robot": box}) == IDEAL.replace(name="box", truncate=0.01)

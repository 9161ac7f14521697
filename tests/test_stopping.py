"""Where the robot really stops (docs/math.md section 2, "Stopping"): the true resting pose after
the commands in flight and the wheels' run-down, the metrics of the truth, and the stop rule that
keeps the resting pose inside the tolerance."""

import json
import math
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import IDEAL, AstolfiGains, Settings, simulate
from controllers.laws import reached
from controllers.profiles import BURGER, BURGER_CLAMP
from controllers.robot import drive, unicycle_step
from controllers.simulator import controller_settings
from controllers.spec import ControllerSpec
from controllers.stopping import (
    approach_scale,
    braking_command,
    braking_distance,
    resting_pose,
    stop_due,
    wheel_speed,
)
from lyapopt import vfile
from lyapopt.errors import InputError
from lyapopt.stoprule import IMMEDIATE, StopRule, check_stop_rule, stop_rule_from_json, stop_rule_json

ROOT = Path(__file__).resolve().parents[1]
D = BURGER.separation
H = 0.002


# --- the plant: what the robot does after a stop (closed forms) ----------------------------------


@pytest.mark.parametrize("v, a", [(0.2, 1.0), (0.21, 0.5), (0.1, 2.0)])
def test_a_wheel_running_down_from_v_at_a_covers_v_squared_over_2a(v, a):
    """Both wheels at v, command zero: the plant's wheels slow by a h a period, and the distance is
    h * sum_j (v - j a h) = v^2 / (2 a) - v h / 2 (the zero-order hold of the discrete ramp)."""
    robot = IDEAL.replace(wheel_acceleration=a)
    wheels, x = jnp.array([v, v]), jnp.zeros(3)
    for _ in range(int(math.ceil(v / (a * H))) + 5):
        u, wheels = drive(jnp.zeros(2), wheels, robot, H)
        x = unicycle_step(x, u, H)
    n = math.floor(v / (a * H) + 1e-9)
    exact = H * sum(v - j * a * H for j in range(1, n + 1))
    assert float(x[0]) == pytest.approx(exact, abs=1e-12)
    assert float(x[0]) == pytest.approx(v**2 / (2 * a), abs=v * H)
    assert float(x[1]) == 0.0 and float(x[2]) == 0.0 and np.all(np.asarray(wheels) == 0.0)


def _straight(rule: StopRule, robot, horizon=6.0):
    """From (-0.3, 0, 0) the Astolfi law with a huge k_rho drives straight at the box's 0.22 m/s
    (heading and bearing 0: u_2 = 0 exactly) and the stop rule ends it; one run, every update logged."""
    settings = Settings(
        controller="astolfi", dt_ctrl=H, horizon=horizon, robot=robot, stop=rule, block=1, log=True
    )
    m, tr = simulate(settings, np.array([[-0.3, 0.0, 0.0]]), gains=AstolfiGains(1000.0, 2000.0, -1.0))
    return {k: float(np.asarray(v)[0]) for k, v in m._asdict().items()}, tr


@pytest.mark.parametrize("a", [None, 1.0, 0.5])
@pytest.mark.parametrize("latency", [0.0, 0.01, 0.03])
def test_the_final_pose_is_where_the_robot_rests_after_the_commands_in_flight_and_the_run_down(a, latency):
    """The published rule stops at the first update with x1 >= -5 mm (x1 in [-5 mm, -5 mm + v h));
    the robot runs on at v for the n commands in flight and then covers the wheels' run-down: final
    x1 = x1_stop + n h v + (v^2 / (2 a) - v h / 2). Where that is beyond the tolerance t_conv is inf
    while t_stop is the decision; t_rest is when the last motion ends."""
    v = IDEAL.max_linear
    robot = IDEAL.replace(wheel_acceleration=a, command_latency=latency)
    m, _ = _straight(IMMEDIATE, robot)
    n = round(latency / H)
    rundown = 0.0 if a is None else v**2 / (2 * a) - v * H / 2
    expected = -0.005 + n * H * v + rundown
    assert expected - 1e-12 <= m["final_error"] * np.sign(expected) <= expected + v * H + 1e-12
    assert math.isfinite(m["t_stop"])
    if a is not None:  # 2 cm and more of run-down: outside
        assert m["final_error"] > 0.005 and m["t_conv"] == math.inf
    else:  # instant wheels: 0 to 6.6 mm on, from -5 mm: inside, since the stop
        assert m["final_error"] <= 0.005 and m["t_conv"] == pytest.approx(m["t_stop"], abs=1e-12)
    assert m["t_rest"] == pytest.approx(m["t_stop"] + n * H + (0 if a is None else v / a), abs=2 * H)


@pytest.mark.parametrize("a", [None, 1.0])
def test_the_stop_rule_brakes_the_straight_run_inside_the_tolerance(a):
    """The default rule on the same run: the approach limit slows the robot near the goal, it
    stops at a fresh pose with the predicted rest inside the shrunk tolerance and brakes down the
    ramp; with instant wheels or wheels at 1 m/s^2 and 10 ms of latency it ends within 5 mm, and
    t_conv (inside for good) is finite, after the decision."""
    robot = IDEAL.replace(wheel_acceleration=a, command_latency=0.01)
    m, _ = _straight(StopRule(), robot)
    assert m["final_error"] <= 0.005 and math.isfinite(m["t_conv"])
    assert m["t_stop"] <= m["t_rest"] and m["t_conv"] <= m["t_rest"] + H


def test_t_conv_is_the_time_the_true_pose_is_inside_for_good():
    """Against a brute-force reading of the trajectory logged at every update (block 1): the last
    update outside, plus one, for the shipped law from four starts (paths that pass through the
    tolerance before they stay); and for the straight run (the same run whatever the block) the
    blocks of 5 updates reduce to the same time, t_rest likewise."""
    c = _tuned()
    robot = IDEAL.replace(wheel_acceleration=1.0, command_latency=0.01)
    kw = _tuned_kw(c, 4)
    m1, tr = simulate(controller_settings(c["controller"], robot, 30.0, block=1, log=True), _STARTS[:4], **kw)
    t, x = np.asarray(tr.t), np.asarray(tr.x)
    for i in range(4):
        inside = np.asarray(reached(x[i].T, 0.005, 0.05))
        assert inside[-1]
        outside = np.flatnonzero(~inside)
        assert float(m1.t_conv[i]) == pytest.approx(t[i, outside[-1] + 1], abs=1e-12)
    settings = dict(controller="astolfi", dt_ctrl=H, horizon=6.0, robot=robot)
    runs = [
        simulate(Settings(**settings, block=b), np.array([[-0.3, 0.0, 0.0]]), gains=AstolfiGains(1000.0, 2000.0, -1.0))[0]
        for b in (1, 5)
    ]
    for k in ("t_conv", "t_stop", "t_rest", "final_error"):
        assert float(getattr(runs[1], k)[0]) == pytest.approx(float(getattr(runs[0], k)[0]), abs=1e-12), k
    assert math.isfinite(float(runs[0].t_conv[0]))


# --- the rule's parts ------------------------------------------------------------------------------


speed = st.floats(-0.25, 0.25)
turn = st.floats(-2.8, 2.8)


@settings(max_examples=40, deadline=None)
@given(speed, turn, st.floats(1.0, 3.0))
def test_the_braking_ramp_slows_the_faster_wheel_by_a_h_and_rests_where_predicted(v, w, a):
    """Each step (h = 10 ms here) the faster wheel is a h slower and the command keeps its
    direction, both wheels reach zero together, and the ramp under zero-order hold rests where
    ``resting_pose`` says, to the ramp's discretisation (the faster wheel's speed times h, in
    wheel travel: twice that over d in heading)."""
    H = 0.01
    rule = StopRule(deceleration=a)
    u, x = jnp.array([v, w]), jnp.zeros(3)
    predicted = np.asarray(resting_pose(x, u, rule, D))
    w0 = float(wheel_speed(u, D))
    steps = 0
    while float(wheel_speed(u, D)) > 0:
        nxt = braking_command(u, rule, D, H)
        before, after = float(wheel_speed(u, D)), float(wheel_speed(nxt, D))
        assert after == pytest.approx(max(before - a * H, 0.0), abs=1e-12) or after == 0.0
        assert abs(float(nxt[0] * u[1] - nxt[1] * u[0])) <= 1e-12
        x = unicycle_step(x, nxt, H)
        u, steps = nxt, steps + 1
    assert steps <= math.ceil(w0 / (a * H)) + 1
    travel = w0 * H + 1e-12
    np.testing.assert_allclose(np.asarray(x)[:2], predicted[:2], rtol=0, atol=travel)
    assert abs(float(x[2]) - predicted[2]) <= 2 * travel / D


@settings(max_examples=25, deadline=None)
@given(speed, turn, st.floats(0.02, 0.2))
def test_wheels_that_lag_the_ramp_rest_tau_v_further_as_predicted(v, w, tau):
    """A robot whose wheels lag their command with the time constant tau (at the command's speed
    to begin with), driven by the braking ramp from u at a: it rests at the ramp's pose plus the
    arc tau (v, omega), as ``resting_pose(..., lag=tau)`` says, to the ramp's discretisation and
    the lag's tail (exp(-T / tau) of it, T the simulated run-on)."""
    rule, h = StopRule(deceleration=1.0), 0.002
    robot = IDEAL.replace(wheel_time_constant=tau)
    u = jnp.array([v, w])
    predicted = np.asarray(resting_pose(jnp.zeros(3), u, rule, D, lag=tau))
    wheels, x, cmd = jnp.stack([v + 0.5 * D * w, v - 0.5 * D * w]), jnp.zeros(3), u

    @jax.jit  # one dispatch per step instead of one per operation (the loop runs up to 2150 steps)
    def step(cmd, wheels, x):
        cmd = braking_command(cmd, rule, D, h)
        motion, wheels = drive(cmd, wheels, robot, h)
        return cmd, wheels, unicycle_step(x, motion, h)

    for _ in range(int(math.ceil(float(wheel_speed(u, D)) / (rule.deceleration * h))) + int(20 * tau / h)):
        cmd, wheels, x = step(cmd, wheels, x)
    travel = float(wheel_speed(u, D)) * (h + tau * math.exp(-20)) + 1e-12
    np.testing.assert_allclose(np.asarray(x)[:2], predicted[:2], rtol=0, atol=2 * travel)
    assert abs(float(x[2]) - predicted[2]) <= 4 * travel / D


def test_a_controller_that_knows_its_wheels_lag_stops_inside():
    """A shipped controller tuned on instant wheels (examples/tuned_quadratic.json) on wheels that
    lag by 0.1 s: told the instant burger profile it stops out (the wheels run on by 0.1 s of
    speed); predicting through the lag (the profile's wheel_time_constant: believed wheels, run-on,
    the ramp from its own last command) every run ends inside (the previous default on the ring,
    benchmarks/wheel_dynamics.py: 0/32 -> 32/32)."""
    vf = vfile.load(str(ROOT / "examples" / "tuned_quadratic.json"))
    c = {**vf.raw["controller"], "stop": {}}  # the default rule (the file itself has none: it runs the published immediate one)
    starts = np.array([[0.5, 0.3, 0.0], [-0.4, 0.2, 1.0], [0.1, -0.6, -2.0]])
    kw = dict(V=vf.family.V, v_params={k: np.repeat(np.asarray(a)[None], 3, axis=0) for k, a in vf.params.items()},
              gains=ControllerSpec.from_json(c).gains)  # fmt: skip
    former = BURGER_CLAMP.replace(name="burger-instant", wheel_acceleration=None)  # the file's robot
    plant = former.replace(name="burger+lag", wheel_time_constant=0.1)
    instant, _ = simulate(controller_settings(c, plant, 20.0, controller_profile=former), starts, **kw)
    knows, _ = simulate(controller_settings(c, plant, 20.0, controller_profile=plant), starts, **kw)
    assert np.all(np.isfinite(np.asarray(instant.t_stop)))  # it stopped ...
    assert not np.all(np.isfinite(np.asarray(instant.t_conv)))  # ... but not inside, every time
    assert np.all(np.isfinite(np.asarray(knows.t_conv)))
    assert np.all(np.asarray(knows.final_error) <= c["tol_position"])


@given(st.floats(0.0, 0.3), st.floats(-math.pi, math.pi), st.floats(0.1, 5.0))
def test_braking_distance_of_a_straight_run_is_v_abs_v_over_2a(v, heading, a):
    rule = StopRule(deceleration=a)
    rest = np.asarray(resting_pose(jnp.array([0.0, 0.0, heading]), jnp.array([v, 0.0]), rule, D))
    d = v * abs(v) / (2 * a)
    np.testing.assert_allclose(rest, [d * math.cos(heading), d * math.sin(heading), heading], atol=1e-12)
    assert float(braking_distance(jnp.array([v, 0.0]), rule, D)[0]) == pytest.approx(d, abs=1e-15)


@given(st.floats(0.0, 0.05), st.floats(-0.5, 0.5), speed, turn)
def test_the_approach_limit_keeps_the_faster_wheel_within_its_stopping_speed(r, heading, v, w):
    rule = StopRule()
    x, u = jnp.array([r, 0.0, heading]), jnp.array([v, w])
    s = float(approach_scale(u, x, rule, D))
    travel = r + 0.5 * D * abs(heading)
    limit = math.sqrt(2 * rule.deceleration * travel) + rule.floor
    assert s >= 1.0
    assert float(wheel_speed(u, D)) / s <= limit * (1 + 1e-12)
    if float(wheel_speed(u, D)) <= limit:
        assert s == 1.0


def test_the_stop_waits_for_a_fresh_pose_and_a_resting_pose_inside():
    rule = StopRule()
    x, still, fast = jnp.array([0.001, 0.0, 0.0]), jnp.zeros(2), jnp.array([0.2, 0.0])
    assert bool(stop_due(x, still, jnp.array(True), rule, 0.005, 0.05, D))
    assert not bool(stop_due(x, still, jnp.array(False), rule, 0.005, 0.05, D))
    assert not bool(stop_due(x, fast, jnp.array(True), rule, 0.005, 0.05, D)), "20 mm of braking"
    # the published rule: inside is enough, moving or not, fresh or not
    assert bool(stop_due(x, fast, jnp.array(False), IMMEDIATE, 0.005, 0.05, D))


# --- the rule's parameters at the edges -----------------------------------------------------------


@pytest.mark.parametrize(
    "rule, message",
    [
        (StopRule(margin=0.005), "stop.margin must be below the tolerance it shrinks (0.005 m)"),
        (StopRule(heading_margin=0.06), "stop.heading_margin must be a number in [0, 0.05] rad"),
        (StopRule(deceleration=0.0), "stop.deceleration must be a number in (0, 1000] m/s^2"),
        (StopRule(latency=-0.01), "stop.latency must be a number in [0, 1] s"),
        (StopRule(deceleration=None), "without a deceleration (stop at once) margin"),
    ],
)
def test_bad_stop_rules_name_the_field_and_the_range(rule, message):
    with pytest.raises(InputError, match=re.escape(message)):
        check_stop_rule(rule, 0.005, 0.05)
    with pytest.raises(InputError, match="stop"):
        Settings(stop=rule)


def test_the_v_file_carries_the_rule_and_immediate_means_the_published_rule():
    assert stop_rule_from_json("immediate", 0.005, 0.05, "stop") == IMMEDIATE
    assert stop_rule_json(IMMEDIATE) == "immediate"
    rule = stop_rule_from_json({"margin": 0.001}, 0.005, 0.05, "stop")
    assert rule == StopRule(margin=0.001)
    assert stop_rule_from_json(stop_rule_json(rule), 0.005, 0.05, "stop") == rule
    with pytest.raises(vfile.VFileError, match="field 'controller.stop' has unknown keys \\['brake'\\]"):
        ControllerSpec.from_json({**_tuned()["controller"], "stop": {"brake": 1.0}})
    with pytest.raises(vfile.VFileError, match=re.escape("field 'controller.stop.margin' must be a number in [0, 0.005] m")):
        ControllerSpec.from_json({**_tuned()["controller"], "stop": {"margin": 0.01}})


# --- the shipped law under the field's latency, noise and slow wheels -----------------------------

_STARTS = np.array([[0.5, 0.5, math.pi / 2], [-0.6, 0.2, 0.0], [0.1, -0.7, math.pi], [-0.4, -0.4, -math.pi / 2]])


def _tuned() -> dict:
    return json.loads((ROOT / "examples" / "tuned.json").read_text())


def _tuned_kw(doc: dict, n: int) -> dict:
    from lyapopt.candidates import get_family

    family = get_family(doc["family"])
    params = family.validate(doc["params"])
    return dict(
        V=family.V,
        v_params={k: np.repeat(np.asarray(v)[None], n, axis=0) for k, v in params.items()},
        gains=ControllerSpec.from_json(doc["controller"]).gains,
    )


@pytest.mark.parametrize("a", [None, 1.0])
def test_an_estimate_biased_by_an_unknown_latency_still_ends_inside(a):
    """examples/tuned.json predicts with burger (no latency, wheels at 1 m/s^2); the robot has 10 ms
    of command latency, 1 mm pose noise at 20 Hz and wheels at 1 m/s^2 or, here, instant ones: the
    estimate the stop decides from is biased. Under its stop rule every run ends within the
    tolerance; the published rule, on the same runs, leaves some outside (the rule is what keeps
    the promise)."""
    doc = _tuned()
    c = doc["controller"]
    own = ControllerSpec.from_json(c).profile
    assert own.command_latency == 0.0 and own.wheel_acceleration == 1.0
    robot = BURGER.replace(command_latency=0.01, pose_noise=0.001, pose_rate_hz=20.0, wheel_acceleration=a)
    n = len(_STARTS)
    errors = {}
    for name, rule in (("rule", None), ("immediate", IMMEDIATE)):
        over = {} if rule is None else {"stop": rule}
        outside = 0
        for seed in range(2):
            m, _ = simulate(controller_settings(c, robot, 40.0, **over), _STARTS, **_tuned_kw(doc, n), seed=seed)
            assert np.all(np.isfinite(np.asarray(m.t_stop)))
            inside = (np.asarray(m.final_error) <= 0.005) & (np.asarray(m.final_heading) <= 0.05)
            outside += int((~inside).sum())
            if rule is None:
                assert np.all(np.isfinite(np.asarray(m.t_conv)))
        errors[name] = outside
    assert errors["rule"] == 0
    if a is not None:
        assert errors["immediate"] > 0

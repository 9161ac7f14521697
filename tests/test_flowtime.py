"""The flow time T[V] (lyapopt.flowtime, docs/flow-time.md) against closed forms and its laws."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.profiles import profile_limits
from controllers.spec import ControllerSpec, file_spec
from lyapopt.errors import InputError
from lyapopt.flowtime import (
    TRAIN_PHASES,
    TRAIN_STEPS,
    Limits,
    Tolerance,
    flow_setting,
    flow_time,
    heading_swing,
    period_time_scale,
    tolerance_points,
)
from lyapopt.oscillation import GradientGains, limit_excess

TOL = Tolerance(0.005, 0.05)
UNBOUNDED = Limits(1e12, 1e12, None, 0.16)
BURGER = Limits(0.22, 2.84, 0.2097, 0.16)
TUNED = GradientGains(2.97, 0.252, 15.87, 3.25)
STARTS = jnp.array([[0.707, 0.0, 0.0], [0.5, -0.5, 0.4], [-0.3, 0.6, -0.8]])


def diag_V(c, x):
    return x @ (c * x)


_times = jax.jit(
    lambda c, x0, gamma, k1, k2, omega: flow_time(
        diag_V, c, x0, GradientGains(gamma, k1, k2, omega), UNBOUNDED, TOL
    ).time,
)
_burger_times = jax.jit(
    lambda c, x0, gamma: flow_time(diag_V, c, x0, GradientGains(gamma, TUNED.k1, TUNED.k2, TUNED.omega), BURGER, TOL).time
)


def plain_flow_time(c: np.ndarray, x0: np.ndarray, gamma: float) -> float:
    """The root of sum_i c_i x0_i^2 exp(-4 gamma c_i t) = c_tol (bisection): x' = -gamma grad V
    for V = x^T diag(c) x, to the largest level inside the tolerance set."""
    c_tol = min(float(p @ (c * p)) for p in tolerance_points(TOL))
    lo, hi = 0.0, 1e4
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.sum(c * x0**2 * np.exp(-4 * gamma * c * mid)) > c_tol:
            lo = mid
        else:
            hi = mid
    return lo


@pytest.mark.parametrize("c", [(1.0, 1.0, 1.0), (1.0, 2.0, 0.5), (4.0, 0.25, 1.0)])
def test_unbounded_limits_give_the_plain_flow_time(c):
    c = np.array(c)
    got = np.asarray(_times(jnp.asarray(c), STARTS, 0.5, 0.5, 8.0, 2 * math.pi))
    want = [plain_flow_time(c, np.asarray(x), 0.5) for x in STARTS]
    np.testing.assert_allclose(got, want, rtol=3e-5)  # RK4 in log V, 64 steps: 1e-5 at eigenvalue ratio 16


def test_a_start_inside_the_tolerance_takes_no_time():
    """V(x0) = 2e-6 is below c_tol = 2.5e-5 (V at |p| = tol_p, heading 0); a start at heading
    0.01 rad is not (V = 1.01e-4): the tolerance set's largest sublevel set is what counts."""
    inside = _times(jnp.ones(3), jnp.array([[0.001, 0.0, 0.001]]), 0.5, 0.5, 8.0, 2 * math.pi)
    assert float(inside[0]) == 0.0
    outside = _times(jnp.ones(3), jnp.array([[0.001, 0.0, 0.01]]), 0.5, 0.5, 8.0, 2 * math.pi)
    assert float(outside[0]) == pytest.approx(plain_flow_time(np.ones(3), np.array([0.001, 0.0, 0.01]), 0.5), rel=1e-6)


@settings(max_examples=15, deadline=None)
@given(
    c=st.lists(st.floats(0.25, 4.0), min_size=3, max_size=3),
    scale=st.floats(0.1, 10.0),
    gamma=st.floats(0.05, 5.0),
)
def test_scaling_V_is_scaling_gamma(c, scale, gamma):
    """Both enter only as gamma V: T[s V, gamma] = T[V, s gamma], with and without limits."""
    c = jnp.asarray(c)
    np.testing.assert_allclose(_burger_times(scale * c, STARTS, gamma), _burger_times(c, STARTS, scale * gamma), rtol=1e-9)


def test_once_the_limits_bind_the_drive_no_longer_speeds_up_and_the_bracket_as_gamma_to_the_half():
    """With the limits binding, the drive part a (proportional to gamma) is scaled back to them, the
    oscillation (proportional to sqrt(gamma)) only partly: from (0.707, 0, 0) a diagonal V needs no
    bracket motion and T no longer depends on gamma; elsewhere T still falls with gamma, but
    by less than gamma^(-1/2)."""
    c = jnp.array([1.0, 2.0, 0.5])
    t30, t300 = (np.asarray(_burger_times(c, STARTS, g)) for g in (30.0, 300.0))
    assert t30[0] == pytest.approx(t300[0], rel=1e-9)
    assert np.all(t30[1:] / t300[1:] > 1.05) and np.all(t30[1:] / t300[1:] < math.sqrt(10))
    slow = np.asarray(_burger_times(c, STARTS, 0.03))  # the limits bind less: the flow's own time shows
    assert np.all(slow > 1.5 * t30)


def test_the_limits_slow_the_flow_down():
    c = jnp.array([1.0, 2.0, 0.5])
    free = np.asarray(_times(c, STARTS, TUNED.gamma, TUNED.k1, TUNED.k2, TUNED.omega))
    assert np.all(np.asarray(_burger_times(c, STARTS, TUNED.gamma)) > 3 * free)


def test_period_time_scale_of_a_constant_command_is_its_limit_excess():
    """a_12 = 0: no oscillation, the command is (a_1, a_2) throughout the period."""
    for a in ([0.1, 1.0, 0.0], [0.5, 0.0, 0.0], [0.3, 5.0, 0.0], [-0.2, -0.8, 0.0]):
        a = jnp.asarray(a)
        want = limit_excess(a[:2], *BURGER)
        assert float(period_time_scale(a, TUNED, BURGER)) == pytest.approx(float(want), rel=1e-12)


def test_period_time_scale_of_a_pure_oscillation_against_a_fine_quadrature():
    """a = (0, 0, a_12) on the box alone: s(th) = max(1, k1 A |cos th| / v, k2 A |sin th| / w)."""
    box = Limits(0.22, 2.84, None, 0.16)
    a12 = 0.3
    amp = math.sqrt(TUNED.omega * a12)
    th = (np.arange(200000) + 0.5) * 2 * np.pi / 200000
    s = np.maximum(1, np.maximum(TUNED.k1 * amp * np.abs(np.cos(th)) / 0.22, TUNED.k2 * amp * np.abs(np.sin(th)) / 2.84))
    got = float(period_time_scale(jnp.array([0.0, 0.0, a12]), TUNED, box, phases=256))
    assert got == pytest.approx(float(s.mean()), rel=1e-4)


def test_heading_swing_closed_form():
    """2 k2 sqrt(omega |a_12|) / omega = 2 k2 sqrt(|a_12| / omega) for the published amplitude."""
    for a12 in (1e-3, 0.2, 6.0):
        got = float(heading_swing(jnp.array([0.1, 0.2, -a12]), TUNED))
        assert got == pytest.approx(2 * TUNED.k2 * math.sqrt(a12 / TUNED.omega), rel=1e-12)


def test_the_search_pass_agrees_with_the_full_pass():
    V = lambda c, x: x @ (c * x)  # noqa: E731
    c = jnp.array([1.0, 2.0, 0.5])
    full = flow_time(V, c, STARTS, TUNED, BURGER, TOL).time
    cheap = flow_time(V, c, STARTS, TUNED, BURGER, TOL, TRAIN_STEPS, TRAIN_PHASES).time
    np.testing.assert_allclose(cheap, full, rtol=3e-3)


def test_the_gradient_is_finite_and_matches_a_difference():
    f = jax.jit(lambda c: jnp.mean(flow_time(diag_V, c, STARTS, TUNED, BURGER, TOL, TRAIN_STEPS, TRAIN_PHASES).time))
    c = jnp.array([1.0, 2.0, 0.5])
    g = np.asarray(jax.grad(f)(c))
    assert np.isfinite(g).all()
    h = 1e-5
    for i in range(3):
        e = jnp.zeros(3).at[i].set(h)
        assert g[i] == pytest.approx((float(f(c + e)) - float(f(c - e))) / (2 * h), rel=1e-3, abs=1e-6)


def test_flow_setting_from_the_tuned_file():
    with open("examples/tuned.json") as fh:
        controller = json.load(fh)["controller"]
    spec = ControllerSpec.from_json(controller)
    s = spec.flow_setting(np.zeros((2, 3)) + 0.5)
    # the same as the explicit setting of its gains, tolerances and the limits of its profile
    explicit = flow_setting(spec.gains, (spec.tol_position, spec.tol_heading), np.zeros((2, 3)) + 0.5, profile_limits(spec.profile))
    assert (explicit.gains, explicit.limits, explicit.tol) == (s.gains, s.limits, s.tol)
    np.testing.assert_array_equal(explicit.starts, s.starts)
    assert s.gains.gamma == controller["gamma"] and s.gains.k2 == controller["k2"]
    assert s.limits == Limits(0.22, 2.84, controller["robot"]["servo_limit"], 0.16)
    assert s.tol == Tolerance(controller["tol_position"], controller["tol_heading"])
    assert s.gains.softening == controller["softening"]
    # a section without a profile saturates with burger's wheels and the section's box, as the controller does
    from controllers.profiles import BURGER as BURGER_PROFILE

    bare = {k: v for k, v in controller.items() if k != "robot"} | {"max_linear": 0.2, "max_angular": 2.0}
    want = Limits(0.2, 2.0, BURGER_PROFILE.wheel_speed_limit, BURGER_PROFILE.separation)
    assert profile_limits(ControllerSpec.from_json(bare).profile) == want
    assert ControllerSpec.from_json(bare).flow_setting(np.zeros((2, 3)) + 0.5).limits == want


@pytest.mark.parametrize(
    "change, starts, limits, field",
    [
        ({"law": "astolfi"}, np.ones((2, 3)), BURGER, "law"),
        ({}, np.ones((2, 2)), BURGER, "start set"),
        ({}, np.ones((2, 3)), Limits(-1.0, 2.84, None, 0.16), "max_linear"),
        ({}, np.ones((2, 3)), Limits(0.22, 2.84, 0.0, 0.16), "wheel_limit"),
    ],
)
def test_flow_setting_refuses_bad_input_by_name(change, starts, limits, field):
    """Another law is refused where the section is read (the flow time needs the gradient law's
    gains); a bad start set or limits by flow_setting."""
    with open("examples/tuned.json") as fh:
        controller = json.load(fh)["controller"] | change
    with pytest.raises(InputError, match=field):
        spec = ControllerSpec.from_json(controller)
        flow_setting(spec.gains, (spec.tol_position, spec.tol_heading), starts, limits)


def test_optimize_V_minimises_the_flow_time_and_writes_the_gains_it_was_measured_under(tmp_path, capsys):
    """optimize-V --objective flow-time: the V file holds the gains file's controller section, the
    flow time of its (normalised) V as recomputed here, and a history of T_flow."""
    from lyapopt.vfile import load
    from lyapopt_cli import main

    out = tmp_path / "V.json"
    argv = ["optimize-V", "--family", "diag", "--objective", "flow-time", "--gains", "examples/tuned.json"]
    code = main(argv + ["--starts", "ring:4", "--steps", "30", "--restarts", "2", "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0 and "flow time under examples/tuned.json's gains over ring:4 (4 starts)" in printed
    with open("examples/tuned.json") as fh:
        tuned = json.load(fh)["controller"]
    doc = json.loads(out.read_text())
    assert doc["controller"] == tuned
    search = doc["search"]
    assert search["objective"] == "T_flow" and search["flow_time"]["starts"] == 4
    assert search["flow_time"]["mean"] < search["initial_T_flow"]
    vf = load(str(out))
    from controllers.starts import get_starts

    again = file_spec(vf).flow_setting(get_starts("ring:4")).summary(vf.family.V, {k: jnp.asarray(v) for k, v in vf.params.items()})
    assert again["mean"] == pytest.approx(search["flow_time"]["mean"], rel=1e-12)
    assert max(vf.params[k] for k in ("c1", "c2", "c3")) == pytest.approx(1.0)  # normalised: max V / |x|^2 = 1
    assert (tmp_path / "V.history.csv").read_text().startswith("step,start,loss,T_flow,kappa")


# ---------------------------------------------------------------- the records behind docs/flow-time.md

def _load_study():
    import importlib.util
    import os
    import sys

    here = os.path.join(os.path.dirname(__file__), os.pardir, "benchmarks")
    sys.path.insert(0, here)
    try:
        spec = importlib.util.spec_from_file_location("flow_time_study", os.path.join(here, "flow_time_study.py"))
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(here)
    return module


RECORDS = ("flow_time_study.json", "flow_time_study_seed1.json", "flow_time_vs_tuned.json")


def _record(name):
    from records import read_record

    return read_record(f"benchmarks/records/{name}")


def test_doc_numbers_come_from_the_records():
    """docs/flow-time.md carries the tables the script renders from both committed records (each
    figure of its prose by name: tests/test_figures_flow_time.py)."""
    study = _load_study()
    text = open("docs/flow-time.md").read()
    results = text[text.index("## Results") :]
    for name in RECORDS[:2]:
        doc = _record(name)
        assert study.render(doc) in text, name
        assert f"{doc['seconds']:.1f} s" in results
        assert doc["j_weight"] == study.J_WEIGHT == 4.0


def test_the_confirmation_set_is_new_candidates():
    a, b = _record(RECORDS[0]), _record(RECORDS[1])
    assert (a["seed"], b["seed"]) == (0, 1) and a["candidates"] == b["candidates"] == 115
    same = [x == y for x, y in zip(a["per_candidate"]["J"], b["per_candidate"]["J"])]
    assert all(same[:10]) and not any(same[10:])  # the published ten, then new draws

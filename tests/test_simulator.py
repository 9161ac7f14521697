"""The closed-loop simulator: exact integration, sampling hold, saturation, stopping, baselines,
batching, and errors."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from controllers import (
    IDEAL,
    AicardiGains,
    AstolfiGains,
    GradientGains,
    Settings,
    get_preset,
    simulate,
)
from controllers.laws import bracket_coefficients, check_gradient_gains, oscillating_input
from controllers.presets import simulate_preset
from controllers.profiles import BURGER, BURGER_CLAMP, BURGER_INSTANT
from controllers.robot import published, truncate_command, unicycle_step
from controllers.simulator import Metrics
from lyapopt.candidates import VALPHA
from lyapopt.stoprule import IMMEDIATE, StopRule
from lyapopt_cli import main

P1 = get_preset("P1")


def rk4(x, u, h, n=2000):
    f = lambda x: np.array([u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]])
    dt = h / n
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


num = st.floats(-3, 3)


@given(num, num, num, st.floats(-1, 1), st.floats(-5, 5), st.floats(1e-4, 0.5))
def test_exact_step_matches_fine_rk4(x1, x2, x3, u1, u2, h):
    x = np.array([x1, x2, x3])
    exact = np.asarray(unicycle_step(jnp.asarray(x), jnp.array([u1, u2]), h))
    np.testing.assert_allclose(exact, rk4(x, (u1, u2), h, n=200), atol=1e-11)


def test_exact_step_straight_line_limit():
    out = np.asarray(unicycle_step(jnp.array([0.1, 0.2, 0.3]), jnp.array([0.5, 0.0]), 0.4))
    np.testing.assert_allclose(out, [0.1 + 0.2 * np.cos(0.3), 0.2 + 0.2 * np.sin(0.3), 0.3], atol=1e-15)


def run(mode="sampling", horizon=3.0, block=20, x0=P1.x0, preset=P1, robot=IDEAL, **kw):
    """A preset's closed loop on the ideal box unless ``robot`` says otherwise."""
    return simulate_preset(preset, x0=x0, mode=mode, horizon=horizon, block=block, robot=robot, **kw)


def test_sampling_holds_a_over_each_period_and_continuous_does_not():
    dt = 5e-4
    per_period = int(round(1.0 / dt))
    for mode, held in (("sampling", True), ("continuous", False)):
        _, traj = run(mode=mode, horizon=2.0, block=1, log=True, dt_ctrl=dt)
        t, x, u_raw = (np.asarray(a)[0] for a in (traj.t, traj.x, traj.u_raw))
        gains = GradientGains(P1.gamma, P1.k1, P1.k2, P1.omega)
        grad = lambda xx: jax.grad(VALPHA.V, argnums=1)({"alpha": jnp.asarray(1.0)}, xx)
        for j in range(2):
            a_j = bracket_coefficients(
                grad(jnp.asarray(x[j * per_period])), jnp.asarray(x[j * per_period]), P1.gamma
            )
            k = np.arange(j * per_period, (j + 1) * per_period)
            predicted = np.asarray(
                jax.vmap(lambda tt, a=a_j, g=gains: oscillating_input(a, tt, g))(jnp.asarray(t[k]))
            )
            err = np.max(np.abs(predicted - u_raw[k]))
            assert (err < 1e-12) == held, (mode, j, err)


def test_saturation_is_respected_exactly():
    m, traj = run(horizon=10.0, log=True)
    u = np.asarray(traj.u)[0]
    assert np.max(np.abs(u[:, 0])) <= 0.22 and np.max(np.abs(u[:, 1])) <= 2.84
    assert float(m.max_u1[0]) == 0.22 and float(m.max_u2[0]) == 2.84  # the raw law does exceed them
    assert float(m.saturated_fraction[0]) > 0


@given(st.floats(-2, 2), st.floats(-20, 20))
def test_published_command_keeps_each_wheel_within_the_firmware_limit(u1, u2):
    v = np.asarray(published(jnp.array([u1, u2]), BURGER))
    wheels = [v[0] + 0.08 * v[1], v[0] - 0.08 * v[1]]
    assert max(abs(w) for w in wheels) <= BURGER.wheel_limit * (1 + 1e-15)
    assert abs(v[0]) <= 0.22 and abs(v[1]) <= 2.84 + 1e-15


def test_truncation_is_toward_zero_in_hundredths():
    np.testing.assert_allclose(truncate_command(jnp.array([0.129, -0.129])), [0.12, -0.12], atol=1e-15)


@pytest.mark.parametrize("rule", [StopRule(), IMMEDIATE])
def test_stopping_rule_holds_still_after_the_tolerance(rule):
    """P1 from the published start: after the stop (and, with the default rule, its braking ramp)
    the robot holds still inside the tolerance; under the published rule on the ideal box the true
    pose is inside from the stop on, so t_conv is the decision (49.0595 s, the golden value)."""
    m, traj = run(horizon=60.0, log=True, stop=rule)
    t_conv, t_stop, t_rest = (float(getattr(m, k)[0]) for k in ("t_conv", "t_stop", "t_rest"))
    assert 40 < t_conv < 55 and t_stop <= t_rest
    if rule == IMMEDIATE:
        assert t_conv == t_stop == pytest.approx(49.0595, abs=1e-6)
    t, x, u = (np.asarray(a)[0] for a in (traj.t, traj.x, traj.u))
    after = t > t_rest + 0.02
    assert np.all(u[after] == 0)
    assert np.ptp(x[after], axis=0).max() == 0
    assert math.hypot(*x[-1, :2]) <= P1.tol_position and abs(x[-1, 2]) <= P1.tol_heading


@pytest.mark.parametrize(
    "controller,gains", [("astolfi", AstolfiGains(3.0, 8.0, -1.5)), ("aicardi", AicardiGains(1.0, 2.0, 1.0))]
)
def test_baselines_converge_from_the_published_start(controller, gains):
    settings = Settings(controller=controller, horizon=20.0, robot=IDEAL)
    m, _ = simulate(settings, np.array([P1.x0]), gains=gains)
    assert float(m.t_conv[0]) < 10.0  # measured: astolfi 5.3 s, aicardi 6.7 s
    assert float(m.max_u1[0]) <= 0.22


def test_batch_equals_one_by_one():
    presets = [get_preset(n) for n in ("P1", "P2", "P3", "P4")]
    x0 = np.array([[-0.5, -0.5, 0.0], [0.3, -0.2, 1.0], [0.1, 0.4, -0.5], [-0.2, 0.1, 2.0]])
    settings = Settings(horizon=5.0, robot=IDEAL)
    gains = GradientGains(
        *(np.array([getattr(p, f) for p in presets]) for f in ("gamma", "k1", "k2", "omega"))
    )
    batch, _ = simulate(
        settings, x0, V=VALPHA.V, v_params={"alpha": np.array([p.alpha for p in presets])}, gains=gains
    )
    for i, p in enumerate(presets):
        one, _ = simulate(
            settings,
            x0[i : i + 1],
            V=VALPHA.V,
            v_params={"alpha": np.array([p.alpha])},
            gains=GradientGains(p.gamma, p.k1, p.k2, p.omega),
        )
        for name in batch._fields:
            np.testing.assert_allclose(
                np.asarray(getattr(batch, name))[i], np.asarray(getattr(one, name))[0], rtol=1e-12, atol=1e-15
            )


def test_imperfections_change_the_run():
    ideal, _ = run(horizon=5.0)
    real, _ = run(
        horizon=5.0,
        robot=BURGER.replace(pose_latency=0.01, pose_noise=0.001, dead_zone=0.005),
    )
    assert float(real.path_length[0]) != float(ideal.path_length[0])
    assert float(real.max_u1[0]) <= BURGER.wheel_limit and float(ideal.max_u1[0]) == 0.22


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"mode": "fast"}, "mode must be sampling or continuous"),
        ({"controller": "pid"}, "controller must be one of"),
        ({"dt_ctrl": 0.0}, "dt_ctrl must be in"),
        ({"horizon": -1.0}, "horizon must be in"),
        ({"robot": None}, "robot must be a RobotProfile"),
    ],
)
def test_bad_settings_are_rejected(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Settings(**kwargs)


def test_gains_and_period_checks():
    with pytest.raises(ValueError, match="k1 \\* k2 must equal 4"):
        check_gradient_gains(0.05, 1.0, 1.0, 2 * np.pi)
    with pytest.raises(ValueError, match="whole number of controller periods"):
        run(dt_ctrl=3e-4)


def test_simulate_command_json_plot_and_csv(tmp_path, capsys):
    plot, table = tmp_path / "p1.png", tmp_path / "p1.csv"
    code = main(
        [
            "simulate",
            "--preset",
            "P3",
            "--mode",
            "both",
            "--T",
            "5",
            "--plot",
            str(plot),
            "--csv",
            str(table),
            "--format",
            "json",
        ]
    )
    rows = json.loads(capsys.readouterr().out)
    assert code == 0 and [r["mode"] for r in rows] == ["sampling", "continuous"]
    assert set(rows[0]) == {
        "preset",
        "mode",
        "controller",
        "robot",
        "stop",
        *Metrics._fields,
        "t_reference",
        "ratio",
    }
    assert rows[0]["t_conv"] is None  # 5 s is too short to converge: JSON null, not Infinity
    assert plot.stat().st_size > 20_000
    lines = table.read_text().splitlines()
    assert lines[0] == "mode,t,x,y,theta,u1_raw,u2_raw,u1,u2" and len(lines) == 1 + 2 * 500


@pytest.mark.parametrize(
    "argv,message",
    [
        (["simulate", "--preset", "P9"], "unknown preset 'P9'"),
        (["simulate", "--x0", "1,2"], "--x0: expected X,Y,TH"),
        (["simulate", "--dt-ctrl", "abc"], "--dt-ctrl: 'abc' is not a number"),
        (["simulate", "--pose-latency", "-1"], "--pose-latency: must be a finite number >= 0"),
        (["simulate", "--mode", "fast"], "invalid choice: 'fast'"),
        (["simulate", "--T", "0"], "horizon must be in"),
        (["simulate", "--mode", "sampling", "--saturation", "time_scale"], "--saturation time_scale: needs"),
        (["simulate", "--heading-margin", "-1"], "--heading-margin: must be a number >= 0 rad or 'never'"),
        (["simulate", "--heading-margin", "wide"], "--heading-margin: 'wide' is not a number"),
        (["tune", "--heading-margin", "nan"], "--heading-margin: 'nan' must be finite"),
        (["simulate", "--estimator-gain", "0"], "--estimator-gain: must be a number in (0, 1] (1: trust every pose; 'none': no estimator)"),
        (["simulate", "--estimator-gain", "2"], "--estimator-gain: must be a number in (0, 1] (1: trust every pose; 'none': no estimator)"),
        (["tune", "--estimator-gain", "x"], "--estimator-gain: 'x' is not a number"),
        (["score", "--closed-loop", "--estimator-gain", "3"], "--estimator-gain: must be a number in (0, 1]"),
        (["score", "--closed-loop", "--estimator-gain", "1"], "estimator_gain needs the gradient controller in continuous"),
        (["score", "--closed-loop", "--heading-margin", "-2"], "--heading-margin: must be a number >= 0 rad"),
        (
            ["simulate", "--mode", "sampling", "--estimator-gain", "1"],
            "--estimator-gain: needs the gradient controller in continuous mode",
        ),
    ],
)
def test_simulate_bad_input_exit_2(argv, message, capsys):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1, err


def test_pareto_mask_and_ring_starts():
    from controllers.scoring import pareto_mask, ring_starts

    pts = np.array([[1.0, 5.0], [2.0, 2.0], [3.0, 3.0], [1.0, 6.0], [0.5, 9.0]])
    assert pareto_mask(pts).tolist() == [True, True, False, False, True]
    s = ring_starts(5)
    np.testing.assert_allclose(s[0], P1.x0)
    np.testing.assert_allclose(np.hypot(s[1:, 0], s[1:, 1]), 0.707)


def test_score_closed_loop_matches_simulate_and_marks_the_front(capsys):
    code = main(
        [
            "score",
            "--family",
            "valpha",
            "--param",
            "alpha=1,2",
            "--closed-loop",
            "--starts",
            "ring:1",
            "--rule",
            "gauss:16",
            "--format",
            "json",
            "--robot",
            "ideal",
        ]
    )
    rows = json.loads(capsys.readouterr().out)
    assert code == 0 and len(rows) == 2
    assert {"converged", "median_t_conv", "worst_t_conv", "chattering", "pareto"} <= set(rows[0])
    p1, _ = run(horizon=60.0)  # alpha = 1 from the published start is P1
    assert rows[0]["median_t_conv"] == pytest.approx(float(p1.t_conv[0]), abs=1e-9)
    assert all(r["pareto"] for r in rows)  # alpha = 2: lower J, alpha = 1: lower chattering


def test_score_prints_inf_for_a_time_that_never_came_and_null_in_json(capsys):
    argv = ["score", "--family", "diag", "--closed-loop", "--starts", "ring:2", "--T", "2", "--rule", "gauss:16"]
    assert main(argv) == 0
    table = capsys.readouterr().out.splitlines()
    header, row = table[0].split(), table[2].split()
    assert row[header.index("median_t_conv")] == "inf" and "None" not in row  # 2 s: nothing converges
    assert main([*argv, "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)[0]["median_t_conv"] is None


def test_export_best_writes_the_rule_winner_and_simulate_reproduces_it(capsys, tmp_path):
    """alpha = 1 and 2 both converge from 3 starts; alpha = 2 has the lower median (33.8 vs 48.0 s
    over 5 starts, measured): it is exported, its controller section has exactly the documented keys (docs/vfile.md),
    and `simulate --V` from the published start gives the t_conv that score measured there."""
    from controllers.spec import REQUIRED, file_spec
    from lyapopt import vfile

    out = tmp_path / "best.json"
    code = main(
        ["score", "--family", "valpha", "--param", "alpha=1,2", "--closed-loop", "--starts", "ring:3"]
        + ["--rule", "gauss:16", "--format", "json", "--export-best", str(out), "--robot", "ideal"]
    )
    rows = json.loads(capsys.readouterr().out)
    assert code == 0 and [r["converged"] for r in rows] == [3, 3]
    assert rows[1]["median_t_conv"] < rows[0]["median_t_conv"] and rows[1]["exported"]
    doc = json.loads(out.read_text())
    assert list(doc["controller"]) == [*REQUIRED, "robot", "stop"]
    assert doc["controller"]["robot"]["name"] == "ideal"  # the profile it was scored under, by value
    assert doc["controller"]["mode"] == "sampling" and doc["controller"]["period"] == 5e-4
    assert doc["params"] == {"alpha": 2.0} and doc["constraint"]["kappa"] == pytest.approx(4.0)
    vf = vfile.load(str(out))
    assert file_spec(vf).gains.k1 * file_spec(vf).gains.k2 == pytest.approx(4.0)
    assert main(["simulate", "--V", str(out), "--format", "json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert len(sim) == 1 and sim[0]["mode"] == "sampling"
    # the published start is the first of the score's starts; its t_conv is at most the worst
    assert sim[0]["t_conv"] <= rows[1]["worst_t_conv"] + 1e-12


def test_best_candidate_rule():
    from lyapopt_cli._score import best_candidate

    rows = [
        {"converged": 3, "starts": 3, "median_t_conv": 9.0, "worst_t_conv": 9.5, "chattering": 1.0},
        {"converged": 3, "starts": 3, "median_t_conv": 8.0, "worst_t_conv": 12.0, "chattering": 1.0},
        {"converged": 2, "starts": 3, "median_t_conv": 1.0, "worst_t_conv": None, "chattering": 0.1},
        {"converged": 3, "starts": 3, "median_t_conv": 8.0, "worst_t_conv": 11.0, "chattering": 2.0},
    ]
    assert best_candidate(rows) == 3  # all converge, median 8 tied, lower worst case
    assert best_candidate(rows[2:3]) == 0


@pytest.mark.parametrize(
    "change,message",
    [
        ({"k2": 7.0}, "k1' * 'controller.k2' must equal 4"),
        ({"mode": "fast"}, "'controller.mode' must be 'sampling' or 'continuous'"),
        ({"period": 0.0}, "'controller.period' must be a finite number > 0"),
        ({"gamma": float("nan")}, "'controller.gamma' must be a finite number"),
        ({"law": "pid"}, "'controller.law' must be one of gradient, astolfi, aicardi, graceful"),
        ({"extra": 1}, "unknown keys ['extra']"),
        ({"saturation": "scale"}, "'controller.saturation' must be 'clip', or 'time_scale'"),
        ({"saturation": "time_scale", "mode": "sampling"}, "'time_scale' with mode 'continuous'"),
        ({"robot": {"schema": "x"}}, "'controller.robot' must be a robot profile object"),
    ],
)
def test_controller_section_is_validated(change, message):
    from controllers.spec import ControllerSpec
    from lyapopt import vfile

    good = dict(
        gamma=0.05,
        k1=0.5,
        k2=8.0,
        omega=6.28,
        mode="sampling",
        period=5e-4,
        max_linear=0.22,
        max_angular=2.84,
        tol_position=0.005,
        tol_heading=0.05,
    )
    doc = {**ControllerSpec.from_json({"law": "gradient", "stop": {}, **good}).to_json(), **change}
    with pytest.raises(vfile.VFileError) as err:
        ControllerSpec.from_json(doc)
    assert message in str(err.value)


@given(num, num, num, st.floats(-0.3, 0.3), st.floats(-4.2, 4.2), st.sampled_from([1e-4, 5e-4, 2e-3]))
def test_carried_step_matches_the_exact_step(x1, x2, x3, u1, u2, h):
    """unicycle_step_carried (series, cos/sin carried) = unicycle_step to float64 rounding."""
    from controllers.robot import unicycle_step_carried

    x = jnp.array([x1, x2, x3])
    cs = jnp.array([np.cos(x3), np.sin(x3)])
    u = jnp.array([u1, u2])
    ref = np.asarray(unicycle_step(x, u, h))
    got, cs_new = unicycle_step_carried(x, cs, u, h)
    assert np.all(np.abs(np.asarray(got) - ref) <= 4e-16 * (1 + np.abs(ref)))
    np.testing.assert_allclose(np.asarray(cs_new), [np.cos(ref[2]), np.sin(ref[2])], atol=2e-15)


def _ring_runs(settings, preset=P1, n=7):
    from controllers.scoring import ring_starts

    x0 = ring_starts(n)
    return simulate(
        settings,
        x0,
        V=VALPHA.V,
        v_params={"alpha": np.full(n, preset.alpha)},
        gains=GradientGains(preset.gamma, preset.k1, preset.k2, preset.omega),
    )[0]


def test_chunked_batch_equals_one_chunk():
    full = _ring_runs(Settings(horizon=4.0, robot=IDEAL))
    chunked = _ring_runs(
        Settings(horizon=4.0, chunk=3, robot=IDEAL)
    )  # 7 runs: chunks of 3, 3 and 1 + 2 padding
    for name in full._fields:
        np.testing.assert_array_equal(np.asarray(getattr(full, name)), np.asarray(getattr(chunked, name)))


@pytest.mark.parametrize("mode,t_tol,rel_tol", [("sampling", 1e-9, 1e-6), ("continuous", 0.01, 0.02)])
def test_float32_control_changes_metrics_within_the_stated_tolerance(mode, t_tol, rel_tol):
    """precision="float32" (docs/results.md: sampling mode t_conv identical, other metrics within 1e-6;
    continuous mode t_conv within 0.01 s, other metrics within 2%; measured 2e-3 s and 1.0%)."""
    p3 = get_preset("P3")
    kw = dict(mode=mode, horizon=50.0, tol_position=p3.tol_position, robot=IDEAL)
    m64 = _ring_runs(Settings(**kw), p3)
    m32 = _ring_runs(Settings(precision="float32", **kw), p3)
    t64, t32 = np.asarray(m64.t_conv), np.asarray(m32.t_conv)
    assert np.isfinite(t64).sum() >= 3 and np.array_equal(np.isfinite(t64), np.isfinite(t32))
    fin = np.isfinite(t64)
    assert np.max(np.abs(t64[fin] - t32[fin])) <= t_tol
    for name in ("path_length", "effort", "chattering", "final_error"):
        a, b = np.asarray(getattr(m64, name)), np.asarray(getattr(m32, name))
        assert np.max(np.abs(b - a) / np.maximum(np.abs(a), 1e-3)) <= rel_tol, name


def test_golden_preset_t_conv_from_the_published_start():
    """Golden regression, not a published value: t_conv of P1, P2, P3 from the published start
    at 0.5 ms are this code's own earlier outputs (the first, vmapped per-field simulator; the
    batch-last rewrite reproduced them exactly, path lengths to 1e-13 in sampling mode). They pin
    the simulator's arithmetic to 1e-6 s, so any change of it shows here; a deliberate change
    updates the numbers, with the reason in the commit. Under the published stop rule (stop at
    once), which they were recorded with; on the ideal box the true pose is inside from then on."""
    expected = {
        ("P1", "sampling"): 49.0595,
        ("P2", "sampling"): 50.0665,
        ("P3", "sampling"): 45.823,
        ("P3", "continuous"): 40.652,
    }
    for (name, mode), t in expected.items():
        p = get_preset(name)
        m, _ = run(mode=mode, horizon=55.0, preset=p, stop=IMMEDIATE)
        assert float(m.t_conv[0]) == pytest.approx(t, abs=1e-6), (name, mode)
        assert float(m.t_stop[0]) == pytest.approx(t, abs=1e-6), (name, mode)


def test_latency_below_half_a_period_is_refused_and_fractions_are_float64():
    with pytest.raises(ValueError, match="pose.latency = 0.0002 s rounds to 0 controller periods"):
        Settings(robot=BURGER.replace(pose_latency=2e-4))
    from controllers.simulator import RoundedToPeriod

    with pytest.warns(RoundedToPeriod, match="simulated as 1 controller periods = 0.0005 s"):
        assert Settings(robot=BURGER.replace(command_latency=2.5e-4)).delay_steps(2.5e-4) == 1
    m, _ = run(horizon=2.0)
    assert np.asarray(m.saturated_fraction).dtype == np.float64


def test_time_scaling_keeps_the_wheels_unclipped_and_beats_clipping_on_burger():
    """P3, continuous, burger, published start: slowing the law's own time by the factor its
    command exceeds the wheel diamond (saturation time_scale) converges at 33.198 s against
    56.202 s when the wheels clip it (measured); its published command never needs a clip."""
    instant = BURGER_CLAMP.replace(wheel_acceleration=None)  # the former burger-instant, measured on
    clip, _ = run(mode="continuous", horizon=60.0, preset=get_preset("P3"), robot=instant)
    scaled, traj = run(
        mode="continuous",
        horizon=60.0,
        preset=get_preset("P3"),
        robot=instant,
        saturation="time_scale",
        log=True,
    )
    assert float(scaled.t_conv[0]) < 0.7 * float(clip.t_conv[0])
    u = np.asarray(traj.u)[0]
    assert np.max(np.abs(u[:, 0]) + 0.08 * np.abs(u[:, 1])) <= BURGER_INSTANT.wheel_limit * (1 + 1e-12)
    with pytest.raises(ValueError, match="time_scale needs the gradient controller in continuous mode"):
        Settings(mode="sampling", saturation="time_scale")


def test_a_latency_or_pose_rate_off_the_controller_grid_is_warned_about():
    """Latencies and pose rates are simulated in whole controller periods: a value more than 1 %
    off its rounding says what is simulated instead; one on the grid says nothing."""
    import warnings

    from controllers.simulator import RoundedToPeriod

    with pytest.warns(
        RoundedToPeriod, match=r"command_latency = 0.003 s is simulated as 2 controller periods = 0.004 s"
    ):
        Settings(dt_ctrl=0.002, robot=BURGER.replace(command_latency=0.003))
    with pytest.warns(
        RoundedToPeriod,
        match=r"pose.rate_hz = 30 Hz is simulated as a pose every 17 controller periods = 29.4118 Hz",
    ):
        Settings(dt_ctrl=0.002, robot=BURGER.replace(pose_rate_hz=30.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Settings(
            dt_ctrl=0.002, robot=BURGER.replace(command_latency=0.01, pose_rate_hz=20.0, pose_latency=0.004)
        )


def test_controller_settings_reads_a_vfile_section(tmp_path):
    """controller_settings maps every field of a V file's controller section (docs/vfile.md) onto
    Settings; the estimate predicts with the section's profile whatever the plant; the sampling
    mode clips and has no estimate; an unknown override is refused by name."""
    from pathlib import Path

    from controllers.controller import GradientLaw, Mode, Saturation
    from controllers.profiles import IDEAL
    from controllers.simulator import controller_settings
    from controllers.spec import ControllerSpec
    from lyapopt.errors import InputError

    c = json.loads((Path(__file__).parents[1] / "examples" / "tuned.json").read_text())["controller"]
    s = controller_settings(c, IDEAL, 7.0)
    assert (s.controller, s.mode, s.dt_ctrl, s.horizon, s.robot) == (GradientLaw, Mode.CONTINUOUS, 0.002, 7.0, IDEAL)
    assert (s.saturation, s.heading_margin, s.estimator_gain) == (Saturation.TIME_SCALE, 0.5, 1.0)
    assert s.controller_profile == ControllerSpec.from_json(c).profile and s.controller_profile.name == "burger"
    assert (s.tol_position, s.tol_heading, s.block, s.log) == (0.005, 0.05, 5, False)
    sampling = {k: v for k, v in c.items() if k not in ("saturation", "estimator_gain", "heading_margin")}
    sampling["mode"] = "sampling"
    s = controller_settings(sampling, BURGER, 3.0, log=True)
    assert (s.saturation, s.estimator_gain, s.heading_margin, s.log) == (Saturation.CLIP, None, math.inf, True)
    with pytest.raises(InputError, match="unknown Settings field.*horizn"):
        controller_settings(c, BURGER, 3.0, horizn=2.0)


@pytest.mark.parametrize("horizon", [14.0, 3.0])
def test_stopping_once_settled_equals_the_full_horizon_bit_for_bit(horizon):
    """Without a trajectory the simulator stops when every run has stopped, no command is on its
    way and the wheels stand still (``stop_settled``, the default). The tuned law in the field with unpredicted wheel acceleration
    (10 ms of commands in flight and wheels still turning when a run stops): every metric equals
    the logged run over the whole horizon, bit for bit; at 3 s not every run has stopped."""
    from pathlib import Path

    from controllers.simulator import controller_settings
    from controllers.spec import file_spec
    from controllers.tune import field_robot
    from lyapopt import vfile

    vf = vfile.load(str(Path(__file__).parents[1] / "examples" / "tuned.json"))
    c = file_spec(vf)
    robot = field_robot().replace(wheel_acceleration=1.5)
    x0 = np.array([[0.5, 0.5, 1.5], [-0.4, 0.2, 0.0], [0.1, -0.6, 3.0], [0.3, 0.0, -2.0]])
    runs = {}
    for log, stop in ((False, True), (True, True), (False, False)):
        m, _ = simulate(
            controller_settings(c, robot, horizon, log=log, stop_settled=stop),
            x0,
            V=vf.family.V,
            v_params={k: np.repeat(np.asarray(v)[None], len(x0), axis=0) for k, v in vf.params.items()},
            gains=c.gains,
        )
        runs[log, stop] = m
    t = np.asarray(runs[True, True].t_conv)
    assert np.all(np.isfinite(t)) if horizon > 10 else not np.all(np.isfinite(t)), t
    for name in Metrics._fields:
        for other in ((True, True), (False, False)):
            np.testing.assert_array_equal(
                np.asarray(getattr(runs[False, True], name)), np.asarray(getattr(runs[other], name)), name
            )


def test_plants_that_differ_in_numbers_share_one_compile_bit_for_bit():
    """Numbers traced, structure static (docs/architecture.md, "Compiles"): four plants of one
    structure (latency, wheel acceleration, scale, pose noise apart) compile the loop once, and each
    gives bit for bit what the loop with its numbers compiled in gives; so do tolerances and
    horizons."""
    from controllers.plant import latency_slots
    from controllers.simulator import _simulate_jit, run_batch
    from lyapopt.errors import InputError

    base = BURGER.replace(command_latency=0.03, pose_noise=0.001, pose_rate_hz=20.0, motor_phase=None)
    plants = [
        base,
        base.replace(command_latency=0.02),
        base.replace(wheel_acceleration=2.0, pose_noise=0.002),
        base.replace(linear_scale=1.03, angular_scale=0.97),
    ]
    slots = latency_slots(plants, 0.002)
    p = get_preset("P3")
    gains = GradientGains(*(np.full(3, getattr(p, f)) for f in ("gamma", "k1", "k2", "omega")))
    x0 = np.array([[-0.5, -0.5, 0.0], [0.3, -0.2, 1.0], [0.1, 0.4, -0.5]])
    v_params = {"alpha": np.full(3, p.alpha)}
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    before = _simulate_jit._cache_size()
    for robot, tol in zip(plants, (0.005, 0.005, 0.03, 0.01)):
        settings = Settings(
            mode="continuous", dt_ctrl=0.002, block=5, horizon=6.0 + 10 * tol, robot=robot, latency_slots=slots,
            controller_profile=BURGER, tol_position=tol,
        )  # fmt: skip
        traced, _ = simulate(settings, x0, V=VALPHA.V, v_params=v_params, gains=gains, keys=keys, shard=False)
        compiled_in = jax.jit(lambda v, g, x, k, s=settings: run_batch(s, VALPHA.V, v, g, x, k)[0])(
            jax.tree.map(jnp.asarray, v_params), type(gains)(*map(jnp.asarray, gains)), jnp.asarray(x0.T), keys
        )
        for name in Metrics._fields:
            np.testing.assert_array_equal(
                np.asarray(getattr(traced, name)), np.asarray(getattr(compiled_in, name)), err_msg=f"{robot} {name}"
            )
    assert _simulate_jit._cache_size() == before + 1
    with pytest.raises(InputError, match="latency_slots must be an integer >= 16"):
        Settings(dt_ctrl=0.002, robot=base, latency_slots=4)


@given(
    st.floats(-1.0, 1.0, allow_nan=False), st.floats(-6.0, 6.0, allow_nan=False),
)
def test_the_plotted_limits_hold_every_published_command(u1, u2):
    """controllers.plots.command_limits: the bounds a figure draws hold what the controller publishes
    (controllers.robot.published) on the Burger, and the box alone on the ideal box."""
    from controllers.plots import command_limits

    for profile in (BURGER, IDEAL):
        u = np.asarray(published(jnp.array([u1, u2]), profile))
        b1, b2 = command_limits(profile, u[None])
        assert abs(u[0]) <= b1[0] + 1e-9 and abs(u[1]) <= b2[0] + 1e-9
    assert command_limits(BURGER, np.zeros((1, 2)))[0][0] == pytest.approx(0.2097, abs=1e-4)


def test_a_figure_ends_shortly_after_the_robot_rests():
    from controllers.plots import REST_SHOWN, shown_until

    t = np.arange(0, 60, 0.01)
    u = np.zeros((len(t), 2))
    u[t < 5.5, 0] = 0.1
    assert shown_until(t, u, 5.2) == pytest.approx(5.49 + REST_SHOWN)
    assert shown_until(t, u, math.inf) == pytest.approx(5.49 + REST_SHOWN)
    assert shown_until(t, np.ones_like(u), math.inf) == t[-1]

"""lyapopt tune: start sets, the search space, the robust objective against hand computations,
CMA-ES on a known bad configuration, the written V file, and the command line."""

import csv
import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from controllers import BURGER, IDEAL, GradientGains, Settings, simulate
from controllers.controller import Mode
from controllers.spec import file_spec
from controllers.tune import (
    Objective,
    Space,
    TuneOptions,
    effective_times,
    evaluate,
    field_robot,
    get_starts,
    plant_family,
    realism_samples,
    ring32,
    tune,
)
from controllers.tune.objective import STATISTICS
from controllers.tune.report import BASELINES, best_at, targets_met
from controllers.tune.space import quantise_eps
from lyapopt import vfile
from lyapopt.candidates import QUADRATIC
from lyapopt.errors import InputError
from lyapopt_cli import main

ROOT = Path(__file__).resolve().parents[1]
FOUR = np.array([[0.3, 0.0, 0.0], [0.0, 0.3, np.pi / 2], [-0.3, 0.0, np.pi], [0.0, -0.3, -np.pi / 2]])


def test_ring32_is_eight_positions_times_four_headings():
    s = ring32()
    assert s.shape == (32, 3)
    np.testing.assert_allclose(np.hypot(s[:, 0], s[:, 1]), 0.707, atol=1e-12)
    angles = np.round(np.degrees(np.arctan2(s[:, 1], s[:, 0]))) % 360
    assert sorted(set(angles)) == [0, 45, 90, 135, 180, 225, 270, 315]
    headings = np.round(np.degrees(s[:, 2]))
    assert sorted(set(headings)) == [-90, 0, 90, 180]
    assert len({tuple(r) for r in np.round(s, 9)}) == 32  # all distinct
    assert np.array_equal(get_starts("ring32"), s)


def test_starts_from_csv_and_bad_csv(tmp_path):
    good = tmp_path / "s.csv"
    good.write_text("x,y,theta\n0.5,0,0\n-0.2,0.1,1.5\n")
    np.testing.assert_array_equal(get_starts(str(good)), [[0.5, 0, 0], [-0.2, 0.1, 1.5]])
    bad = tmp_path / "bad.csv"
    bad.write_text("0.5,0\n")
    with pytest.raises(ValueError, match="row 1"):
        get_starts(str(bad))
    with pytest.raises(ValueError, match="unknown start set"):
        get_starts("ring33")


def test_effective_times_by_hand():
    settings = Settings(horizon=20.0, tol_position=0.005, tol_heading=0.05)
    t = np.array([3.0, np.inf, np.inf, np.inf])
    err = np.array([0.001, 0.5, 0.004, 0.05])
    head = np.array([0.0, 0.0, 0.5, 0.01])
    # d = 100 -> 20 (1 + 2); d = 10 (heading) -> 20 (1 + 1); d = 10 (position) -> 40
    np.testing.assert_allclose(effective_times(t, err, head, settings), [3.0, 60.0, 40.0, 40.0])
    # a run that ends inside the tolerance without having been seen there counts the horizon
    assert effective_times(np.array([np.inf]), np.array([0.001]), np.array([0.0]), settings)[0] == 20.0


def test_statistics_by_hand():
    t = np.array([[1.0, 2, 3, 4, 5, 6, 7, 8]])
    assert STATISTICS["cvar"](t)[0] == 7.5  # mean of the worst quarter: (7 + 8) / 2
    assert STATISTICS["worst"](t)[0] == 8
    assert STATISTICS["median"](t)[0] == 4.5
    assert STATISTICS["p90"](t)[0] == pytest.approx(7.3)
    assert STATISTICS["mean"](t)[0] == 4.5 and STATISTICS["mean"](np.array([[1.0, 2, 3, 30]]))[0] == 9.0


def test_space_decodes_to_a_normalised_constrained_v_and_valid_gains():
    space = Space(kappa_max=16.0, dt_ctrl=0.002, block=5)
    rng = np.random.default_rng(0)
    z = space.from_unit(rng.uniform(size=(500, space.dim)))
    for mode, grid in (("sampling", 0.01), ("continuous", 0.002)):
        c = space.decode(z, mode)
        lam = np.stack([c.v_params[f"l{i}"] for i in (1, 2, 3)], axis=1)
        np.testing.assert_allclose(lam.max(axis=1), 1.0)
        assert np.all(lam.max(axis=1) / lam.min(axis=1) <= 16.0 * (1 + 1e-12))
        np.testing.assert_allclose(c.k1 * c.k2, 4.0, rtol=1e-14)
        steps = c.eps / grid
        np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
        np.testing.assert_allclose(c.omega * c.eps, 2 * np.pi)
    z0 = space.encode(gamma=2.5, k1=0.5, eps=0.37, eigenvalues=(1.0, 0.25, 0.5))
    c = space.decode(z0, "sampling")
    assert (c.gamma[0], c.k1[0], c.k2[0]) == pytest.approx((2.5, 0.5, 8.0))
    assert c.eps[0] == pytest.approx(0.37)
    assert [c.v_params[f"l{i}"][0] for i in (1, 2, 3)] == pytest.approx([1.0, 0.25, 0.5])
    assert quantise_eps(np.array([0.001]), 0.01)[0] == 0.01  # never below one grid step


def test_realism_samples_are_fixed_and_start_with_the_base_profile():
    base = field_robot(BURGER)
    a, b = realism_samples(base, 5, 3, 0.002), realism_samples(base, 5, 3, 0.002)
    assert a == b and a[0] == base and len(set(a)) == 5
    for r in a:
        assert (r.truncate, r.wheel_limit, r.wheel_quantum) == (BURGER.truncate, BURGER.wheel_limit, BURGER.wheel_quantum)
        for lat in (r.pose.latency, r.command_latency):
            assert abs(lat / 0.002 - round(lat / 0.002)) < 1e-9
        # around the base: each field within [0, 2 max(base, floor)]
        assert 0 <= r.pose.noise <= 0.002 and 0 <= r.dead_zone <= 0.005 and 0 <= r.command_latency <= 2 * base.command_latency
        assert 10.0 <= r.pose.rate_hz <= 40.0
    assert realism_samples(base, 5, 4, 0.002) != a


def _hand_value(objective, configs, mode):
    """The objective recomputed from plain simulate calls, one per start and sample."""
    per_config = []
    for c in range(len(configs.gamma)):
        t_eff, chat = [], []
        for i, robot in enumerate(objective.robots):
            continuous = mode == "continuous"  # the law's options of the objective (tune's defaults)
            settings = Settings(
                mode=mode,
                dt_ctrl=objective.dt_ctrl,
                horizon=objective.horizon,
                robot=robot,
                block=5,
                saturation=objective.saturation if continuous else "clip",
                heading_margin=objective.heading_margin,
                estimator_gain=objective.estimator_gain if continuous else None,
            )
            n = len(objective.starts)
            params = {k: np.full(n, v[c]) for k, v in configs.v_params.items()}
            gains = GradientGains(*(np.full(n, g[c]) for g in configs[1:5]), softening=np.full(n, objective.softening))
            m, _ = simulate(settings, objective.starts, V=QUADRATIC.V, v_params=params, gains=gains, seed=i)
            t = np.asarray(m.t_conv)
            d = np.maximum(np.asarray(m.final_error) / 0.005, np.asarray(m.final_heading) / 0.05)
            t_eff += [
                t[j] if np.isfinite(t[j]) else objective.horizon * (1 + math.log10(max(d[j], 1)))
                for j in range(n)
            ]
            chat += list(np.asarray(m.chattering))
        worst = sorted(t_eff)[-math.ceil(len(t_eff) / 4) :]
        per_config.append(sum(worst) / len(worst) + objective.chattering_weight * float(np.median(chat)))
    return np.array(per_config)


def test_objective_equals_a_hand_computation_from_simulate():
    space = Space()
    objective = Objective(starts=FOUR, horizon=4.0, chattering_weight=0.5)
    z = np.stack(
        [
            space.encode(gamma=3.0, k1=0.5, eps=1.0),
            space.encode(gamma=0.05, k1=0.5, eps=1.0, eigenvalues=(1, 0.5, 0.25), rotation=(0.1, 0.2, 0.3)),
        ]
    )
    configs = space.decode(z, "continuous")
    ev = evaluate(objective, configs, "continuous")
    np.testing.assert_allclose(ev.value, _hand_value(objective, configs, "continuous"), rtol=1e-12)
    assert ev.t_eff.shape == (2, 4)
    assert ev.converged[0] > ev.converged[1]  # gamma 0.05 does not reach 5 mm in 4 s
    # with two realism samples the runs are pooled per configuration (noise-free samples: the
    # noise of a run depends on its place in the batch, which the hand computation does not share)
    obj2 = Objective(
        starts=FOUR[:2], horizon=3.0, robots=(IDEAL, BURGER.replace(pose_latency=0.01))
    )
    ev2 = evaluate(obj2, configs, "continuous")
    assert ev2.t_eff.shape == (2, 4)
    np.testing.assert_allclose(ev2.value, _hand_value(obj2, configs, "continuous"), rtol=1e-12)


def test_cma_improves_a_known_bad_configuration():
    space = Space()
    objective = Objective(starts=FOUR, horizon=6.0, robots=(IDEAL,))
    bad = dict(gamma0=0.02, k10=0.5, eps0=1.0)
    start = evaluate(
        objective, space.decode(space.encode(gamma=0.02, k1=0.5, eps=1.0), "continuous"), "continuous"
    )
    assert start.converged[0] == 0
    opts = TuneOptions(budget_s=1e6, modes=("continuous",), population=8, max_generations=12, seed=1, **bad)
    result = tune(space, objective, opts)
    assert result.generations == 12 and len(result.history) == 12
    assert result.value < 0.6 * start.value[0]
    assert result.evaluation.converged[0] >= 2
    # the best so far never increases and matches the kept configuration
    best = [r["best"] for r in result.history]
    assert all(b1 <= b0 for b0, b1 in zip(best, best[1:])) and best[-1] == result.value
    again = evaluate(objective, result.configs, result.mode)
    assert again.value[0] == result.value


def test_modes_race_by_generations_then_the_better_one_goes_on():
    space = Space()
    objective = Objective(starts=FOUR[:2], horizon=2.0)
    opts = TuneOptions(budget_s=1e6, race_generations=3, population=4, seed=0, max_generations=9)
    result = tune(space, objective, opts)
    winner = min(result.mode_best, key=result.mode_best.get).value  # the history is JSON: modes by name
    modes = [r["mode"] for r in result.history]
    # in turn, each mode 3 generations (whatever their wall clock), then the winner alone
    assert modes[:6] == ["sampling", "continuous"] * 3
    assert set(modes[6:]) == {winner} and len(modes) == 9
    assert best_at(result.history, 0.0) == math.inf and best_at(result.history, 1e9) == result.value


def test_a_short_budget_ends_the_search():
    objective = Objective(starts=FOUR[:2], horizon=2.0)
    result = tune(Space(), objective, TuneOptions(budget_s=3.0, population=4, seed=0))
    assert {r["mode"] for r in result.history} == {"sampling", "continuous"}  # both raced
    assert result.seconds < 3.0 + 5.0


def test_plant_family_is_fixed_stratified_and_centred_on_the_base():
    base = field_robot(BURGER.replace(wheel_acceleration=1.0))
    assert base.command_latency == 0.03  # the field's, burger having none
    family = plant_family(base, 5, 0, 0.002)
    assert family == plant_family(base, 5, 0, 0.002) and family[0] == base and len(family) == 5
    assert family != plant_family(base, 5, 1, 0.002)
    # one draw in each quarter of log2(a / a_base) in [-1, 1]: a / 2 to 2 a around the base's
    quarters = sorted(int((math.log2(r.wheel_acceleration) + 1) // 0.5) for r in family[1:])
    assert quarters == [0, 1, 2, 3]
    for r in family[1:]:
        assert 0.015 - 1e-12 <= r.command_latency <= 0.045 + 1e-12  # 0.5 to 1.5 times the base's 30 ms
        assert abs(r.command_latency / 0.002 - round(r.command_latency / 0.002)) < 1e-9
        assert 0.95 <= r.linear_scale <= 1.05 and 0.95 <= r.angular_scale <= 1.05
        # a firmware's limit is exact: drawn only where the profile file states its error
        assert r.pose == base.pose and r.wheel_limit == base.wheel_limit and r.truncate == base.truncate
    assert plant_family(base, 1, 0, 0.002) == (base,)
    with pytest.raises(InputError, match="plants must be >= 1"):
        plant_family(base, 0, 0, 0.002)


def test_plant_family_of_a_fitted_robot_lies_within_its_stated_errors():
    """Issue 30: an identified robot (latency 40 ms, wheels at 0.7 m/s^2, scales 0.97 and 1.03,
    limit 0.19 m/s) with stated errors: every plant within 3 stated errors of the fitted values,
    the strata centred on them; fields the profile does not have stay as they are."""
    fitted = IDEAL.replace(
        name="fitted", command_latency=0.04, wheel_acceleration=0.7, wheel_limit=0.19,
        linear_scale=0.97, angular_scale=1.03,
    )  # fmt: skip
    stderr = {"command_latency": 0.002, "wheel_acceleration": 0.01, "wheel_limit": 0.001,
              "linear_scale": 0.002, "angular_scale": 0.003}  # fmt: skip
    family = plant_family(fitted, 9, 0, 0.002, stderr)
    for name, value in fitted.to_json().items():
        if name not in stderr:
            continue
        drawn = np.array([getattr(r, name) for r in family[1:]])
        assert np.all(np.abs(drawn - value) <= 3 * stderr[name] + 1e-3 * (name == "command_latency")), name
        assert abs(drawn.mean() - value) <= 0.75 * stderr[name] + 1e-3 * (name == "command_latency"), name
    # relative spreads where no error is stated; instant wheels and no latency stay so
    bare = plant_family(IDEAL, 5, 0, 0.002)
    assert all(r.wheel_acceleration is None and r.command_latency == 0.0 and r.wheel_limit is None for r in bare)
    assert {round(r.linear_scale, 6) for r in bare[1:]} != {1.0}


def test_split_starts_deals_each_start_to_one_robot_and_scores_it_there():
    robots = (IDEAL, IDEAL.replace(name="slow", wheel_acceleration=0.5))
    split = Objective(starts=FOUR, horizon=3.0, robots=robots, split_starts=True, seed=2)
    dealt = split.runs
    assert sorted(np.concatenate([idx for _, idx in dealt]).tolist()) == [0, 1, 2, 3]
    assert [len(idx) for _, idx in dealt] == [2, 2] and split.run_count == 4
    space = Space()
    configs = space.decode(space.from_unit(np.full((1, space.dim), 0.5)), "continuous")
    ev = evaluate(split, configs, "continuous")
    assert ev.t_conv.shape == (1, 4)
    # each robot's runs are those of the same robot alone on its starts
    col = 0
    for robot, idx in dealt:
        alone = evaluate(Objective(starts=FOUR[idx], horizon=3.0, robots=(robot,), seed=2 + robots.index(robot)), configs, "continuous")
        np.testing.assert_array_equal(ev.t_eff[:, col : col + len(idx)], alone.t_eff)
        col += len(idx)


def test_ctrl_c_returns_the_best_so_far():
    space = Space()
    objective = Objective(starts=FOUR[:2], horizon=2.0)

    def interrupt(row):
        if row["generation"] == 2:
            raise KeyboardInterrupt

    result = tune(space, objective, TuneOptions(modes=("continuous",), population=4), progress=interrupt)
    assert result.interrupted and len(result.history) == 3
    assert result.value == min(r["gen_best"] for r in result.history)


def test_targets_check():
    row = dict(
        config="tuned",
        model="ideal",
        converged=32,
        starts=32,
        median_t_conv=7.9,
        worst_t_conv=11.9,
        max_u1=0.22,
        max_u2=2.84,
    )
    assert targets_met([row], BURGER) == {"ideal": True}
    assert targets_met([{**row, "worst_t_conv": 12.1}], BURGER) == {"ideal": False}
    assert targets_met([{**row, "converged": 31}], BURGER) == {"ideal": False}
    assert targets_met([{**row, "max_u1": 0.23}], BURGER) == {"ideal": False}
    assert targets_met(
        [{**row, "model": "field", "median_t_conv": 6.99, "worst_t_conv": 8.99}], BURGER
    ) == {"field": True}
    assert targets_met([{**row, "model": "field", "median_t_conv": 7.01, "worst_t_conv": 8.99}], BURGER) == {
        "field": False
    }
    assert targets_met([{**row, "model": "field", "median_t_conv": 6.99, "worst_t_conv": 9.01}], BURGER) == {
        "field": False
    }
    assert targets_met([{**row, "model": "profile"}], BURGER) == {}  # no target for the bare profile


@pytest.mark.parametrize("family", ["quadratic", "lateral", "sos"])
def test_cli_writes_a_v_file_that_resimulates_to_the_report(family, tmp_path, capsys):
    starts = tmp_path / "one.csv"
    starts.write_text("-0.3,-0.3,0\n")
    out = tmp_path / "t.json"
    code = main(
        [
            "tune",
            "--budget-s",
            "600",
            "--max-generations",
            "6",  # the same search on any load, not as many generations as 10 s allow
            "--starts",
            str(starts),
            "--objective-T",
            "6",
            "--T",
            "10",
            "--mode",
            "continuous",
            "--population",
            "6",
            "--out",
            str(out),
            "--robot",
            "ideal",
            "--family",
            family,
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "tuned" in captured.out and "P1" in captured.out and "targets:" in captured.out
    # stderr is no terminal here: progress comes as lines, not a bar's carriage-return frames
    assert "\r" not in captured.err and re.search(r"^tune: \d+ of 600 s, best \S+ s \(continuous\), generation \d+ ", captured.err, re.M)
    vf = vfile.load(str(out))
    ctrl = file_spec(vf)
    assert vf.family.name == family and ctrl.mode is Mode.CONTINUOUS and ctrl.period == 0.002
    assert ctrl.gains.k1 * ctrl.gains.k2 == pytest.approx(4.0)
    kappa_max = vf.constraint["kappa_max"]
    assert kappa_max == {"lateral": 40.0, "quadratic": 16.0, "sos": 40.0}[family]  # tune's default per family
    assert vf.constraint["satisfied"] and vf.constraint["kappa"] <= kappa_max
    if family == "quadratic":
        assert np.linalg.eigvalsh(np.array(vf.raw["matrix"]))[-1] == pytest.approx(1.0)
    elif family == "sos":  # L = blockdiag(a factor of P, diag(d)): x^T P x, P's largest eigenvalue 1
        L = np.asarray(vf.params["L"])
        assert vf.family.options == {"degree": 2} and L.shape == (9, 9)
        assert np.all(L[:3, 3:] == 0) and np.all(L[3:, :3] == 0) and np.all(L[3:, 3:] == np.diag(np.diag(L[3:, 3:])))
        assert np.linalg.eigvalsh(L[:3, :3] @ L[:3, :3].T)[-1] == pytest.approx(1.0)
    else:  # P's largest eigenvalue 1, c within the bound that keeps kappa <= kappa_max
        lam = [vf.params[f"l{i}"] for i in (1, 2, 3)]
        assert max(lam) == pytest.approx(1.0) and 0 < vf.params["c"] <= kappa_max * min(lam) - 1.0 + 1e-9
    report = json.loads((tmp_path / "t.report.json").read_text())
    tuned = [r for r in report["rows"] if r["config"] == "tuned" and r["model"] == "profile"][0]
    assert tuned["converged"] == 1 and tuned["median_t_conv"] < 10.0 and tuned["robot"] == "ideal"
    assert {r["config"] for r in report["rows"]} == {"tuned", "P1", "P2", "P3", "P4", *BASELINES}
    assert {r["model"] for r in report["rows"]} == {"ideal", "profile", "field"}
    # the peers' rows, simulated on a thread beside the search (report.ReportAhead), are those the
    # report computes after it, bit for bit, in its order
    from controllers.tune import report as tune_report
    from lyapopt_cli._tune import default_search

    _, objective, _ = default_search("--starts", str(starts), "--objective-T", "6", "--robot", "ideal")
    for model, robot in tune_report.models(objective.profile).items():
        alone = dataclasses.replace(objective, horizon=10.0, robots=(robot,))
        peers = tune_report.json_rows(tune_report.peer_rows(alone, model, horizon=10.0))
        assert [r for r in report["rows"] if r["model"] == model][1:] == peers
    assert vf.raw["controller"]["robot"] == IDEAL.to_json() and ctrl.robot == IDEAL  # the profile it was tuned under, by value
    # the law's defaults travel with it: heading margin, pose estimate, softened amplitude
    assert (ctrl.heading_margin, ctrl.estimator_gain, ctrl.gains.softening) == (0.5, 1.0, 0.01)
    # the file runs unchanged in lyapopt simulate (under its own profile) and gives the report's
    # time from that start
    code = main(["simulate", "--V", str(out), "--x0", "-0.3,-0.3,0", "--T", "10", "--format", "json"])
    sim = json.loads(capsys.readouterr().out)
    assert code == 0 and sim[0]["mode"] == "continuous"
    assert sim[0]["t_conv"] == tuned["median_t_conv"] == tuned["worst_t_conv"]
    rows = list(csv.DictReader(open(tmp_path / "t.history.csv")))
    assert len(rows) == report["search"]["generations"] and (tmp_path / "t.history.png").stat().st_size > 0


def test_cli_ctrl_c_before_the_first_generation_says_nothing_was_kept(tmp_path, capsys, monkeypatch):
    import controllers.tune

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(controllers.tune, "tune", interrupted)
    out = tmp_path / "t.json"
    assert main(["tune", "--starts", "ring8", "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert err.endswith("lyapopt: interrupted (Ctrl-C) before the first generation finished: nothing was kept or written\n")
    assert not out.exists() and not (tmp_path / "t.history.csv").exists()


def test_cli_ctrl_c_writes_the_best_so_far(tmp_path, capsys, monkeypatch):
    import lyapopt_cli._tune as cli_tune

    def bar(budget):
        class Bar:
            def close(self):
                pass

        def update(row):
            if row["generation"] == 1:
                raise KeyboardInterrupt

        return Bar(), update

    monkeypatch.setattr(cli_tune, "_progress_bar", bar)
    out = tmp_path / "t.json"
    argv = ["tune", "--starts", "ring8", "--objective-T", "2", "--T", "2", "--plants", "1", "--population", "4"]
    code = main(argv + ["--out", str(out), "--no-report"])  # the report's thread beside it: the SIGTERM test
    assert code == 130 and "best so far" in capsys.readouterr().err
    assert vfile.load(str(out)).raw["search"]["interrupted"] is True


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP"])
def test_a_terminated_tune_leaves_a_valid_v_file_and_its_history(tmp_path, sig):
    """tune as a job scheduler stops it: the signal once generations are on disk (the history CSV
    is written as they finish); it writes the best so far as on Ctrl-C and exits 128 + signal."""
    import signal
    import subprocess
    import sys
    import time

    out, history = tmp_path / "t.json", tmp_path / "t.history.csv"
    cmd = [sys.executable, "-m", "lyapopt_cli", "tune", "--starts", "ring8", "--objective-T", "2", "--T", "2"]
    cmd += ["--population", "4", "--plants", "1", "--budget-s", "300", "--out", str(out)]
    cmd += ["--no-report"] if sig == "SIGHUP" else []  # SIGTERM with the report's thread beside the search
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            if history.exists() and len(history.read_text().splitlines()) >= 4:  # header + 3 generations
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        proc.send_signal(getattr(signal, sig))
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 128 + getattr(signal, sig), err[-2000:]
    assert f"interrupted ({sig})" in err and "best so far" in err
    vf = vfile.load(str(out))
    rows = list(csv.DictReader(open(history)))
    assert vf.raw["search"]["interrupted"] is True and len(rows) >= 3
    assert vf.raw["search"]["best_objective"] == min(float(r["best"]) for r in rows)
    assert rows[0]["mode"] == "sampling" and rows[1]["mode"] == "continuous"  # both raced


@pytest.mark.parametrize(
    "flags, needle",
    [
        (["--budget-s", "0"], "--budget-s: must be in (0"),
        (["--budget-s", "nan"], "--budget-s"),
        (["--objective-T", "90"], "--objective-T: must be in [1, 60]"),
        (["--T", "0.5"], "--T: must be in [1, 600]"),
        (["--dt-ctrl", "0.003"], "--dt-ctrl"),
        (["--dt-ctrl", "1"], "--dt-ctrl: must be in [0.0001, 0.01]"),
        (["--kappa-max", "1"], "--kappa-max: must be in (1"),
        (["--chattering-weight", "-1"], "--chattering-weight: must be in [0"),
        (["--population", "2"], "--population: must be in [4, 1024]"),
        (["--realism-samples", "0"], "--realism-samples: must be in [1, 64]"),
        (["--plants", "0"], "--plants: must be in [1, 64]"),
        (["--tol-position", "0"], "--tol-position"),
        (["--starts", "ring33"], "--starts: unknown start set"),
        (["--statistic", "average"], "invalid choice"),
        (["--out", "/nonexistent/dir/t.json"], "--out"),
        (["--law", "pid"], "invalid choice"),
        (["--law", "astolfi", "--mode", "continuous"], "--mode: is the gradient law's; --law astolfi has no V"),
        (["--law", "graceful", "--init", "examples/tuned.json"], "--init: is the gradient law's"),
        (["--law", "aicardi", "--kappa-max", "10"], "--kappa-max: is the gradient law's"),
    ],
)
def test_bad_flags_are_rejected_with_one_line(flags, needle, capsys):
    code = main(["tune", *flags])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and err.count("\n") == 1


def test_lateral_space_keeps_the_measured_ratio_within_kappa_max():
    """Space(lateral=True): c = f (kappa_max l_min - 1) for f in [1e-3, 1], so the ratio of max to min
    V / ||x||^2 that ``measured_constraint`` finds on X stays within kappa_max, up to f = 1."""
    from lyapopt.candidates import LATERAL, QUADRATIC
    from lyapopt.domain import Box
    from lyapopt.optimize.regularity import measured_constraint

    def quadratic_part(params):
        return QUADRATIC.matrix({k: v for k, v in params.items() if k != "c"})

    space = Space(kappa_max=16.0, dt_ctrl=0.002, block=5, lateral=True)
    assert space.dim == 10 and space.family is LATERAL and space.names[-1] == "log_lateral_fraction"
    rng = np.random.default_rng(3)
    u = rng.uniform(size=(6, space.dim))
    u[:2, 9] = 1.0  # the largest c
    c = space.decode(space.from_unit(u), "continuous")
    lam = np.stack([c.v_params[f"l{i}"] for i in (1, 2, 3)], axis=1)
    np.testing.assert_allclose(c.v_params["c"][:2], 16.0 * lam[:2].min(axis=1) - 1.0, rtol=1e-12)
    box = Box.cube(1.0, 3)
    for i in range(len(u)):
        params = {k: v[i] for k, v in c.v_params.items()}
        m = measured_constraint(LATERAL, params, box, 16.0, per_axis=21)
        assert m["satisfied"], (i, m)
        # near 0, V / ||x||^2 is the Rayleigh quotient of H = P + c e2 e2^T (the Hessian / 2), whose
        # ratio the measurement includes; (1 + c) / l_min bounds it from above
        P = np.asarray(quadratic_part(params))
        h = np.linalg.eigvalsh(P + params["c"] * np.outer([0, 1, 0], [0, 1, 0]))
        assert h[-1] / h[0] * (1 - 1e-9) <= m["kappa"] <= (1 + params["c"]) / lam[i].min() * (1 + 1e-9)
    z0 = space.encode(gamma=2.5, k1=0.5, eps=0.37, lateral_fraction=0.1)
    assert space.decode(z0, "continuous").v_params["c"][0] == pytest.approx(0.1 * 15.0)


def test_evaluate_scores_a_lateral_point_with_its_c_and_refuses_a_family_that_would_drop_it():
    """A point of Space(lateral=True) is scored with the lateral V by default (the same values as
    family=LATERAL, not those of the quadratic part); naming a family whose parameters differ is
    an error, not a silent loss of c."""
    from lyapopt.candidates import LATERAL, QUADRATIC
    from lyapopt.errors import InputError

    space = Space(kappa_max=40.0, dt_ctrl=0.002, block=5, lateral=True)
    z = space.encode(gamma=30.0, k1=0.5, eps=1.5, lateral_fraction=0.8)
    configs = space.decode(z, "continuous")
    objective = Objective(starts=np.array([[0.5, 0.5, 1.5], [-0.4, 0.3, 0.0]]), horizon=4.0)
    inferred = evaluate(objective, configs, "continuous")
    named = evaluate(objective, configs, "continuous", family=LATERAL)
    np.testing.assert_array_equal(inferred.t_eff, named.t_eff)
    quadratic_part = configs._replace(v_params={k: v for k, v in configs.v_params.items() if k != "c"})
    assert not np.array_equal(evaluate(objective, quadratic_part, "continuous").t_eff, named.t_eff)
    with pytest.raises(InputError, match="not those of family quadratic"):
        evaluate(objective, configs, "continuous", family=QUADRATIC)


def test_a_warm_start_scores_its_own_point_first_and_never_ends_worse():
    """TuneOptions.init: the given point is the first candidate of the first generation, so the
    result is at most its objective, on a noisy robot too (the objective is deterministic)."""
    space = Space()
    noisy = field_robot(IDEAL)  # 30 ms, 1 mm pose noise, 20 Hz
    objective = Objective(starts=FOUR[:2], horizon=4.0, robots=(noisy,))
    z = space.encode(gamma=3.0, k1=0.6, eps=0.8)
    start = evaluate(objective, space.decode(z, "continuous"), "continuous").value[0]
    opts = TuneOptions(modes=("continuous",), population=4, max_generations=2, init=z, seed=3)
    result = tune(space, objective, opts)
    assert result.init_value == {Mode.CONTINUOUS: start} and result.value <= start
    with pytest.raises(InputError, match="the start point must be 9 finite numbers"):
        tune(space, objective, TuneOptions(modes=("continuous",), max_generations=1, init=z[:5]))


def test_a_configuration_scores_the_same_in_any_slot_of_the_population():
    """Issue 30: noise, plants and phases are keyed by (seed, plant, start), not by the slot: two
    configurations scored in either order, or one alone, get the same values, bit for bit, on
    noisy plants with a drawn motor phase; another seed gives other noise."""
    space = Space()
    robots = plant_family(field_robot(BURGER), 3, 0, 0.002)
    objective = Objective(starts=FOUR[:3], horizon=3.0, robots=robots, split_starts=True)
    z = np.stack([space.encode(gamma=3.0, k1=0.5, eps=1.0), space.encode(gamma=2.0, k1=0.7, eps=0.9)])
    ab = evaluate(objective, space.decode(z, "continuous"), "continuous")
    ba = evaluate(objective, space.decode(z[::-1], "continuous"), "continuous")
    b = evaluate(objective, space.decode(z[1:], "continuous"), "continuous")
    np.testing.assert_array_equal(ab.value, ba.value[::-1])
    np.testing.assert_array_equal(ab.final_error, ba.final_error[::-1])
    assert b.value[0] == ab.value[1]
    other = evaluate(dataclasses.replace(objective, seed=1), space.decode(z[1:], "continuous"), "continuous")
    assert not np.array_equal(other.final_error, b.final_error)


def test_init_reads_a_v_file_into_the_point_that_decodes_back_to_it(tmp_path):
    """--init: examples/tuned.json's V and gains encode to a point of the default (lateral) space
    whose decoding is the file again; a file of another family is refused in one line."""
    from lyapopt_cli._common import CLIError
    from lyapopt_cli._tune import _start_point, default_search

    space = default_search()[0]
    path = str(ROOT / "examples" / "tuned.json")
    vf = vfile.load(path)
    spec = file_spec(vf)
    z, stop = _start_point(path, space)
    assert stop == spec.stop and stop.margin == 0.002  # the file's rule, not tune's default
    back = space.decode(z, spec.mode.value)
    for k, v in vf.params.items():
        assert float(back.v_params[k][0]) == pytest.approx(float(np.asarray(v)), rel=1e-9, abs=1e-12), k
    assert float(back.gamma[0]) == pytest.approx(spec.gains.gamma, rel=1e-12)
    assert float(back.omega[0]) == pytest.approx(spec.gains.omega, rel=1e-9)
    with pytest.raises(CLIError, match="--init: .* must hold a lateral V"):
        _start_point(str(ROOT / "examples" / "tuned_quadratic.json"), space)


def test_the_command_line_and_objective_share_one_set_of_defaults():
    """``lyapopt tune``'s defaults are Objective's and Space's (lyapopt.defaults), not argparse's."""
    from lyapopt import defaults
    from lyapopt_cli import default_search

    space, objective, _ = default_search()
    bare = Objective(starts=objective.starts)
    for name in ("saturation", "heading_margin", "estimator_gain", "softening", "dt_ctrl", "horizon", "statistic"):
        assert getattr(objective, name) == getattr(bare, name), name
    assert (objective.heading_margin, objective.estimator_gain, objective.softening) == (0.5, 1.0, 0.01)
    assert space.kappa_max == Space(lateral=True).kappa_max == defaults.TUNE_KAPPA_MAX["lateral"] == 40.0
    assert Space().kappa_max == default_search("--family", "quadratic")[0].kappa_max == 16.0


def test_init_never_reports_a_best_objective_above_the_files_own(tmp_path, capsys):
    """Issue 30: ``tune --init examples/tuned.json`` on a noisy field with two plants: the file's
    own value on this objective is reported (search.init_objective, and a line), the best is at
    most it, and the written file keeps the file's stop rule (2 mm, not tune's 2.5 mm)."""
    out = tmp_path / "t.json"
    argv = ["tune", "--init", str(ROOT / "examples" / "tuned.json"), "--starts", "ring8", "--objective-T", "3"]
    argv += ["--T", "3", "--plants", "2", "--population", "4", "--mode", "continuous", "--budget-s", "1", "--no-report"]
    assert main(argv + ["--out", str(out)]) == 0
    text = capsys.readouterr().out
    search = vfile.load(str(out)).raw["search"]
    init = search["init_objective"]["continuous"]
    assert search["best_objective"] <= init and f"on this objective: {init:.4f} s (continuous)" in text
    assert file_spec(vfile.load(str(out))).stop.margin == 0.002
    assert "(--no-report)" in text and not (tmp_path / "t.report.json").exists() and (tmp_path / "t.history.csv").exists()


def test_the_report_table_fits_100_columns_and_shows_each_rows_numbers():
    """tune's table on stdout (the shipped report's rows): within 100 columns, one line per row,
    each row's converged / starts, median t_conv and ratio as its JSON has them."""
    from lyapopt_cli._tune_report import report_table

    rows = json.load(open("examples/tuned.report.json"))["rows"]
    lines = report_table(rows).splitlines()
    assert max(len(line) for line in lines) <= 100 and len(lines) == len(rows) + 2
    for row, line in zip(rows, lines[2:]):
        cells = line.split()
        assert f"{row['converged']}/{row['starts']}" in cells
        median = row["median_t_conv"]
        assert ("-" if median is None else f"{median:.2f}") in cells

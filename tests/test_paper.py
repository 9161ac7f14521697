"""The measures and judgement rules of the published experiments (studies/paper.py,
studies/observations.py, docs/paper.md): closed forms, and each rule shown to fail."""

from __future__ import annotations

import copy
import dataclasses
import math
import os

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from studies import docblocks, paper
from studies import observations as obs


def quadratic(params, x):
    return x @ params["P"] @ x


P = np.array([[2.0, 0.3, -0.2], [0.3, 0.5, 0.1], [-0.2, 0.1, 1.2]])
X0 = np.array([-0.5, -0.5, 0.3])


def test_gradient_flow_of_a_quadratic_is_the_matrix_exponential():
    gamma, t_end = 0.05, 40.0
    t, x = paper.gradient_flow(quadratic, {"P": P}, X0, t_end, 400, gamma=gamma)
    assert t.shape == (401,) and x.shape == (401, 3) and np.all(x[0] == X0)
    for i in (1, 100, 400):
        exact = scipy.linalg.expm(-2 * gamma * P * t[i]) @ X0
        np.testing.assert_allclose(x[i], exact, atol=1e-11)


def test_gradient_flow_converges_at_fourth_order():
    exact = scipy.linalg.expm(-2 * P * 2.0) @ X0
    errors = [np.abs(paper.gradient_flow(quadratic, {"P": P}, X0, 2.0, n)[1][-1] - exact).max() for n in (40, 80)]
    assert 3.8 < math.log2(errors[0] / errors[1]) < 4.4, errors


def test_gradient_flow_rejects_bad_steps():
    with pytest.raises(Exception, match="steps"):
        paper.gradient_flow(quadratic, {"P": P}, X0, 1.0, 0)


T = np.arange(0, 20.0 + 1e-9, 0.01)  # 100 samples per period of 1 s


def test_period_mean_removes_an_oscillation_of_the_period_and_keeps_a_linear_trend():
    y = 0.3 + 0.2 * T + 0.7 * np.sin(2 * np.pi * T) + 0.1 * np.cos(4 * np.pi * T)
    tm, mean = paper.period_mean(T, y, 1.0)
    assert len(tm) == len(T) - 100
    np.testing.assert_allclose(mean, 0.3 + 0.2 * tm, atol=1e-12)


def test_period_mean_needs_an_even_whole_number_of_samples():
    with pytest.raises(Exception, match="even"):
        paper.period_mean(T, T, 0.995)
    with pytest.raises(Exception, match="uniform"):
        paper.period_mean(T**2, T, 1.0)


def test_a_sideways_zigzag_of_amplitude_a_measures_a():
    xy = np.stack([0.02 * T, 0.013 * np.sin(2 * np.pi * T)], axis=1)
    assert paper.lateral_excursion(T, xy, 1.0) == pytest.approx(0.013, rel=1e-9)
    # only the initial stage counts: the amplitude grows after t = 5 s
    grow = np.stack([0.02 * T, np.where(T > 5.5, 0.05, 0.013) * np.sin(2 * np.pi * T)], axis=1)
    assert paper.lateral_excursion(T, grow, 1.0, t_end=5.0) == pytest.approx(0.013, rel=1e-9)
    assert paper.lateral_excursion(T, grow, 1.0) > 0.04


def test_a_back_and_forth_along_the_path_is_no_zigzag():
    xy = np.stack([0.02 * T + 0.03 * np.sin(2 * np.pi * T), np.zeros_like(T)], axis=1)
    assert paper.lateral_excursion(T, xy, 1.0) < 1e-12
    assert paper.excursion(T, xy, 1.0) == pytest.approx(0.03, rel=1e-9)


def test_length_over_chord():
    s = np.linspace(0, 1, 1001)
    assert paper.length_over_chord(np.stack([s, s], axis=1)) == pytest.approx(1.0)
    assert paper.length_over_chord(np.array([[0, 0], [0, 0.3], [0.4, 0.3]])) == pytest.approx(0.7 / 0.5)
    a = np.linspace(0, np.pi, 20001)
    assert paper.length_over_chord(np.stack([np.cos(a), np.sin(a)], axis=1)) == pytest.approx(np.pi / 2, rel=1e-6)


R0 = math.hypot(0.5, 0.5)


def test_a_straight_path_along_pi_over_4_is_on_the_line():
    s = np.linspace(1, 0, 500)[:, None]
    assert paper.off_line(s * np.array([[-0.5, -0.5]]), R0) < 1e-15


def test_off_line_counts_only_the_last_two_thirds_of_the_distance():
    s = np.linspace(1, 0, 500)[:, None]
    parallel = s * np.array([[-0.5, -0.5]]) + np.array([[-0.03, 0.03]])  # 0.03 * sqrt(2) off
    assert paper.off_line(parallel, R0) == pytest.approx(0.03 * math.sqrt(2))
    # off the line early (a bulge of 0.2 m in the first third), on it from there on
    bulge = s * np.array([[-0.5, -0.5]]) + np.where(s > 0.7, 0.2 * np.sin(np.pi * (1 - s) / 0.3), 0.0) * np.array(
        [[-1, 1]]
    ) / math.sqrt(2)
    assert paper.off_line(bulge, R0) < 1e-12
    assert paper.off_line(bulge, R0, fraction=1.0) == pytest.approx(0.2, rel=1e-3)
    assert paper.off_line(np.array([[-0.5, -0.5], [-0.45, -0.45]]), R0) == math.inf


def test_settle_time():
    y = np.exp(-T)
    assert paper.settle_time(T, y, 0.1) == pytest.approx(math.log(10), abs=0.01)
    assert paper.settle_time(T, np.full_like(T, 0.05), 0.1) == 0.0
    assert paper.settle_time(T, np.where(T > 19.995, 1.0, 0.0), 0.1) == math.inf
    # leaving the band again resets the settling
    assert paper.settle_time(T, np.where((T > 3) & (T < 4), 1.0, y), 0.1) == pytest.approx(4.0, abs=0.011)


# -- the judgement rules -------------------------------------------------------------------


def _run(**kw):
    base = {
        "t_conv": 50.0, "chattering": 0.2, "max_u1": 0.22, "max_u2": 2.84, "raw_max_u1": 0.5,
        "raw_max_u2": 5.0, "curvature": 1.05, "off_line": 0.3, "off_line_raw": 0.3, "t_x1": 5.0,
        "t_x2": 40.0, "zigzag": 0.01,
    }  # fmt: skip
    return base | kw


def all_hold():
    """Runs on which every published observation holds."""
    return {
        "P1/sampling": _run(t_conv=50.0, curvature=1.3, chattering=0.2, zigzag=0.03),
        "P1/continuous": _run(t_conv=100.0, curvature=1.05, off_line=0.01, chattering=0.1, zigzag=0.03),
        "P2/sampling": _run(t_conv=60.0, chattering=0.3),
        "P2/continuous": _run(t_conv=150.0, chattering=0.2),
        "P3/sampling": _run(t_conv=60.0, t_x1=5.0, t_x2=40.0),
        "P3/continuous": _run(t_conv=40.0, t_x1=5.0, t_x2=30.0),
        "P4/sampling": _run(t_conv=150.0, t_x1=3.0, t_x2=100.0),
        "P4/continuous": _run(t_conv=120.0, t_x1=6.0, t_x2=90.0),
    }


BOUNDS = (0.22, 2.84)


def holds(runs):
    return {obs.observation_id(r): r["holds"] for r in obs.judge(runs, BOUNDS, "test")}


def test_every_observation_holds_on_runs_made_for_it():
    assert set(holds(all_hold()).values()) == {True}
    assert [r["id"] for r in obs.judge(all_hold(), BOUNDS, "ideal")][1] == "P1.sampling_faster@ideal"


# one change per observation that makes it, and only it, fail
BREAKS = {
    "all_converge": ("P3/sampling", "t_conv", math.inf),
    "P1.sampling_faster": ("P1/continuous", "t_conv", 52.0),
    "P1.sampling_more_curved": ("P1/continuous", "curvature", 1.29),
    "P1.continuous_along_diagonal": ("P1/continuous", "off_line", 0.06),
    "P2.more_chattering": ("P2/continuous", "chattering", 0.104),
    "P2.slower": ("P2/continuous", "t_conv", 115.0),  # +15 % against +20 % in sampling mode
    "P3.x1_then_x2": ("P3/continuous", "t_x2", 9.0),
    "P4.x1_then_x2": ("P4/sampling", "t_x1", 60.0),
    "P3.sampling_slower": ("P3/continuous", "t_conv", 58.0),
    "P4.sampling_slower": ("P4/continuous", "t_conv", 143.0),
    "inputs_within_bounds": ("P4/continuous", "max_u2", 2.8401),
    "less_zigzag_with_valpha": ("P4/sampling", "zigzag", 0.029),
}


def test_every_observation_has_a_break():
    assert set(BREAKS) == {oid for oid, _, _ in obs.OBSERVATIONS}


@pytest.mark.parametrize("oid", sorted(BREAKS))
def test_each_rule_can_fail(oid):
    runs = copy.deepcopy(all_hold())
    key, field, value = BREAKS[oid]
    runs[key][field] = value
    result = holds(runs)
    assert result[oid] is False
    assert {k for k, v in result.items() if v is not True} == {oid}


def test_neither_run_converging_decides_nothing():
    runs = copy.deepcopy(all_hold())
    runs["P1/continuous"]["t_conv"] = runs["P2/continuous"]["t_conv"] = math.inf
    result = holds(runs)
    assert result["all_converge"] is False
    assert result["P2.slower"] is None
    assert result["P1.sampling_faster"] is True  # sampling converges, continuous does not
    runs["P3/sampling"]["t_conv"] = runs["P3/continuous"]["t_conv"] = math.inf
    assert holds(runs)["P3.sampling_slower"] is None


def test_p2_not_converging_where_p1_does_is_a_lengthening():
    runs = copy.deepcopy(all_hold())
    runs["P2/continuous"]["t_conv"] = math.inf
    assert holds(runs)["P2.slower"] is True
    runs["P1/continuous"]["t_conv"], runs["P2/continuous"]["t_conv"] = math.inf, 200.0
    assert holds(runs)["P2.slower"] is False


def test_judge_needs_all_eight_runs():
    runs = all_hold()
    del runs["P4/continuous"]
    with pytest.raises(KeyError, match="P4/continuous"):
        obs.judge(runs, BOUNDS, "x")


def test_clearly_more_and_all_of():
    assert obs.clearly_more(1.06, 1.0) and not obs.clearly_more(1.04, 1.0)
    assert obs.clearly_more(math.inf, 1e6) and obs.clearly_more(math.inf, math.inf) is None
    assert obs.all_of([True, None]) is None and obs.all_of([None, False]) is False and obs.all_of([True]) is True


def test_over_seeds_and_restorers():
    base = obs.judge(all_hold(), BOUNDS, "burger")
    broken = copy.deepcopy(all_hold())
    broken["P1/continuous"]["off_line"] = 0.2
    bad = obs.judge(broken, BOUNDS, "burger")
    seeds = obs.over_seeds([base, bad])
    i = [obs.observation_id(r) for r in seeds].index("P1.continuous_along_diagonal")
    assert seeds[i]["holds"] is False and seeds[i]["measured"]["holds"] == [True, False]
    assert all(r["holds"] for j, r in enumerate(seeds) if j != i)
    assert obs.restorers(bad, {"a": bad, "b": base, "c": base}) == {"P1.continuous_along_diagonal": ["b", "c"]}
    assert obs.restorers(base, {"a": bad}) == {}
    with pytest.raises(ValueError, match="not of the same"):
        obs.over_seeds([base, base[::-1]])


# -- the pieces that run the simulator -----------------------------------------------------


def test_simulate_experiments_runs_each_preset_from_the_published_start():
    from controllers.profiles import IDEAL

    runs = paper.simulate_experiments(IDEAL, dt_ctrl=0.002, horizon=3.0)
    assert sorted(runs) == sorted(f"{p}/{m}" for p in ("P1", "P2", "P3", "P4") for m in obs.MODES)
    for run in runs.values():
        x = run["trajectory"]["x"]
        assert x.shape == (300, 3) and np.all(x[0] == (-0.5, -0.5, 0.0))
        assert np.all(np.abs(run["trajectory"]["u"]).max(axis=0) <= np.array(BOUNDS) * (1 + 1e-12))
    # P1 and P2 differ only by their gains: the same start, different oscillations
    assert not np.allclose(runs["P1/sampling"]["trajectory"]["x"], runs["P2/sampling"]["trajectory"]["x"])
    m = paper.measures_of(runs, horizon=3.0)["P3/continuous"]
    assert m["t_conv"] == math.inf and m["raw_max_u1"] > BOUNDS[0]
    assert 1.0 <= m["curvature"] < 10 and m["zigzag"] > 0


def _pair_runs(settings_kw, horizon=1.0):
    """P1 and P2 (one batch) on the ROS 2 Burger, the controller saturating to the box."""
    from controllers.presets import get_preset
    from controllers.profiles import IDEAL
    from controllers.settings import Settings
    from lyapopt.candidates import VALPHA
    from lyapopt.stoprule import IMMEDIATE

    presets = [get_preset(n) for n in ("P1", "P2")]
    kw = dict(dt_ctrl=5e-4, horizon=horizon, tol_position=0.005, tol_heading=0.05, stop=IMMEDIATE, block=20,
              log=True, controller_profile=IDEAL) | settings_kw  # fmt: skip
    gains = type(presets[0].gains())(*(np.array(g) for g in zip(*(q.gains() for q in presets))))
    args = dict(V=VALPHA.V, v_params={"alpha": np.array([1.0, 1.0])}, gains=gains)
    return Settings(**kw), np.array([q.x0 for q in presets]), args


@pytest.mark.parametrize("mode", obs.MODES)
def test_simulate_observed_without_its_effects_is_the_simulators_loop(mode):
    from controllers.profiles import BURGER
    from controllers.simulator import simulate

    settings, x0, args = _pair_runs({"mode": mode, "robot": BURGER.replace(motor_phase=0.0035)})
    m, tr = simulate(settings, x0, **args)
    m2, tr2 = paper.simulate_observed(settings, x0, **args)
    # the same loop up to rounding (the simulator shards the batch: another compiled program)
    for name in ("x", "u_raw", "u", "u_published"):
        np.testing.assert_allclose(np.asarray(getattr(tr, name)), tr2[name], rtol=0, atol=1e-13, err_msg=name)
    for name in ("t_conv", "t_stop", "max_u1", "max_u2", "final_error", "saturated_fraction", "chattering"):
        np.testing.assert_allclose(np.asarray(getattr(m, name)), m2[name], rtol=1e-12, err_msg=name)


@pytest.mark.filterwarnings("ignore::controllers.settings.RoundedToPeriod")
def test_a_jitter_within_one_update_is_the_fixed_latency_it_rounds_to():
    from controllers.profiles import BURGER
    from controllers.simulator import simulate

    # every delay in [10.05, 10.45] ms: each command acts from the 21st update after it, as at 10.5 ms
    settings, x0, args = _pair_runs({"mode": "continuous", "robot": BURGER.replace(command_latency=0.0105)})
    _, tr = simulate(settings, x0, **args)
    jittered = dataclasses.replace(settings, robot=BURGER.replace(command_latency=0.01025))
    _, tr2 = paper.simulate_observed(jittered, x0, jitter=0.0002, **args)
    np.testing.assert_allclose(np.asarray(tr.x), tr2["x"], rtol=0, atol=1e-13)
    assert paper.jitter_slots(0.02, 0.01, 5e-4) == 102  # (L + 3 J) / h + 2
    with pytest.raises(Exception, match="jitter"):
        paper.simulate_observed(settings, x0, jitter=0.02, **args)


def test_a_marker_ahead_of_the_axle_is_what_the_controller_sees_and_the_log_holds():
    from controllers.profiles import BURGER

    settings, x0, args = _pair_runs({"mode": "sampling", "robot": BURGER}, horizon=0.5)
    _, tr = paper.simulate_observed(settings, x0, marker=0.04, **args)
    _, axle = paper.simulate_observed(settings, x0, marker=1e-300, **args)
    np.testing.assert_allclose(tr["x"][:, 0], x0 + np.array([0.04, 0.0, 0.0]), atol=1e-15)
    # the law evaluated at another pose: another command, and the logged x is the marker's
    assert not np.allclose(tr["u_raw"], axle["u_raw"])
    x = axle["x"][:, -1]
    assert np.all(np.abs(np.hypot(tr["x"][:, -1, 0] - x[:, 0], tr["x"][:, -1, 1] - x[:, 1]) - 0.04) < 0.01)


def test_the_restart_rule_refreshes_every_whole_number_of_updates_past_eps():
    import jax

    from controllers.controller import Controller, GradientLaw, LawParams, update
    from controllers.controller import init as controller_init
    from controllers.presets import get_preset
    from controllers.profiles import IDEAL
    from lyapopt.candidates import VALPHA

    p = get_preset("P1")
    gains = type(p.gains())(*(jnp.array([g]) for g in p.gains()))
    params = LawParams({"alpha": jnp.array([1.0])}, gains)
    pose = jnp.array([[-0.5], [-0.5], [0.0]])
    h = 5e-4

    def refresh_updates(restart):
        ctrl = Controller(law=GradientLaw(VALPHA.V), profile=IDEAL, period=h, sampling_restart=restart)

        def one(state, k):
            state, _ = update(ctrl, params, state, pose, k * h, jnp.array(True))
            return state, state.period[0]

        _, held = jax.lax.scan(one, controller_init(ctrl, pose), jnp.arange(6100))
        held = np.asarray(held)
        return np.flatnonzero(np.diff(held) != 0) + 1  # the updates at which a(x) was refreshed

    assert Controller(law=GradientLaw(VALPHA.V)).sampling_restart is None  # the default: the grid j eps
    grid = refresh_updates(None)
    assert list(grid) == [2000, 4000, 6000]
    assert list(refresh_updates(0.0)) == list(grid)  # on time: t - t_refresh >= eps at 2000 updates exactly
    assert list(refresh_updates(h / 2)) == [2001, 4002, 6003]  # half an update late: one update per period


def test_the_law_multiplies_sign_a12_by_a_zero_amplitude_where_a12_is_zero():
    """sign(0) appears once, in the amplitude of u_1's oscillation, which is 0 where a_12 = 0:
    any convention for sign(0) (0, +1 or -1) gives the same command."""
    from controllers.laws import GradientGains, oscillation_amplitudes

    gains = GradientGains(0.05, 0.5, 8.0, 2 * math.pi)
    a = jnp.array([0.01, -0.2, 0.0])
    amp = np.asarray(oscillation_amplitudes(a, gains))
    assert np.all(amp == 0.0)
    assert np.asarray(oscillation_amplitudes(a.at[2].set(1e-300), gains))[0] > 0


def test_plot_experiment_writes_a_small_png(tmp_path):
    from controllers.plots import plot_experiment
    from controllers.profiles import IDEAL

    x = np.stack([-0.5 * np.exp(-T / 5), -0.5 * np.exp(-T / 10), 0.2 * np.sin(2 * np.pi * T)], axis=1)
    column = {"label": "a", "t": T, "x": x, "u": np.stack([np.sin(T), np.cos(T)], 1), "V": (x**2).sum(1), "t_conv": 15.0}
    flow = {"t": T, "x": x, "V": (x**2).sum(1), "label": "flow"}
    path = tmp_path / "f.png"
    plot_experiment(str(path), "title", [column, column | {"t_conv": math.inf}], flow, IDEAL)
    assert 1000 < path.stat().st_size < 300_000


# -- the documentation quotes the record -------------------------------------------------

def _read(page: str) -> str:
    with open(os.path.join(docblocks.ROOT, page), encoding="utf-8") as fh:
        return fh.read()


def test_docblocks_replace_round_trips():
    doc = f"a\n{docblocks.marker('x')}\nold\n{docblocks.marker('x', True)}\nb\n"
    new = docblocks.replace(doc, "x", "| 1 |\n")
    assert docblocks.current(new, "x") == "| 1 |\n" and new.startswith("a\n") and new.endswith("b\n")
    with pytest.raises(ValueError, match="<!-- y:begin -->"):
        docblocks.current(doc, "y")


def test_the_figures_are_committed_and_small():
    import subprocess

    record = docblocks.load_record()
    assert record["figures"] == [f"docs/figures/experiment{i}.png" for i in (1, 2, 3, 4)]
    try:
        tracked = subprocess.run(
            ["git", "ls-files", "docs/figures"], cwd=docblocks.ROOT, capture_output=True, check=True, text=True
        ).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    assert sorted(tracked) == record["figures"], "the figures must be committed (.gitignore ignores *.png elsewhere)"
    for path in record["figures"]:
        size = os.path.getsize(os.path.join(docblocks.ROOT, path))
        assert 10_000 < size < 300_000, (path, size)
        assert path in _read("docs/paper.md")


# -- the ROS 2 Burger: the record's "ros2" section and its tables ---------------------------


def _ros2():
    return docblocks.load_record()["ros2"]


def test_the_former_model_keeps_its_name_in_the_record_and_the_ros2_burger_runs_at_every_phase():
    from controllers.profiles import BURGER, BURGER_CLAMP, IDEAL

    record = docblocks.load_record()
    # the record's burger is the former model (studies.docblocks and docs/results.md read that name)
    assert record["plants"]["burger"]["profile"] | {"name": "burger-clamp"} == BURGER_CLAMP.to_json()
    ros2 = record["ros2"]
    assert ros2["phases"] == [0.0, 0.005, 0.01, 0.015]
    assert ros2["controller_profile"] == IDEAL.replace(name="box").to_json()  # the published node: the box only
    base = ros2["variants"][paper.ROS2]
    assert base["phases"] == ros2["phases"] and base["controller_profile"] == ros2["controller_profile"]
    for p in base["per_phase"]:
        assert p["profile"] == BURGER.replace(name=p["plant"], motor_phase=p["phase"]).to_json()
        assert record["plants"][p["plant"]]["observations"] == p["observations"]  # a row of the plants table
    for name, v in ros2["variants"].items():
        assert [p["phase"] for p in v["per_phase"]] == v["phases"], name
        for i, n in enumerate(v["held"]):
            assert n == sum(p["observations"][i]["holds"] is True for p in v["per_phase"]), (name, i)
    nothing = ros2["variants"][f"{paper.ROS2}, no firmware effect"]["per_phase"][0]["profile"]
    assert nothing | {"name": "burger-clamp"} == BURGER_CLAMP.to_json()  # burger-clamp with the box controller


def _rows(block: str) -> dict[str, list[str]]:
    """A generated table of docs/paper.md: first cell (unquoted) -> the cells."""
    rows = {}
    for line in docblocks.current(_read("docs/paper.md"), block).splitlines()[2:]:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows[cells[0].strip("`*")] = cells
    return rows


def test_the_ros2_column_of_docs_paper_is_the_records_by_observation():
    from studies.observations import verdict

    record = docblocks.load_record()
    base = record["ros2"]["variants"][paper.ROS2]
    first = {obs.observation_id(r): r for r in base["per_phase"][0]["observations"]}
    former = {obs.observation_id(r): r for r in record["plants"]["burger"]["observations"]}
    rows = _rows("reproduce_paper:ros2_observations")
    assert set(first) < set(rows) and len(first) == 12
    for i, oid in enumerate(first):
        cells = rows[oid]
        assert cells[3] == f"**{verdict(former[oid]['holds'])}**", oid
        assert cells[4] == f"**{verdict(first[oid]['holds'])}**: {docblocks.FORMATS[oid](first[oid]['measured'])}", oid
        assert cells[5].endswith(f"(**{base['held'][i]} of {len(base['phases'])}**)"), oid
    every = sum(n == len(base["phases"]) for n in base["held"])
    assert rows["hold"][5].startswith(f"**{every}** at every phase")
    assert rows["hold"][3] == f"**{sum(r['holds'] is True for r in former.values())}**"


@pytest.mark.parametrize("name", list(paper.BLOCKS))
def test_each_ros2_table_of_docs_paper_is_the_records(name):
    assert docblocks.current(_read("docs/paper.md"), name) == paper.BLOCKS[name](docblocks.load_record()), (
        f"docs/paper.md's {name} table is stale: run python -m studies.paper --write"
    )


def test_the_refused_goals_are_counted_at_the_motor_loops_ticks_up_to_the_stop():
    ros2 = _ros2()
    assert list(ros2["refused"]) == [f"{1e3 * p:g} ms" for p in ros2["phases"]]
    for phase, modes in ros2["refused"].items():
        for mode, r in modes.items():
            assert r["goals"] == 2 * r["ticks"] and r["refused"] == pytest.approx(r["share"] * r["goals"]), (phase, mode)
            assert r["share"] == pytest.approx((r["share_right"] + r["share_left"]) / 2)
            t_stop = docblocks._num(r["t_stop"])
            if math.isfinite(t_stop):  # one tick per 20 ms before the stop
                assert abs(r["ticks"] - t_stop / 0.02) <= 1, (phase, mode)
        assert 0 < modes["sampling"]["share"] < 1


def test_the_changes_are_the_observations_whose_verdict_differs_from_the_former_models():
    record = docblocks.load_record()
    ros2 = record["ros2"]
    former = record["plants"]["burger"]["observations"]
    base = ros2["variants"][paper.ROS2]
    changed = [
        obs.observation_id(f) for f, r in zip(former, base["observations"])
        if any(h != f["holds"] for h in r["measured"]["holds"])
    ]  # fmt: skip
    assert list(ros2["changes"]) == changed
    for oid, c in ros2["changes"].items():
        i = [obs.observation_id(f) for f in former].index(oid)
        for name in c["back_with"]:
            assert all(h == c["burger-clamp"] for h in ros2["variants"][name]["observations"][i]["measured"]["holds"])


def test_the_restart_on_time_is_the_grid_and_the_firmware_free_plant_is_burger_clamp_with_the_box():
    record = docblocks.load_record()
    variants = record["ros2"]["variants"]
    base = variants[paper.ROS2]
    on_time = variants[f"{paper.ROS2}, sampling restart on time"]
    assert on_time["options"] == {"sampling_restart": 0.0}
    for a, b in zip(base["per_phase"], on_time["per_phase"]):
        assert a["phase"] == b["phase"] and a["measures"] == b["measures"]  # every 2000 updates: the grid j eps
    # the ROS 2 Burger without its motor loop, refusal and body constraint, saturating to the box:
    # the former model's twelve verdicts (the controller's own saturation changes none)
    nothing = variants[f"{paper.ROS2}, no firmware effect"]["per_phase"][0]["observations"]
    assert [r["holds"] for r in nothing] == [r["holds"] for r in record["plants"]["burger"]["observations"]]
    assert record["restored_by"][paper.ROS2]["P4.x1_then_x2"] == [
        f"{paper.ROS2}, no motor loop, no refusal", f"{paper.ROS2}, no firmware effect",
    ]  # fmt: skip

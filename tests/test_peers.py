"""The peers tuned as the gradient law is (controllers/tune/peers.py, docs/tune.md "Peers"): their
spaces, their objective (the same runs as the report's baselines), and ``lyapopt tune --law``."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from controllers.laws import LAWS, AstolfiGains
from controllers.profiles import BURGER
from controllers.simulator import simulate
from controllers.spec import load_peer
from controllers.starts import ring8
from controllers.tune import Objective, TuneOptions, tune
from controllers.tune.objective import field_robot
from controllers.tune.peers import PEER_SPACES, peer_space
from controllers.tune.report import baseline_row, peer_document
from lyapopt.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("law", sorted(PEER_SPACES))
def test_a_peer_space_decodes_what_it_encodes_and_keeps_the_laws_order(law):
    space = peer_space(law)
    default = LAWS[law].default_gains
    got = space.decode(space.default_point()).gains
    np.testing.assert_allclose([float(a[0]) for a in got], list(default), rtol=1e-12)
    u = np.random.default_rng(0).uniform(size=(256, space.dim))
    g = space.decode(space.from_unit(u)).gains
    if law == "astolfi":  # k_alpha > k_rho > 0 > k_beta everywhere in the box
        assert np.all(g.k_alpha > g.k_rho) and np.all(g.k_rho > 0) and np.all(g.k_beta < 0)
    if law == "graceful":
        assert np.all(g.v_min <= g.v_max)
    assert all(np.all(np.isfinite(a)) and np.all(a != 0) for a in g)


def test_the_graceful_final_rotation_starts_where_the_stop_rule_can_end_it():
    """tune's graceful space keeps rotate_radius within 5 % to 95 % of the stop radius: the
    tolerance less the stop rule's margin (5 - 2.5 mm by default), the tolerance itself under the
    published immediate rule. Begun outside it, the law turns in place for ever without noise."""
    from controllers.tune.peers import stop_radius
    from lyapopt.stoprule import IMMEDIATE, StopRule

    assert stop_radius(0.005, StopRule()) == pytest.approx(0.0025, abs=1e-15)
    assert stop_radius(0.005, IMMEDIATE) == 0.005
    space = peer_space("graceful", stop_radius=stop_radius(0.005, StopRule()))
    lo, hi = next((lo, hi) for n, lo, hi in space.ranges if n == "rotate_radius")
    assert (lo, hi) == pytest.approx((0.05 * 0.0025, 0.95 * 0.0025), rel=1e-12)
    g = space.decode(space.from_unit(np.random.default_rng(1).uniform(size=(64, space.dim)))).gains
    assert np.all(g.rotate_radius < 0.0025)
    assert LAWS["graceful"].default_gains.rotate_radius < 0.0025


def test_an_unknown_peer_is_refused_by_name():
    with pytest.raises(InputError, match="must be one of astolfi, aicardi, graceful, got 'pid'"):
        peer_space("pid")


def test_a_peers_objective_runs_what_the_reports_baseline_runs():
    """The default Astolfi gains scored as a peer configuration run what the report's baseline
    runs (the same simulation, bit for bit), so that tuned and fixed gains meet the same objective.
    On the Burger without noise every run stalls a few mm out: its driver truncates u_1 = k_rho rho
    to zero below 0.01 m/s (3.3 mm at k_rho = 3) while the heading is still off."""
    objective = Objective(starts=ring8(), horizon=20.0, robots=(BURGER,))
    space = peer_space("astolfi")
    ev = space.evaluate(objective, space.decode(space.encode(AstolfiGains(3.0, 8.0, -1.5))), "sampling", 20.0)
    settings = dataclasses.replace(objective.settings("sampling", BURGER, 20.0), controller="astolfi")
    m, _ = simulate(settings, objective.starts, gains=AstolfiGains(3.0, 8.0, -1.5))
    for key in ("t_conv", "final_error", "final_heading", "chattering"):
        np.testing.assert_array_equal(getattr(ev, key)[0], np.asarray(getattr(m, key)), err_msg=key)
    assert np.all(np.isinf(m.t_conv)) and np.all((m.final_error > 0.003) & (m.final_error < 0.0034))
    row = baseline_row("astolfi (3, 8, -1.5)", "profile", objective, 20.0)
    assert row["converged"] == 0 and row["starts"] == 8


def test_tuning_a_peer_improves_on_its_default_gains_and_writes_its_file(tmp_path):
    objective = Objective(starts=ring8(), horizon=15.0, robots=(field_robot(BURGER),))
    space = peer_space("aicardi")
    start = space.evaluate(objective, space.decode(space.default_point()), "sampling").value[0]
    opts = TuneOptions(budget_s=600, modes=("sampling",), max_generations=3, population=8, init=space.default_point())
    result = tune(space, objective, opts)
    assert result.generations == 3
    assert result.init_value[result.mode] == start  # the default gains, the first candidate
    assert result.value < start
    doc = peer_document(result, space, objective, ["lyapopt", "tune", "--law", "aicardi"], {"seed": 0})
    c = doc["controller"]
    assert c["law"] == "aicardi" and {"g", "k", "h"} <= set(c) and c["period"] == objective.dt_ctrl
    path = tmp_path / "aicardi.json"
    path.write_text(json.dumps(doc))
    spec = load_peer(str(path))  # the one reader: what the node and the law table run
    assert spec.law == "aicardi" and spec.stop == objective.stop and spec.robot == objective.profile
    again = space.evaluate(objective, space.decode(space.encode(spec.gains)), "sampling")
    assert again.value[0] == pytest.approx(result.value, rel=1e-9)


def test_the_law_tables_tuned_graceful_row_is_its_file_rerun():
    """benchmarks/records/law_table.json's row "graceful (tuned)" from ring32: its gains are
    examples/peers/graceful.json's, and its first seed's runs give the record's converged count
    for that seed (re-simulated here as benchmarks/law_table.py simulates it)."""
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from law_table import peer_figures

    from controllers.evaluation import plant_profile
    from controllers.spec import file_spec
    from controllers.starts import ring32
    from lyapopt import vfile

    record = json.load(open(ROOT / "benchmarks" / "records" / "law_table.json"))
    row = next(r for r in record["rows"] if r["law"] == "graceful (tuned)" and r["starts"] == "ring32")
    gains = load_peer(str(ROOT / "examples" / "peers" / "graceful.json")).gains
    assert row["gains"] == gains._asdict()
    vf = vfile.load(str(ROOT / record["V"]))
    (first,) = peer_figures("graceful", gains, file_spec(vf), plant_profile(vf, field=True), ring32(), (0,), record["horizon"])
    assert first["summary"]["converged"] == row["per_seed_converged"][0]

"""Your robot, not ours (docs/tune.md, "Tune for your robot"; benchmarks/your_robot.py): the
page's table is the record's rendering; the record holds the issue's bar (the file tuned for the
identified robot faster at the median and no worse at the worst than the shipped file, on the
hidden robot in the field over 4 seeds; every plant of its search centred on the fitted values);
identify of the kept recording gives the kept profile; a run of the kept file reproduces the
record's first seed."""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import your_robot  # noqa: E402

RECORD = json.loads((ROOT / "benchmarks" / "records" / "your_robot.json").read_text())
FOLDER = ROOT / "benchmarks" / "records" / "your_robot"
BEST = "cvar"  # the tune docs/tune.md recommends (tune's default statistic)


def test_the_page_table_is_the_records_rendering():
    page = (ROOT / "docs" / "tune.md").read_text()
    start, end = page.index(your_robot.BEGIN), page.index(your_robot.END) + len(your_robot.END)
    assert page[start:end] == your_robot.render(RECORD)


def test_the_files_tuned_for_the_robot_against_the_shipped_file_on_it():
    """The record's findings (docs/tune.md, "Tune for your robot"): on the hidden robot the shipped
    file loses starts; every tuned file predicts with the fitted profile and loses fewer; the cvar
    tune (tune's default, the recipe's) converges from every start on every seed, every stop
    inside, at a slower median (the issue's bar is met at the worst, not at the median); the tunes
    under the mean are faster than the shipped file at the median and lose one or two of 128."""
    ev = RECORD["evaluate"]
    shipped = ev["shipped"]
    assert shipped["controller_profile"] == "burger" and shipped["pooled"]["converged"] < shipped["pooled"]["runs"]
    for name in RECORD["tune"]:
        tuned = ev[name]
        assert len(tuned["seeds"]) >= 4 and tuned["seeds"] == shipped["seeds"], name
        assert tuned["controller_profile"] == "burger+fitted", name
        assert tuned["pooled"]["converged"] > shipped["pooled"]["converged"], name
    best = ev[BEST]
    assert best["pooled"]["converged"] == best["pooled"]["runs"] and best["pooled"]["stops_inside"] == 1.0
    assert best["pooled"]["worst_t_conv"] is not None and best["spread"]["worst_t_conv"]["mean"] is not None
    median = {name: ev[name]["spread"]["median_t_conv"]["mean"] for name in ev}
    assert median[BEST] > median["shipped"]  # the price of the tail, measured, not hidden
    assert median["mean"] < median["shipped"] and median["cvar then mean"] < median["shipped"]
    # every start under every plant, resumed from the cvar file: no better point, the cvar file again
    again = ev["cvar then mean, every start"]
    assert again["per_seed"] == ev["cvar"]["per_seed"]
    tune = RECORD["tune"]["cvar then mean, every start"]
    assert tune["best_objective"] == tune["init_objective"] and tune["flags"] == ["--every-start"]


def test_every_plant_of_the_search_is_centred_on_the_fitted_values():
    """search.robots: the field robot is the fitted profile with its fitted latency; every plant's
    latency, acceleration and scales within 3 stated errors of the values identify wrote (+ half
    a controller period for the latency, the rounding), their mean within one stated error."""
    written, stderr = RECORD["identify"]["profile"], RECORD["identify"]["stderr"]
    robots = RECORD["tune"][BEST]["robots"]
    assert all(t["robots"] == robots for t in RECORD["tune"].values())  # one family: one seed, one profile
    assert robots[0]["name"] == "burger+fitted+field" and robots[0]["command_latency"] == written["command_latency"]
    assert set(stderr) >= set(your_robot.HIDDEN)
    for f in your_robot.HIDDEN:
        slack = 0.001 if f == "command_latency" else 1e-12
        drawn = np.array([r[f] for r in robots[1:]])
        assert np.all(np.abs(drawn - written[f]) <= 3 * stderr[f] + slack), f
        assert abs(drawn.mean() - written[f]) <= stderr[f] + slack, f


def _assert_same_to_12_digits(got, want, where="profile"):
    """The same keys and values at every depth, floats to 1e-12 relative."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and set(got) == set(want), where
        for k in want:
            _assert_same_to_12_digits(got[k], want[k], f"{where}.{k}")
    elif isinstance(want, float) and not isinstance(got, bool):
        assert got == pytest.approx(want, rel=1e-12, abs=0), where
    else:
        assert got == want, where


def test_identify_of_the_kept_recording_gives_the_kept_profile(capsys):
    from lyapopt_cli import main

    csv = FOLDER / "drive" / RECORD["drive"]["csv"]
    assert main(["identify", str(csv), "--robot", "burger", "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    kept = json.loads((FOLDER / "robot.json").read_text())
    # to 12 digits, not to the bit: the record was fitted before lyapopt.configure() chose the CPU
    # compiler's loop emitters, which move the last bit of wheel_acceleration (0.6570887047988353
    # -> ...354) and the last digits of four stated errors (at most 1e-14 relative); every other
    # field is the same to the bit
    _assert_same_to_12_digits(doc["profile"], {k: v for k, v in kept.items() if k != "stderr"})
    loose = {f: w["stderr"] for f, w in doc["written"].items() if "stderr" in w}  # written at the fit's
    _assert_same_to_12_digits({**doc["stderr"], **loose}, kept["stderr"], "stderr")
    assert kept["stderr"] == RECORD["identify"]["stderr"]


@pytest.mark.parametrize("name, path", [(BEST, FOLDER / f"tuned-{BEST.replace(' ', '-')}.json")])
def test_a_run_of_the_kept_file_reproduces_the_records_first_seed(name, path):
    from controllers.evaluation import evaluate_file, plant_profile
    from controllers.profiles import load
    from controllers.tune import get_starts
    from lyapopt import vfile

    vf = vfile.load(str(path))
    plant = plant_profile(vf, load(str(FOLDER / "hidden.json")), field=True)
    ev = evaluate_file(vf, get_starts("ring32"), seeds=(0,), robot=plant)
    seed0 = ev.per_seed()[0]
    kept = RECORD["evaluate"][name]["per_seed"][0]
    assert seed0["converged"] == kept["converged"]
    assert math.isclose(seed0["median_t_conv"], kept["median_t_conv"], abs_tol=1e-9)
    assert np.isclose(seed0["farthest_rest"], kept["farthest_rest"], rtol=0, atol=1e-9)

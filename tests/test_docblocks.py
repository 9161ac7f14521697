"""The tables of docs/ generated from the benchmarks' committed records (studies.docblocks):
each block on its page is its record's rendering (the figures outside the blocks, by name:
tests/test_figures_*.py)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

from studies import docblocks

ROOT = Path(docblocks.ROOT)


def _read(page: str) -> str:
    with open(os.path.join(docblocks.ROOT, page), encoding="utf-8") as fh:
        return fh.read()


@pytest.mark.parametrize("name", list(docblocks.BLOCKS))
def test_each_generated_table_is_its_record(name):
    page = docblocks.BLOCKS[name][0]
    assert docblocks.current(_read(page), name) == docblocks.render(name), (
        f"{page}'s {name} table is stale: run python -m studies.docblocks --write"
    )


def test_the_realism_record_runs_each_noisy_row_over_four_seeds_and_the_others_once():
    rec = docblocks.load_record("realism_table")
    assert rec["preset"] == "P3" and rec["T"] >= 200 and rec["seeds"] >= 4
    profiles = {r["profile"] for r in rec["rows"]}
    assert profiles == {"ideal", "burger", "burger-instant"}
    for r in rec["rows"]:
        noisy = "noise" in r["imperfection"] or r["imperfection"] == "all of the above"
        assert r["seeds"] == (rec["seeds"] if noisy else 1), r
        if r["converged"] == r["seeds"]:
            assert math.isfinite(docblocks._num(r["t_conv"])), r


def test_a_noisy_row_renders_as_mean_and_spread_and_a_partly_converged_one_says_how_many():
    row = {
        "imperfection": "pose noise", "profile": "ideal", "mode": "sampling", "seeds": 4, "converged": 4,
        "t_conv": 45.5, "t_conv_sd": 0.25, "final_error": 0.0291, "final_error_sd": 0.0004,
        "path_length": 2.1, "path_length_sd": 0.01, "chattering": 0.27, "chattering_sd": 0.002,
        "saturated_fraction": 0.017, "saturated_fraction_sd": 0.001,
    }  # fmt: skip
    table = docblocks.realism_table(
        {"rows": [row, {**row, "converged": 3, "t_conv": None, "t_conv_sd": None}]}
    )
    lines = table.splitlines()
    assert "| 45.500 +- 0.250 s | 29.1 +- 0.4 | 2.100 +- 0.010 |" in lines[2]
    assert "| 3/4 seeds |" in lines[3]


def test_a_failing_render_leaves_the_page_as_it_was(tmp_path, monkeypatch):
    page = tmp_path / "page.md"
    page.write_text(f"a\n{docblocks.marker('r:t')}\nold\n{docblocks.marker('r:t', True)}\nb\n")
    (tmp_path / "r.json").write_text('{"rows": []}')

    def broken(record):
        raise KeyError("rows")

    monkeypatch.setattr(docblocks, "ROOT", str(tmp_path))
    monkeypatch.setattr(docblocks, "RECORDS", {"r": "r.json"})
    monkeypatch.setattr(docblocks, "BLOCKS", {"r:t": ("page.md", broken)})
    before = page.read_text()
    with pytest.raises(KeyError):
        docblocks.write()
    assert page.read_text() == before
    monkeypatch.setattr(docblocks, "BLOCKS", {"r:t": ("page.md", lambda rec: f"| {len(rec['rows'])} |\n")})
    docblocks.write()
    assert docblocks.current(page.read_text(), "r:t") == "| 0 |\n"


def test_the_identification_table_bolds_the_best_fit_and_says_failed_and_none():
    fits = {
        "instant": {"window_rms_error_m": 0.02, "fitted": {}},
        "wheel_acceleration": {"window_rms_error_m": 0.0019, "fitted": {"wheel_acceleration": 1.0026}},
        "wheel_time_constant": {
            "failed": "identify: the fit's Jacobian is not finite",
            "window_rms_error_m": None,
        },
        "linear_acceleration": {"window_rms_error_m": 0.02, "fitted": {"linear_acceleration": None}},
    }
    table = docblocks.wheel_identification_table(
        {"identification": {"per-wheel": {"fits": fits, "best": "wheel_acceleration"}}}
    )
    head, _, row = table.splitlines()
    assert (
        head
        == "| recording \\ fitted | instant | wheel_acceleration | wheel_time_constant | linear_acceleration |"
    )
    assert row == "| per-wheel | 20.00 | **1.90** (1) | failed | 20.00 (none) |"


def test_the_experiment1_table_says_none_and_never_within_two_thirds():
    row = {
        "plant": "lag",
        "sampling": {"t_conv": 65.99, "off_line": 0.1869},
        "continuous": {"t_conv": None, "off_line": None},
    }
    assert docblocks.wheel_experiment1_table({"experiment1": [row]}).splitlines()[2] == (
        "| lag | 65.99 s | 186.9 mm | none | never within 2/3 |"
    )


def test_the_limits_record_says_what_docs_results_says_of_it():
    """docs/results.md, "What holds the shipped law back", by name: the shipped row is the law
    table's shipped row; neither wheel acceleration nor ideal sensing brings the median below
    7.5 s, 1.5 times the speed limits brings it below 7.0 s; the command is at a limit for the
    whole drive of every run (saturated fraction 1)."""
    limits = json.loads((ROOT / "benchmarks" / "records" / "limits_why.json").read_text())
    laws = json.loads((ROOT / "benchmarks" / "records" / "law_table.json").read_text())
    rows = {r["row"]: r for r in limits["rows"]}
    shipped = next(r for r in laws["rows"] if r["law"] == "gradient (shipped)" and r["starts"] == "ring32")
    assert rows["shipped (the Burger)"]["median_t_conv"] == shipped["median_t_conv"] == 7.709
    for name in (
        "wheel acceleration 2 m/s^2",
        "wheels instant",
        "sensing ideal (no latency, noise, pose rate)",
    ):
        assert rows[name]["median_t_conv"] > 7.5, name
    assert round(rows["speed limits x 1.5"]["median_t_conv"], 3) == 6.178
    assert round(rows["speed limits x 2"]["median_t_conv"], 3) == 8.302
    assert all(
        r["min_saturated_fraction"] == 1.0 and r["converged"] == r["runs"] == 128 for r in limits["rows"]
    )

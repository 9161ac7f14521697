"""The shipped file on the ROS 2 Burger (docs/tune.md, "The shipped file on the ROS 2 Burger"):
the page's table is the record's rendering, the file is the one the record kept, and a run of it
reproduces the record's first seed."""

import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import firmware_retune  # noqa: E402

RECORD = json.loads((ROOT / "benchmarks" / "records" / "firmware_retune.json").read_text())


def test_the_page_table_is_the_records_rendering():
    page = (ROOT / "docs" / "tune.md").read_text()
    start, end = page.index(firmware_retune.BEGIN), page.index(firmware_retune.END) + len(firmware_retune.END)
    assert page[start:end] == firmware_retune.render(RECORD)


def test_the_shipped_file_is_the_one_the_record_kept():
    from controllers.profiles import BURGER

    shipped = json.loads((ROOT / "examples" / "tuned.json").read_text())
    former = json.loads((ROOT / "examples" / "tuned_clamp.json").read_text())
    carried = firmware_retune.carried(former["controller"], RECORD["kept_margin"])
    # and the look again at rest, set after the record (docs/changelog.md): a run whose mean pose
    # at rest is inside is the record's run bit for bit (the next test reruns its first seed)
    carried["stop"] = {**carried["stop"], "settle": 0.5}
    assert shipped["controller"] == carried
    assert shipped["controller"]["robot"] == BURGER.to_json()
    assert {k: shipped[k] for k in ("family", "params")} == {k: former[k] for k in ("family", "params")}
    kept = next(r for r in RECORD["table"] if r["file"] == "kept" and r["robot"] == "burger")
    # the bar: every start on every seed, every stop inside, no slower than the former file
    # on the former default (7.83 s median, one start lost)
    assert kept["all_converged"] and kept["all_inside"] and len(kept["seeds"]) >= 4
    assert kept["median_mean"] <= 7.83 and math.isfinite(kept["worst"])
    assert all(r["all_converged"] for r in RECORD["table"] if r["file"] == "kept")


def test_a_run_of_the_shipped_file_reproduces_the_records_first_seed():
    from controllers.profiles import BURGER
    from controllers.spec import file_spec
    from controllers.tune.objective import field_robot
    from lyapopt import vfile

    vf = vfile.load(str(ROOT / "examples" / "tuned.json"))
    run = firmware_retune.field_runs(vf, file_spec(vf), field_robot(BURGER), 1, RECORD["horizon"])
    kept = next(r for r in RECORD["table"] if r["file"] == "kept" and r["robot"] == "burger")
    assert run["seeds"][0]["converged"] == kept["seeds"][0]["converged"]
    assert np.isclose(run["seeds"][0]["median"], kept["seeds"][0]["median"], rtol=0, atol=1e-9)
    assert np.isclose(run["seeds"][0]["farthest_rest_mm"], kept["seeds"][0]["farthest_rest_mm"], rtol=0, atol=1e-6)

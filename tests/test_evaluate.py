"""``lyapopt evaluate FILE`` (docs/commands.md, "lyapopt evaluate"): the closed loop of a V file's
controller equals ``lyapopt simulate --V FILE`` start by start, the plant changes and the
controller's profile does not, seeds give per-seed and pooled figures with their spread, nothing
non-finite leaks, bad inputs are one line and exit 2; and ``score --V --closed-loop`` is refused."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from lyapopt_cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TUNED = os.path.join(ROOT, "examples", "tuned.json")
COMPARED = ("t_conv", "t_stop", "final_error", "final_heading", "t_reference", "ratio")


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def simulate_row(capsys, x0, *extra) -> dict:
    """``lyapopt simulate --V TUNED --x0 X0`` as JSON (one row: the file's mode)."""
    code, out, _ = run(
        capsys,
        "simulate",
        "--V",
        TUNED,
        "--x0=" + ",".join(repr(float(v)) for v in x0),
        *extra,
        "--format",
        "json",
    )
    assert code == 0
    (row,) = json.loads(out)
    return row


def test_evaluate_equals_simulate_start_by_start(capsys):
    """The done-when of issue 30 item 4: the ring32 closed loop of evaluate is simulate --V's, start by
    start, bit for bit (same Settings, same seed)."""
    code, out, err = run(capsys, "evaluate", TUNED, "--starts", "ring32", "--format", "json")
    assert code == 0
    doc = json.loads(out)
    assert doc["controller_profile"] == "burger" and doc["robot"] == "burger" and doc["seeds"] == [0]
    assert len(doc["runs"]) == 32 and err.count("evaluate: seed") == 1
    for r in doc["runs"]:
        row = simulate_row(capsys, r["x0"])
        assert {k: r[k] for k in COMPARED} == {k: row[k] for k in COMPARED}, r["start"]
    s = doc["per_seed"][0]
    t = np.array([r["t_conv"] for r in doc["runs"]], dtype=float)
    assert s["converged"] == 32 and s["median_t_conv"] == float(np.median(t)) and s["worst_t_conv"] == t.max()
    assert doc["spread"] is None and doc["pooled"]["runs"] == 32


def test_robot_changes_the_plant_not_the_controller(capsys):
    """--robot is the plant; the controller still predicts with the V file's profile, as simulate does."""
    code, out, _ = run(
        capsys,
        "evaluate",
        TUNED,
        "--robot",
        "burger-instant",
        "--starts",
        "published",
        "--T",
        "20",
        "--format",
        "json",
    )
    assert code == 0
    doc = json.loads(out)
    assert (doc["robot"], doc["controller_profile"]) == ("burger-instant", "burger")
    (r,) = doc["runs"]
    row = simulate_row(capsys, r["x0"], "--robot", "burger-instant", "--T", "20")
    assert {k: r[k] for k in COMPARED} == {k: row[k] for k in COMPARED}


def test_field_over_seeds_spread_out_and_plot(capsys, tmp_path):
    """--field --seeds 2: per seed, pooled and mean +- std; --out is the JSON printed; the plot is a
    PNG; a seed's runs do not depend on the other seeds asked for."""
    out_json, png = tmp_path / "ev.json", tmp_path / "ev.png"
    argv = ("evaluate", TUNED, "--starts", "ring:3", "--field", "--T", "20", "--format", "json")
    code, out, err = run(capsys, *argv, "--seeds", "2", "--out", str(out_json), "--plot", str(png))
    assert code == 0 and err.count("evaluate: seed") == 2
    assert out_json.read_text() == out and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "NaN" not in out and "Infinity" not in out
    doc = json.loads(out)
    assert doc["robot"] == "burger+field" and doc["controller_profile"] == "burger"
    assert [s["seed"] for s in doc["per_seed"]] == [0, 1] and len(doc["runs"]) == 6
    assert doc["pooled"]["runs"] == 6 and set(doc["spread"]) == {"converged", "median_t_conv", "worst_t_conv"}
    medians = [s["median_t_conv"] for s in doc["per_seed"]]
    if all(m is not None for m in medians):
        assert doc["spread"]["median_t_conv"]["mean"] == pytest.approx(np.mean(medians))
        assert doc["spread"]["median_t_conv"]["std"] == pytest.approx(np.std(medians, ddof=1))
    by_seed = {s: [r for r in doc["runs"] if r["seed"] == s] for s in (0, 1)}
    assert [r["final_error"] for r in by_seed[0]] != [
        r["final_error"] for r in by_seed[1]
    ]  # the noise differs
    code, out, _ = run(capsys, *argv, "--seeds", "1,")
    assert code == 0 and json.loads(out)["runs"] == by_seed[1]
    code, out, err = run(capsys, *argv[:-2], "--seeds", "2")
    lines = out.splitlines()
    assert code == 0 and "plant kinematic burger+field" in lines[0] and "ring:3 (3 starts)" in lines[0]
    assert lines[1].split()[:3] == ["seed", "converged", "median"]
    assert [line.split()[0] for line in lines[3:]] == ["0", "1", "pooled", "mean"]
    assert lines[5].split()[1] == f"{doc['pooled']['converged']}/6" and "±" in lines[6]
    assert err.startswith("evaluate: seed 0 (1/2): ")


def test_runs_that_never_converge_are_null_and_never(capsys):
    code, out, _ = run(capsys, "evaluate", TUNED, "--starts", "ring:2", "--T", "1", "--format", "json")
    assert code == 0 and "NaN" not in out and "Infinity" not in out
    doc = json.loads(out)
    assert all(r["t_conv"] is None and r["ratio"] is None for r in doc["runs"])
    assert doc["pooled"]["median_t_conv"] is None and doc["pooled"]["converged"] == 0
    code, out, _ = run(capsys, "evaluate", TUNED, "--starts", "ring:2", "--T", "1")
    assert code == 0 and "never" in out and "0/2" in out and "nan" not in out.lower()


def test_mujoco_plant_equals_simulate(capsys):
    code, out, _ = run(
        capsys,
        "evaluate",
        TUNED,
        "--plant",
        "mujoco",
        "--starts",
        "published",
        "--T",
        "6",
        "--format",
        "json",
    )
    assert code == 0
    (r,) = json.loads(out)["runs"]
    row = simulate_row(capsys, r["x0"], "--plant", "mujoco", "--T", "6")
    assert {k: r[k] for k in COMPARED} == {k: row[k] for k in COMPARED}


def test_parse_seeds():
    from lyapopt_cli._common import CLIError
    from lyapopt_cli._evaluate import parse_seeds

    assert parse_seeds("4") == (0, 1, 2, 3)
    assert parse_seeds("0,2,5") == (0, 2, 5)
    assert parse_seeds("7,") == (7,)
    for bad in ("0", "-1", "x", "1,1", "1,,2", "", "2.5", "1001"):
        with pytest.raises(CLIError, match="^--seeds: "):
            parse_seeds(bad)


def _without_controller(tmp_path) -> str:
    with open(TUNED) as fh:
        doc = json.load(fh)
    doc.pop("controller")
    path = tmp_path / "bare.json"
    path.write_text(json.dumps(doc))
    return str(path)


@pytest.mark.parametrize(
    "extra, prefix",
    [
        (("--seeds", "0"), "--seeds: expected N in 1..1000"),
        (("--seeds", "1,1"), "--seeds: "),
        (("--starts", "ring:0"), "--starts: "),
        (("--starts", "nowhere"), "--starts: unknown start set"),
        (("--T", "0"), "--T: must be in"),
        (("--robot", "nosuch"), "--robot: unknown profile"),
        (("--plant", "mujoco", "--field"), "--field: the MuJoCo plant"),
        (("--plant", "mujoco", "--pose-rate-hz", "20"), "--plant mujoco: --pose-rate-hz"),
    ],
)
def test_bad_flags_are_one_line_exit_2(capsys, extra, prefix):
    code, out, err = run(capsys, "evaluate", TUNED, *extra)
    assert code == 2 and out == ""
    assert err.startswith(f"lyapopt: error: {prefix}") and err.count("\n") == 1, err


def test_bad_files_are_one_line_exit_2(capsys, tmp_path):
    code, _, err = run(capsys, "evaluate", str(tmp_path / "missing.json"))
    assert code == 2 and err.startswith("lyapopt: error: FILE: ") and "cannot read" in err
    code, _, err = run(capsys, "evaluate", _without_controller(tmp_path))
    assert code == 2 and err.startswith("lyapopt: error: FILE: ") and "no 'controller' section" in err
    existing = tmp_path / "out.json"
    existing.write_text("{}")
    code, _, err = run(capsys, "evaluate", TUNED, "--out", str(existing))
    assert code == 2 and "give --force" in err and existing.read_text() == "{}"


def test_score_closed_loop_of_a_vfile_is_refused(capsys, tmp_path):
    best = tmp_path / "best.json"
    code, out, err = run(capsys, "score", "--V", TUNED, "--closed-loop", "--export-best", str(best))
    assert code == 2 and out == "" and not best.exists()
    assert err == (
        "lyapopt: error: --closed-loop: scores candidate families (--family/--param) with a preset's gains; "
        "for a V file's closed loop use lyapopt evaluate FILE\n"
    )


@pytest.mark.parametrize(
    "extra, prefix",
    [
        (("--gamma", "2"), "--gamma: applies to another system than the unicycle"),
        (("--V-diag", "1,1,1"), "--V-diag: applies to another system than the unicycle"),
        (("--mode", "continuous"), "--mode: applies to another system than the unicycle"),
        (("--system", "unicycle", "--dt-ctrl", "0.001"), "--dt-ctrl: applies to another system"),
    ],
)
def test_the_unicycle_refuses_the_flags_of_other_systems(capsys, extra, prefix):
    """The ideal-plant loop's flags (tests/test_driftless.py) do not apply to the unicycle's V file."""
    code, out, err = run(capsys, "evaluate", TUNED, *extra)
    assert code == 2 and out == ""
    assert err.startswith(f"lyapopt: error: {prefix}") and err.count("\n") == 1, err


def test_the_unicycle_needs_its_file(capsys):
    code, out, err = run(capsys, "evaluate")
    assert code == 2 and out == "" and err.startswith("lyapopt: error: FILE: the unicycle runs the controller")
    code, _, err = run(capsys, "evaluate", "--system", "unicycle", "--starts", "ring8")
    assert code == 2 and err.startswith("lyapopt: error: FILE: ")

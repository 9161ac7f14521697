"""The command line: outputs in every format, and one clear line per bad input (exit 2)."""

import csv
import io
import json
import shutil
import subprocess
import sys

import pytest

import lyapopt_cli
from lyapopt.errors import InputError
from lyapopt.reference import PUBLISHED_TABLE
from lyapopt_cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_table_json_reproduces_the_published_values(capsys):
    code, out, _ = run(capsys, "table", "--format", "json")
    assert code == 0
    rows = json.loads(out)
    assert [set(r) >= {"c1", "c2", "c3", "J", "J_err", "published"} for r in rows] == [True] * 7
    for row, ref in zip(rows, PUBLISHED_TABLE):
        assert (row["c1"], row["c2"], row["c3"]) == (ref.c1, ref.c2, ref.c3)
        assert round(row["J"], 4) == ref.published
        assert abs(row["J"] - ref.converged) < 1e-9
        assert row["J_err"] < 1e-5


def test_table_csv_and_text(capsys):
    code, out, _ = run(capsys, "table", "--format", "csv", "--rule", "gauss:32")
    rows = list(csv.DictReader(io.StringIO(out)))
    assert code == 0 and len(rows) == 7 and abs(float(rows[1]["J"]) - 0.3056330046) < 1e-7
    code, out, _ = run(capsys, "table", "--rule", "gauss:32")
    assert code == 0 and "0.30563300" in out and "published" in out


def test_score_cartesian_product_json(capsys, tmp_path):
    target = tmp_path / "scores.json"
    code, _, err = run(
        capsys,
        "score",
        "--family",
        "diag",
        "--param",
        "c1=1,2",
        "--param",
        "c2=0.5,1,2",
        "--rule",
        "gauss:32",
        "--format",
        "json",
        "--out",
        str(target),
    )
    assert code == 0 and "wrote" in err
    rows = json.loads(target.read_text())
    assert len(rows) == 6
    assert set(rows[0]) == {"family", "params", "J", "J_err"}
    assert rows[0]["params"] == {"c1": 1.0, "c2": 0.5, "c3": 1.0}
    by = {(r["params"]["c1"], r["params"]["c2"]): r["J"] for r in rows}
    assert abs(by[(2.0, 1.0)] - 0.3056330046) < 1e-7
    assert abs(by[(1.0, 0.5)] - 0.2122939593) < 1e-7


def test_score_ten_thousand_candidates_in_one_call(capsys):
    values = ",".join(f"{0.2 + 0.2 * i:g}" for i in range(100))
    code, out, _ = run(
        capsys,
        "score",
        "--param",
        f"c1={values}",
        "--param",
        f"c2={values}",
        "--rule",
        "gauss:8",
        "--format",
        "csv",
    )
    rows = list(csv.DictReader(io.StringIO(out)))
    assert code == 0 and len(rows) == 10_000
    j = [float(r["J"]) for r in rows]
    assert min(j) >= 0 and max(j) <= 1


def test_score_bounded_input_set_and_other_rules(capsys):
    code, out, _ = run(
        capsys,
        "score",
        "--family",
        "valpha",
        "--param",
        "alpha=1,4",
        "--U",
        "diffdrive:0.22,0.16",
        "--rule",
        "sobol:4096",
        "--format",
        "json",
    )
    rows = json.loads(out)
    assert code == 0 and len(rows) == 2 and all(r["J_err"] > 0 for r in rows)


@pytest.mark.parametrize(
    "argv,message",
    [
        (["score", "--family", "nope"], "unknown family 'nope'"),
        (["score", "--param", "c9=1"], "unknown parameter 'c9'"),
        (["score", "--param", "c1=0,1"], "c1 = 0 is not allowed; it must be a finite number > 0"),
        (["score", "--family", "valpha", "--param", "alpha=-2"], "alpha = -2 is not allowed"),
        (
            ["score", "--domain", "-1,1", "1,-1", "-1,1"],
            "--domain axis 2: interval '1,-1' is empty or inverted",
        ),
        (["score", "--domain", "-1,1", "0,0", "-1,1"], "empty or inverted"),
        (["score", "--domain", "-1,1"], "expected 3 intervals"),
        (["score", "--q", "0"], "--q: must be a finite number > 0"),
        (["score", "--q", "abc"], "--q: 'abc' is not a number"),
        (["score", "--param", "c1=1,x"], "--param c1: 'x' is not a number"),
        (["score", "--param", "c1"], "expected KEY=V1,V2"),
        (["score", "--rule", "gauss:2"], "gauss:N needs an integer N >= 4"),
        (["score", "--rule", "sobol:1000"], "power of two"),
        (["score", "--rule", "simpson:10"], "--rule: expected one of"),
        (["score", "--U", "box:1"], "need 2 bounds"),
        (["score", "--U", "diffdrive:0.22,0"], "wheel separation"),
        (["score", "--U", "sphere"], "--U: expected unbounded"),
        (["score", "--out", "/nonexistent/dir/x.json"], "does not exist"),
        (["score", "--export-best", "b.json"], "--export-best needs --closed-loop"),
        (["score", "--closed-loop", "--starts", "ring:0"], "--starts: ring:N needs N >= 1"),
        (["optimize-V", "--objective", "flow-time", "--force"], "--objective flow-time needs --gains VFILE"),
        (["optimize-V", "--gains", "examples/tuned.json", "--force"], "--gains: only with --objective flow-time"),
        (["optimize-V", "--j-weight", "4", "--force"], "--j-weight: only with --objective flow-time"),
        (["optimize-V", "--objective", "flow-time", "--gains", "examples/tuned.json", "--j-weight", "-1", "--force"], "--j-weight"),
        (["optimize-V", "--objective", "flow-time", "--gains", "nope.json", "--force"], "nope.json"),
        (
            ["optimize-V", "--objective", "flow-time", "--gains", "examples/tuned.json", "--starts", "ring:0", "--force"],
            "--starts: ring:N needs N >= 1",
        ),
        (["table", "--format", "xml"], "invalid choice: 'xml'"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("lyapopt: error:"), err
    assert message in err, err
    assert out == ""


def test_version_is_the_package_version(capsys):
    import lyapopt

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"lyapopt {lyapopt.__version__}"


def test_a_parser_error_names_the_command_once(capsys):
    assert main(["simulate", "--bogus"]) == 2
    assert capsys.readouterr().err == (
        "lyapopt: error: simulate: unrecognized argument --bogus (lyapopt simulate --help lists its options)\n"
    )
    assert main(["tune", "--bugdet-s", "5"]) == 2
    assert capsys.readouterr().err == "lyapopt: error: tune: unrecognized arguments --bugdet-s 5; did you mean --budget-s?\n"
    assert main(["simulate", "--preset", "P1", "--mdoe=sampling"]) == 2
    assert capsys.readouterr().err.endswith("did you mean --mode?\n")
    assert main(["simulate", "--mode", "bad"]) == 2
    assert capsys.readouterr().err.startswith("lyapopt: error: simulate: argument --mode: invalid choice: 'bad'")


def test_console_script_prints_no_traceback():
    exe = shutil.which("lyapopt")
    if exe is None:
        pytest.skip("lyapopt console script not installed")
    proc = subprocess.run([exe, "score", "--param", "c2=-1"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip() == (
        "lyapopt: error: family diag: parameter c2 = -1 is not allowed; it must be a finite number > 0"
    )


@pytest.mark.parametrize(
    "bug", [ValueError("internal shape mismatch"), OSError(28, "No space left on device")]
)
def test_a_bug_is_not_reported_as_bad_input(monkeypatch, bug):
    """Only the boundary's own errors (InputError and its subclasses) are one line and exit 2;
    any other exception propagates, so the traceback shows the bug."""

    def fail(args):
        raise bug

    monkeypatch.setattr(lyapopt_cli._table, "run", fail)
    with pytest.raises(type(bug)):
        main(["table"])


def test_an_input_error_from_the_core_is_one_line_and_exit_2(monkeypatch, capsys):
    def fail(args):
        raise InputError("family diag: parameter c1 = 0 is not allowed")

    monkeypatch.setattr(lyapopt_cli._table, "run", fail)
    code, out, err = run(capsys, "table")
    assert code == 2 and out == ""
    assert err == "lyapopt: error: family diag: parameter c1 = 0 is not allowed\n"


def test_the_v_file_records_the_command_line_that_was_parsed(tmp_path, capsys, monkeypatch):
    """main(argv) writes argv into the provenance, not the argv of the calling process."""
    monkeypatch.setattr(sys, "argv", ["pytest", "-q", "unrelated"])
    out = tmp_path / "V.json"
    argv = ["optimize-V", "--family", "valpha", "--steps", "10", "--restarts", "2", "--out", str(out)]
    code, _, _ = run(capsys, *argv)
    assert code == 0
    assert json.loads(out.read_text())["provenance"]["command"] == "lyapopt " + " ".join(argv)


def test_an_existing_out_is_kept_unless_forced(tmp_path, capsys):
    """A second run to the same --out is refused before any work, in one line, and the file is
    untouched; --force overwrites it."""
    out = tmp_path / "V.json"
    argv = ["optimize-V", "--family", "valpha", "--steps", "10", "--restarts", "2", "--out", str(out)]
    assert run(capsys, *argv)[0] == 0
    before = out.read_text()
    code, _, err = run(capsys, *argv)
    assert code == 2 and out.read_text() == before
    assert err == f"lyapopt: error: --out: {str(out)!r} exists: give --force to overwrite it, or another --out\n"
    table = tmp_path / "table.txt"
    table.write_text("mine")
    assert run(capsys, "table", "--out", str(table))[0] == 2 and table.read_text() == "mine"
    assert run(capsys, *argv, "--force")[0] == 0
    assert json.loads(out.read_text())["provenance"]["command"].endswith("--force")


def test_every_option_with_a_default_shows_it_in_help():
    """--help of every command gives each option's default (or says what it defaults to)."""
    import argparse

    from lyapopt_cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, command in sub.choices.items():
        formatter = command._get_formatter()
        for action in command._actions:
            unset = action.default is None or action.default is False or action.default == []
            if not action.option_strings or action.nargs == 0 or unset:
                continue
            text = formatter._get_help_string(action) if action.help else ""
            if "default" not in text:
                missing.append(f"{name} {action.option_strings[-1]}")
    assert not missing, missing
    assert "(default adam)" in sub.choices["optimize-V"].format_help()


def test_every_output_file_is_kept_unless_forced(tmp_path, capsys):
    """--plot (and --csv) refuse an existing file as --out does, before any work; --force writes."""
    plot = tmp_path / "p.png"
    plot.write_text("mine")
    argv = ["simulate", "--preset", "P1", "--T", "0.5", "--plot", str(plot)]
    code, _, err = run(capsys, *argv)
    assert code == 2 and plot.read_text() == "mine"
    assert err == f"lyapopt: error: --plot: {str(plot)!r} exists: give --force to overwrite it, or another --plot\n"
    assert run(capsys, *argv, "--force")[0] == 0 and plot.read_bytes()[:4] == b"\x89PNG"


def test_a_warning_is_said_once_per_command(capsys):
    """The command line's warning printer says each distinct warning once, on one line."""
    import warnings

    from lyapopt_cli import _one_line_warnings

    show = _one_line_warnings()
    for text in ("latency rounded", "latency rounded", "another"):
        show(UserWarning(text), UserWarning, "f.py", 1)
    assert capsys.readouterr().err == "lyapopt: warning: latency rounded\nlyapopt: warning: another\n"
    assert warnings.showwarning is not show


def test_stop_names_the_rule_and_published_is_the_papers(capsys):
    """simulate --stop: each row names its rule; published is lyapopt.stoprule.IMMEDIATE, the default
    lyapopt's StopRule(), and file (the default) the V file's; evaluate --stop runs the file's
    controller with the rule named."""
    import numpy as np

    from controllers.presets import get_preset, simulate_preset
    from controllers.profiles import IDEAL
    from lyapopt.stoprule import IMMEDIATE

    base = ["simulate", "--preset", "P3", "--mode", "sampling", "--robot", "ideal", "--T", "60", "--format", "json"]
    code, out, _ = run(capsys, *base, "--stop", "published")
    published = json.loads(out)[0]
    code2, out, _ = run(capsys, *base)
    default = json.loads(out)[0]
    assert code == code2 == 0 and (published["stop"], default["stop"]) == ("published", "default")
    m, _ = simulate_preset(get_preset("P3"), mode="sampling", horizon=60.0, robot=IDEAL, stop=IMMEDIATE)
    assert published["t_conv"] == float(np.asarray(m.t_conv)[0]) == 45.823 and default["t_conv"] == 47.818
    code, out, _ = run(capsys, "simulate", "--V", "examples/tuned.json", "--T", "1", "--format", "json")
    assert code == 0 and json.loads(out)[0]["stop"] == "custom"  # the shipped file records its own values
    argv = ["evaluate", "examples/tuned.json", "--starts", "ring8", "--T", "20", "--format", "json"]
    code, out, _ = run(capsys, *argv, "--stop", "published")
    code2, out2, _ = run(capsys, *argv)
    assert code == code2 == 0 and json.loads(out) != json.loads(out2)


def test_the_published_p1_continuous_command_runs_the_records_simulation(capsys, monkeypatch):
    """``lyapopt simulate --preset P1 --mode continuous --stop published --robot ideal --T 300
    --dt-ctrl 0.0005`` runs the simulation benchmarks/reproduce_paper.py recorded for P1 in
    continuous mode on the ideal plant (the same Settings but for the horizon, V, gains and start):
    the record's t_conv there, 270.071 s, is docs/paper.md's 270.07 s and lies within the 300 s
    asked, so the command converges as the paper page says. The 270 s run itself is the
    benchmark's (about 30 s); here the command is stopped at the simulator's door."""
    import dataclasses
    import os

    import numpy as np

    from controllers import simulator
    from controllers.presets import get_preset
    from controllers.profiles import IDEAL
    from controllers.settings import Settings, block_for
    from lyapopt.stoprule import IMMEDIATE

    seen = {}

    class Stop(Exception):
        pass

    def door(settings, x0, **law):
        seen.update(settings=settings, x0=x0, **law)
        raise Stop

    monkeypatch.setattr(simulator, "simulate", door)
    monkeypatch.setattr("controllers.simulate", door)
    argv = ["simulate", "--preset", "P1", "--mode", "continuous", "--stop", "published", "--robot", "ideal"]
    with pytest.raises(Stop):
        run(capsys, *argv, "--T", "300", "--dt-ctrl", "0.0005")
    p1 = get_preset("P1")
    paper = Settings(
        mode="continuous", dt_ctrl=5e-4, horizon=300.0, robot=IDEAL, tol_position=p1.tol_position,
        tol_heading=p1.tol_heading, stop=IMMEDIATE, block=block_for(5e-4), log=True,
    )  # fmt: skip
    assert dataclasses.replace(seen["settings"], controller_profile=None) == paper
    np.testing.assert_array_equal(seen["x0"], [p1.x0])
    assert tuple(float(np.asarray(g)) for g in seen["gains"]) == tuple(float(g) for g in p1.gains())
    np.testing.assert_array_equal(seen["v_params"]["alpha"], [p1.alpha])
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    record = json.load(open(os.path.join(root, "benchmarks", "records", "reproduce_paper.json")))
    ideal = record["plants"]["ideal"]
    assert ideal["dt_ctrl"] == 5e-4 and record["settings"]["stop"] == "immediate (the published rule)"
    t_conv = ideal["measures"]["P1/continuous"]["t_conv"]
    assert round(t_conv, 3) == 270.071 and t_conv < 300.0
    with open(os.path.join(root, "docs", "paper.md")) as fh:
        assert f"{t_conv:.2f} s" in fh.read()

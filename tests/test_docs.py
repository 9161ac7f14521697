"""The documentation is part of the repository: every docs/ page the files cite exists, nothing
points outside the repository, the node's parameter table is generated from its declarations,
and the README is a short front door whose quick start stays two commands."""

from __future__ import annotations

import json
import os
import re
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOC_REF = re.compile(r"(?<![\w./-])(?:\.\./)?docs/[\w./-]*\w\.md")
README_LIMIT = 8000  # bytes
# folders beside the repository that a clone does not have; spelt in pieces so that this file
# does not match itself
OUTSIDE = ("../" + "shared", "shared" + "/spec")


def tracked_files() -> list[str]:
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True, text=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [p for p in out.split("\0") if p and os.path.isfile(os.path.join(ROOT, p))]


def read(path: str) -> str:
    with open(os.path.join(ROOT, path), encoding="utf-8", errors="replace") as fh:
        return fh.read()


def test_every_cited_docs_page_exists():
    missing = {}
    for path in tracked_files():
        for ref in DOC_REF.findall(read(path)):
            target = os.path.normpath(os.path.join(ROOT, ref.removeprefix("../")))
            if not os.path.isfile(target):
                missing.setdefault(ref, path)
    assert not missing, f"cited but absent (page: first file citing it): {missing}"


def test_docs_index_links_resolve():
    index = read("docs/README.md")
    for link in re.findall(r"\]\(([^)#]+)\)", index):
        assert os.path.isfile(os.path.join(ROOT, "docs", link)), link


def test_nothing_points_outside_the_repository():
    offenders = [
        f"{path}:{n}"
        for path in tracked_files()
        for n, line in enumerate(read(path).splitlines(), 1)
        if any(needle in line for needle in OUTSIDE)
    ]
    assert not offenders, f"references outside the repository: {offenders}"


def test_the_parameter_table_in_docs_deploy_is_generated_from_the_declarations():
    paramdoc = pytest.importorskip("lyapopt_tb3.paramdoc")
    documented = paramdoc.current_table(read("docs/deploy.md"))
    assert documented == paramdoc.parameter_table(), (
        "docs/deploy.md's parameter table is stale: run python -m lyapopt_tb3.paramdoc --write"
    )


def test_parameter_table_has_one_row_per_declared_parameter():
    params = pytest.importorskip("lyapopt_tb3.params")
    paramdoc = pytest.importorskip("lyapopt_tb3.paramdoc")
    rows = paramdoc.parameter_table().splitlines()[2:]
    assert [r.split("|")[1].strip().strip("`") for r in rows] == [p.name for p in params.PARAMETERS]
    for row in rows:
        assert row.count("|") - row.count("\\|") == 6, row


def test_replace_table_round_trips():
    paramdoc = pytest.importorskip("lyapopt_tb3.paramdoc")
    doc = f"intro\n{paramdoc.BEGIN}\nold\n{paramdoc.END}\nrest\n"
    new = paramdoc.replace_table(doc, "| a |\n")
    assert new == f"intro\n{paramdoc.BEGIN}\n| a |\n{paramdoc.END}\nrest\n"
    assert paramdoc.current_table(new) == "| a |\n"
    with pytest.raises(ValueError, match="parameters:begin"):
        paramdoc.replace_table("no markers", "")


def _sections(markdown: str) -> list[tuple[str, str]]:
    """(heading, body) of each ``## `` section, outside fenced code blocks."""
    sections, fenced = [], False
    for line in markdown.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        if not fenced and line.startswith("## "):
            sections.append((line[3:].strip(), []))
        elif sections:
            sections[-1][1].append(line)
    return [(h, "\n".join(body)) for h, body in sections]


def test_readme_quick_start_is_the_first_section_with_exactly_two_bash_blocks():
    sections = _sections(read("README.md"))
    assert sections and sections[0][0] == "Quick start", [h for h, _ in sections[:3]]
    body = sections[0][1]
    blocks = re.findall(r"^```bash\n(.*?)^```", body, flags=re.S | re.M)
    assert len(blocks) == 2, blocks
    assert body.count("```") == 4, "the quick start holds nothing but the two bash blocks as code"
    assert blocks[0].strip() == "pip install -e . && lyapopt tune --init examples/tuned.json --budget-s 60"
    assert blocks[1].strip() == "pip install -e '.[test]' && python -m pytest -q"
    # the main job's command line is one lyapopt parses, and it starts from a file that is there
    from lyapopt_cli import build_parser

    args = build_parser().parse_args(blocks[0].split("lyapopt ", 1)[1].split())
    assert args.command == "tune" and os.path.exists(os.path.join(ROOT, args.init))


def test_readme_is_short():
    size = os.path.getsize(os.path.join(ROOT, "README.md"))
    assert size <= README_LIMIT, f"README.md is {size} bytes; move detail to docs/ (limit {README_LIMIT})"


def test_the_readme_headline_table_is_rendered_from_its_records():
    """Every figure of the README's headline table comes from the record named in its row
    (studies.headline.render); python -m studies.headline --write renders it again."""
    from studies import headline

    text = read("README.md")
    start, end = text.index(headline.BEGIN), text.index(headline.END) + len(headline.END)
    assert text[start:end] == headline.render()
    kept = {r["robot"]: r for r in headline.records()[headline.RETUNE]["table"] if r["file"] == "kept"}
    assert f"median {kept['burger']['median_mean']:.2f} +- {kept['burger']['median_sd']:.2f} s" in text
    # outside the table the README quotes no measured figure (seconds, millimetres, ratios)
    outside = text[:start] + text[end:]
    assert not re.findall(r"\d+\.\d+ (?:s|mm)\b", outside), re.findall(r"\d+\.\d+ (?:s|mm)\b", outside)


def test_math_keeps_the_section_numbers_code_cites():
    headings = re.findall(r"^## (\d+)\. ", read("docs/math.md"), flags=re.M)
    assert headings == ["1", "2", "3", "4", "5", "6", "7"]


@pytest.mark.parametrize(
    "heading",
    [
        "TurtleBot3 Burger",
        "The firmware path",
        "cmd_vel message type",
        "Pose sources",
        "rclpy without a ROS installation",
        "Shutdown",
        "Recording",
    ],
)
def test_robot_keeps_the_headings_code_cites(heading):
    assert re.search(rf"^## {re.escape(heading)}$", read("docs/robot.md"), flags=re.M), heading


def test_the_library_example_of_docs_commands_runs_as_it_stands_and_prints_its_number():
    """docs/commands.md's python block, run in a fresh interpreter as a reader would paste it,
    prints the J_X its comment quotes (the published table's value for V = 2 x1^2 + x2^2 + x3^2)."""
    import sys

    blocks = re.findall(r"```python\n(.*?)```", read("docs/commands.md"), flags=re.S)
    assert len(blocks) == 1
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-c", blocks[0]], capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    value, error = (float(v) for v in proc.stdout.split())
    quoted = re.search(r"# (\d\.\d+) ", blocks[0]).group(1)
    assert round(value, 10) == float(quoted) and error < 1e-8


def test_the_wall_time_of_tune_in_docs_tune_is_its_record():
    """docs/tune.md's table of ``lyapopt tune --budget-s 60`` is rendered from
    benchmarks/records/tune_wall.json, and that record holds issue 31's line: the whole command
    within 70 s on 2 cores, fresh (no compile cache) and warm."""
    from studies import headline

    text = read("docs/tune.md")
    start, end = text.index(headline.WALL_BEGIN), text.index(headline.WALL_END) + len(headline.WALL_END)
    assert text[start:end] == headline.render_tune_wall()
    record = json.load(open(os.path.join(ROOT, headline.TUNE_WALL)))
    runs = record["runs"]
    assert record["command"] == "lyapopt tune --budget-s 60" and record["cores"] == 2
    assert runs["fresh"]["whole_s"] <= 70.0 and runs["warm"]["whole_s"] <= 70.0
    assert runs["after"]["seconds"]["report_ahead"] is None and runs["fresh"]["seconds"]["report_ahead"] > 0


def test_the_dry_run_figures_of_docs_deploy_are_its_records():
    """docs/deploy.md quotes the dry run of the shipped file from the record the dry run wrote
    (benchmarks/records/dry_run.json, compare's document), each figure by name."""
    from studies import headline

    text = read("docs/deploy.md")
    start, end = text.index(headline.DRY_BEGIN), text.index(headline.DRY_END) + len(headline.DRY_END)
    assert text[start:end] == headline.render_dry_run()
    record = json.load(open(os.path.join(ROOT, headline.DRY_RUN)))
    assert record["command"] == "lyapopt dry-run examples/tuned.json" and record["law_check"]["matches"]
    assert f"t_conv (the logged pose inside for good) {record['real']['t_conv']:.3f}" in text

"""Figures the front pages quote, rendered from the records they name (benchmarks/records/): the
README's headline table (:func:`render`) and docs/deploy.md's dry run (:func:`render_dry_run`, from
the record benchmarks/dry_run.py keeps of the dry run) and docs/tune.md's wall time of a run
(:func:`render_tune_wall`, from benchmarks/tune_wall.py's record). No figure is typed by hand;
tests/test_docs.py holds each block equal to its render.

    python -m studies.headline --write   # rewrite both blocks from the records
"""

from __future__ import annotations

import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BEGIN, END = "<!-- headline table -->", "<!-- end headline table -->"
RETUNE = "benchmarks/records/firmware_retune.json"
PAPER = "benchmarks/records/reproduce_paper.json"
DRY_RUN = "benchmarks/records/dry_run.json"
DRY_BEGIN, DRY_END = "<!-- dry_run figures -->", "<!-- end dry_run figures -->"
TUNE_WALL = "benchmarks/records/tune_wall.json"
LAW_TABLE = "benchmarks/records/law_table.json"
WALL_BEGIN, WALL_END = "<!-- tune_wall figures -->", "<!-- end tune_wall figures -->"
WALL_RUNS = {
    "fresh": "the default, no compile cache",
    "after": "`--report-after-search`, no compile cache",
    "warm": "the default, its compile cache filled by a run before",
}
ROBOTS = ("burger", "burger-instant", "burger-ros1")


def records() -> dict:
    """The records the table is rendered from, by path."""
    return {path: json.load(open(os.path.join(ROOT, path))) for path in (RETUNE, PAPER, LAW_TABLE)}


def _ranked(law: str) -> bool:
    """The shipped file's row and each tuned peer's (the gradient law with another V is not a peer)."""
    return "(shipped)" in law or ("(tuned)" in law and not law.startswith("gradient"))


def law_ranking(record: dict, starts: str = "ring32") -> list[dict]:
    """The gradient-flow law of the shipped file and each tuned peer from ``starts``, best first:
    fewer runs that did not converge, then the shorter median t_conv (the fastest law that
    converges is the one a user picks)."""
    rows = [r for r in record["rows"] if r["starts"] == starts and _ranked(r["law"])]
    return sorted(rows, key=lambda r: (r["runs"] - r["converged"], r["median_t_conv"] or float("inf")))


def _rank_row(record: dict) -> str:
    ranked = law_ranking(record)
    place = next(i for i, r in enumerate(ranked) if r["law"].startswith("gradient")) + 1

    def cell(r: dict) -> str:
        median = "none" if r["median_t_conv"] is None else f"{r['median_t_conv']:.2f} s"
        return f"{r['law'].split(' ')[0]} {r['converged']}/{r['runs']}, median {median}"

    return (
        f"| the gradient-flow law among the peers tuned as it was (`lyapopt tune --law`), {len(record['seeds'])} seeds, "
        f"ring32 in the field | ranks {place} of {len(ranked)} (converged first, then median): "
        f"{'; '.join(cell(r) for r in ranked)} (docs/results.md) | `{LAW_TABLE}` |"
    )


def _field_row(row: dict, seeds: int) -> str:
    converged = "32/32 on every seed" if row["all_converged"] else "not every start"
    inside = "every stop inside the tolerance" if row["all_inside"] else "not every stop inside"
    return (
        f"| `examples/tuned.json` on `{row['robot']}` in the field, {seeds} seeds | {converged}; median "
        f"{row['median_mean']:.2f} +- {row['median_sd']:.2f} s, worst {row['worst']:.2f} s; {inside}, "
        f"farthest rest {row['farthest_rest_mm']:.1f} mm | `{RETUNE}` |"
    )


def _held_everywhere(plants: dict, names: list[str]) -> int:
    rows = [plants[n]["observations"] for n in names]
    return sum(all(r[i]["holds"] is True for r in rows) for i in range(len(rows[0])))


def render(docs: dict | None = None) -> str:
    """The block between BEGIN and END, markers included."""
    docs = docs or records()
    retune, paper = docs[RETUNE], docs[PAPER]
    kept = {r["robot"]: r for r in retune["table"] if r["file"] == "kept"}
    lines = [BEGIN, "| what | measured | record |", "|---|---|---|"]
    lines += [_field_row(kept[name], len(kept[name]["seeds"])) for name in ROBOTS]
    plants = paper["plants"]
    phases = [n for n in plants if n.startswith("ROS 2 burger, phase")]
    total = len(plants["ideal"]["observations"])
    lines.append(
        f"| the paper's {total} observations (its presets P1..P4, the published stop rule) | "
        f"{_held_everywhere(plants, ['ideal'])} hold on the ideal box, {_held_everywhere(plants, phases)} "
        f"on the ROS 2 Burger at every motor phase (docs/paper.md) | `{PAPER}` |"
    )
    lines.append(_rank_row(docs[LAW_TABLE]))
    lines.append(END)
    return "\n".join(lines)


def render_dry_run(record: dict | None = None) -> str:
    """docs/deploy.md's paragraph on the dry run of the shipped file, markers included."""
    r = record or json.load(open(os.path.join(ROOT, DRY_RUN)))
    real, sim, dev = r["real"], r["simulated"], r["deviation"]
    return "\n".join([
        DRY_BEGIN,
        f"Measured with `{r['command']}` on {r['date']} (the record `{DRY_RUN}`, which "
        "`benchmarks/dry_run.py` keeps of the dry run's own `compare.json`): the node logs "
        f"\"{r['stop_line']}\". `lyapopt compare` on its trial gives t_stop {real['t_stop']:.3f} s real "
        f"against {sim['t_stop']:.3f} s simulated, t_conv (the logged pose inside for good) "
        f"{real['t_conv']:.3f} against {sim['t_conv']:.3f} s, the robot at rest "
        f"{1000 * real['final_error']:.2f} mm from the goal ({1000 * sim['final_error']:.2f} mm simulated), "
        f"and the paths within {1000 * dev['max_m']:.2f} mm of each other (rms {1000 * dev['rms_m']:.2f} mm).",
        DRY_END,
    ])


def render_tune_wall(record: dict | None = None) -> str:
    """docs/tune.md's table of the wall time of ``lyapopt tune --budget-s 60``, markers included."""
    r = record or json.load(open(os.path.join(ROOT, TUNE_WALL)))
    lines = [
        WALL_BEGIN,
        f"Measured with `benchmarks/tune_wall.py` on {r['date']}, {r['cores']} cores (the record `{TUNE_WALL}`), "
        f"`{r['command']}` in a fresh process each, timed around the process:",
        "",
        "| run | whole command | search | report after it | thread beside the search | generations | best objective |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, what in WALL_RUNS.items():
        run, sec = r["runs"][key], r["runs"][key]["seconds"]
        ahead = "-" if sec["report_ahead"] is None else f"{sec['report_ahead']:.1f} s"
        lines.append(
            f"| {what} | {run['whole_s']:.1f} s | {sec['search']:.1f} s | {sec['report']:.1f} s | {ahead} | "
            f"{run['generations']} | {run['best_objective']:.4f} s |"
        )
    return "\n".join([*lines, WALL_END])


BLOCKS = ((os.path.join(ROOT, "README.md"), BEGIN, END, render),
          (os.path.join(ROOT, "docs", "deploy.md"), DRY_BEGIN, DRY_END, render_dry_run),
          (os.path.join(ROOT, "docs", "tune.md"), WALL_BEGIN, WALL_END, render_tune_wall))  # fmt: skip


def write() -> None:
    """Rewrite every block from its records."""
    for path, begin, end_marker, make in BLOCKS:
        text = open(path).read()
        start, end = text.index(begin), text.index(end_marker) + len(end_marker)
        with open(path, "w") as fh:
            fh.write(text[:start] + make() + text[end:])


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        write()
    else:
        print(render())

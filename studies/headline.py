"""The README's headline table, rendered from the records it names (benchmarks/records/): no
figure is typed by hand; tests/test_docs.py holds the README's block equal to :func:`render`.

    python -m studies.headline --write   # rewrite the block in README.md from the records
"""

from __future__ import annotations

import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BEGIN, END = "<!-- headline table -->", "<!-- end headline table -->"
RETUNE = "benchmarks/records/firmware_retune.json"
PAPER = "benchmarks/records/reproduce_paper.json"
ROBOTS = ("burger", "burger-instant", "burger-ros1")


def records() -> dict:
    """The records the table is rendered from, by path."""
    return {path: json.load(open(os.path.join(ROOT, path))) for path in (RETUNE, PAPER)}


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
    lines.append(END)
    return "\n".join(lines)


def write(path: str = os.path.join(ROOT, "README.md")) -> None:
    text = open(path).read()
    start, end = text.index(BEGIN), text.index(END) + len(END)
    with open(path, "w") as fh:
        fh.write(text[:start] + render() + text[end:])


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        write()
    else:
        print(render())

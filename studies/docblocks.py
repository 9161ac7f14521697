"""The tables of docs/paper.md and docs/results.md that come from the benchmarks' committed
records (benchmarks/records/), generated so that every number they quote is one a script
produced: reproduce_paper.py (reproduce_paper.json), realism_table.py (realism_table.json),
stops.py (stops.json), flow_time_vs_tuned.py (flow_time_vs_tuned.json) and wheel_dynamics.py
(wheel_dynamics.json, the tables of docs/robot-profile.md). Each block sits between
the markers ``<!-- record:name:begin -->`` and ``<!-- record:name:end -->`` of its page.
``python -m studies.docblocks --write`` rewrites them from the records; tests/test_paper.py
and tests/test_results_doc.py check that they are current."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
from typing import Any, Callable

from .observations import verdict

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RECORDS = {
    name: os.path.join("benchmarks", "records", f"{name}.json")
    for name in (
        "reproduce_paper", "realism_table", "stops", "flow_time_vs_tuned", "wheel_dynamics", "law_table", "lag_stop",
        "limits_why",
    )  # fmt: skip
}
PRESETS = ("P1", "P2", "P3", "P4")
MODES = ("sampling", "continuous")


def marker(name: str, end: bool = False) -> str:
    """``name`` is ``record:block``, e.g. ``reproduce_paper:presets``."""
    return f"<!-- {name}:{'end' if end else 'begin'} -->"


def _num(v: Any) -> float:
    return math.inf if v is None else float(v)


def seconds(v: Any) -> str:
    v = _num(v)
    return f"{v:.2f} s" if math.isfinite(v) else "none"


def _pct(v: Any) -> str:
    v = _num(v)
    if math.isnan(v):
        return "n/a"
    return f"{100 * v:+.1f} %" if math.isfinite(v) else "P2 never"


def _mm(v: Any) -> str:
    v = _num(v)
    return f"{1e3 * v:.1f} mm" if math.isfinite(v) else "never within 2/3"


def _pair(m: dict, key: str, fmt: Callable) -> str:
    return " / ".join(fmt(m[key.format(mode=mode)]) for mode in MODES)


FORMATS: dict[str, Callable[[dict], str]] = {
    "all_converge": lambda m: "not converged: " + (", ".join(m["not_converged"]) or "none"),
    "P1.sampling_faster": lambda m: f"{seconds(m['t_conv_sampling'])} / {seconds(m['t_conv_continuous'])}",
    "P1.sampling_more_curved": lambda m: (
        f"length / chord {m['length_over_chord_sampling']:.3f} / {m['length_over_chord_continuous']:.3f}"
    ),
    "P1.continuous_along_diagonal": lambda m: f"{_mm(m['off_line_m'])} off the line",
    "P2.more_chattering": lambda m: (
        f"P1 {_pair(m, 'chattering_P1_{mode}', '{:.3f}'.format)}, P2 {_pair(m, 'chattering_P2_{mode}', '{:.3f}'.format)} m/s^2"
    ),
    "P2.slower": lambda m: (
        f"P1 {_pair(m, 't_conv_P1_{mode}', seconds)}, P2 {_pair(m, 't_conv_P2_{mode}', seconds)} "
        f"({_pair(m, 'lengthening_{mode}', _pct)})"
    ),
    "P3.x1_then_x2": lambda m: f"x1 {_pair(m, 't_x1_{mode}', seconds)}, x2 {_pair(m, 't_x2_{mode}', seconds)}",
    "P3.sampling_slower": lambda m: f"{seconds(m['t_conv_sampling'])} / {seconds(m['t_conv_continuous'])}",
    "inputs_within_bounds": lambda m: (
        f"applied {m['max_u1']:.3f} m/s, {m['max_u2']:.3f} rad/s; the law asked {m['raw_max_u1']:.3f}, {m['raw_max_u2']:.3f}"
    ),
    "less_zigzag_with_valpha": lambda m: " and ".join(
        " / ".join(f"{1e3 * m[f'zigzag_{p}_{mode}']:.1f}" for p in ("P1", "P3", "P4")) + " mm" for mode in MODES
    ),
}
FORMATS["P4.x1_then_x2"] = FORMATS["P3.x1_then_x2"]
FORMATS["P4.sampling_slower"] = FORMATS["P3.sampling_slower"]
# what each cell of the observation table shows (sampling / continuous where there are two)
READS = {
    "all_converge": "within the horizon",
    "P1.sampling_faster": "t_conv sampling / continuous",
    "P1.sampling_more_curved": "of the period-mean path, sampling / continuous",
    "P1.continuous_along_diagonal": "the period-mean path, from a third of the distance on",
    "P2.more_chattering": "sampling / continuous",
    "P2.slower": "t_conv sampling / continuous (P2 against P1)",
    "P3.x1_then_x2": "settled within 10 % of the start, sampling / continuous",
    "P4.x1_then_x2": "settled within 10 % of the start, sampling / continuous",
    "P3.sampling_slower": "t_conv sampling / continuous",
    "P4.sampling_slower": "t_conv sampling / continuous",
    "inputs_within_bounds": "largest over the eight runs",
    "less_zigzag_with_valpha": "P1 / P3 / P4 in the first 10 s, sampling and continuous",
}


def observation_table(record: dict) -> str:
    ideal = record["plants"]["ideal"]["observations"]
    burger = record["plants"]["burger"]["observations"]
    lines = [
        "| observation | claim | measured as | ideal | burger |",
        "|---|---|---|---|---|",
    ]
    for a, b in zip(ideal, burger):
        oid = a["id"].split("@")[0]
        fmt = FORMATS[oid]
        lines.append(
            f"| `{oid}` | {a['claim']} | {READS[oid]} | **{verdict(a['holds'])}**: {fmt(a['measured'])} "
            f"| **{verdict(b['holds'])}**: {fmt(b['measured'])} |"
        )
    return "\n".join(lines) + "\n"


def _t_conv(plant: dict, key: str) -> str:
    if "measures" in plant:
        return seconds(plant["measures"][key]["t_conv"])
    values = [_num(s[key]["t_conv"]) for s in plant["per_seed"]]
    finite = [v for v in values if math.isfinite(v)]
    return f"{len(finite)}/{len(values)} seeds" + (f", mean {sum(finite) / len(finite):.2f} s" if finite else "")


def plants_table(record: dict) -> str:
    """t_conv of every run on every plant, and which observations hold there."""
    plants = record["plants"]
    ids = [r["id"].split("@")[0] for r in plants["ideal"]["observations"]]
    head = "| plant | " + " | ".join(f"{p} {m[0]}" for p in PRESETS for m in MODES) + " | holds |"
    lines = [head, "|---" * (2 + 2 * len(PRESETS)) + "|"]
    for name, plant in plants.items():
        cells = [_t_conv(plant, f"{p}/{m}") for p in PRESETS for m in MODES]
        held = [i + 1 for i, r in enumerate(plant["observations"]) if r["holds"] is True]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {', '.join(map(str, held)) or '-'} |")
    legend = ", ".join(f"{i + 1} `{oid}`" for i, oid in enumerate(ids))
    return "\n".join(lines) + f"\n\nObservations by number: {legend}.\n"


def restored_table(record: dict) -> str:
    lines = ["| base | observation that does not hold there | plants on which it holds |", "|---|---|---|"]
    for base, restored in record["restored_by"].items():
        for oid, names in restored.items():
            lines.append(f"| {base} | `{oid}` | {'; '.join(names) or 'none'} |")
    return "\n".join(lines) + "\n"


def presets_table(record: dict) -> str:
    """The long-horizon t_conv of the presets for docs/results.md."""
    plants = record["plants"]
    labels = {"ideal": "ideal 0.5 ms", "ideal, 0.1 ms": "ideal 0.1 ms", "burger": "burger", "burger, instant wheels": "burger-instant"}
    cols = [(n, label) for n, label in labels.items() if n in plants]
    head = "| preset | " + " | ".join(f"{label} {m}" for _, label in cols for m in MODES) + " |"
    lines = [head, "|---" * (1 + 2 * len(cols)) + "|"]
    for p in PRESETS:
        cells = [_t_conv(plants[n], f"{p}/{m}") for n, _ in cols for m in MODES]
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _markdown(head: list[str], rows: list[list[str]]) -> str:
    """A markdown table: the header, its rule, one line per row."""
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows]) + "\n"


def _seconds3(v: Any) -> str:
    v = _num(v)
    return f"{v:.3f} s" if math.isfinite(v) else "none"


def realism_table(record: dict) -> str:
    """realism_table.py's rows: each imperfection on each base profile, both modes; the noisy
    rows as mean +- sd over their seeds."""
    head = ["imperfection", "plant", "mode", "t_conv", "final error, mm", "path, m", "chattering, m/s^2", "saturated"]

    def cell(r: dict, key: str, fmt: str, scale: float = 1.0) -> str:
        v = fmt.format(scale * r[key])
        if r["seeds"] > 1:
            sd = _num(r[f"{key}_sd"])
            v += " +- " + (fmt.format(scale * sd) if math.isfinite(sd) else "inf")
        return v

    def t_conv(r: dict) -> str:
        if r["seeds"] > 1 and r["converged"] < r["seeds"]:
            return f"{r['converged']}/{r['seeds']} seeds"
        return cell(r, "t_conv", "{:.3f}") + " s" if r["seeds"] > 1 else _seconds3(r["t_conv"])

    rows = [
        [r["imperfection"], r["profile"], r["mode"], t_conv(r), cell(r, "final_error", "{:.1f}", 1e3),
         cell(r, "path_length", "{:.3f}"), cell(r, "chattering", "{:.3f}"), cell(r, "saturated_fraction", "{:.3f}")]  # fmt: skip
        for r in record["rows"]
    ]
    return _markdown(head, rows)


def _pm(mean: Any, sd: Any) -> str:
    mean, sd = _num(mean), _num(sd)
    return f"{mean:.3f} +- {sd:.3f} s" if math.isfinite(mean) and math.isfinite(sd) else "none"


def stops_table(record: dict) -> str:
    """stops.py's rows: where the file's controller rests, under its stop rule and stopping at once."""
    head = ["stop rule", "plant wheels", "stops resting inside", "farthest / 99th percentile stop", "median t_conv",
            "worst t_conv", "median stop decision"]  # fmt: skip
    rows = [
        [r["rule"], r["wheels"], f"{100 * r['stops_inside']:.1f} % of {r['runs']}",
         f"{r['worst_stop_error_mm']:.2f} / {r['p99_stop_error_mm']:.2f} mm", _pm(r["median_t_conv"], r["median_t_conv_sd"]),
         _pm(r["worst_t_conv"], r["worst_t_conv_sd"]), f"{r['median_t_stop']:.3f} s"]  # fmt: skip
        for r in record["rows"]
    ]
    return _markdown(head, rows)


def tuned_table(record: dict) -> str:
    """flow_time_vs_tuned.py's first row, the tuned V at its own gains, on each plant."""
    row = record["rows"][0]
    head = ["plant", "seeds", "converged", "median t_conv", "worst t_conv", "final distance, median / largest"]
    rows = []
    for plant in ("ideal", "burger", "burger+field"):
        m = row[plant]
        if m["seeds"] > 1:
            cells = [
                f"{m['converged']:.2f} +- {m['converged_sd']:.2f} / {m['starts']}",
                _pm(m["median_t_conv"], m["median_t_conv_sd"]),
                _pm(m["worst_t_conv"], m["worst_t_conv_sd"]),
                f"{m['median_final_mm']:.2f} +- {m['median_final_mm_sd']:.2f} / {m['max_final_mm']:.2f} +- {m['max_final_mm_sd']:.2f} mm",
            ]
        else:
            cells = [
                f"{m['converged']:.0f} / {m['starts']}",
                _seconds3(m["median_t_conv"]),
                _seconds3(m["worst_t_conv"]),
                f"{m['median_final_mm']:.2f} / {m['max_final_mm']:.2f} mm",
            ]
        rows.append([plant, str(m["seeds"]), *cells])
    return _markdown(head, rows)


def _tconv_pair(m: dict, sd: bool) -> str:
    """median / worst t_conv of a wheel_dynamics summary; with ``sd`` each +- its spread."""
    if sd:
        return f"{_pm(m['median_t_conv'], m['median_t_conv_sd'])} / {_pm(m['worst_t_conv'], m['worst_t_conv_sd'])}"
    return f"{_seconds3(m['median_t_conv'])} / {_seconds3(m['worst_t_conv'])}"


def wheel_closed_loop_table(record: dict) -> str:
    """wheel_dynamics.py's closed loop: the tuned file on each wheel structure, told or not."""
    head = ["plant", "the controller's profile", "no noise: converged, median / worst t_conv",
            "field (seeds 0..3): converged, median / worst t_conv", "field: median ratio"]  # fmt: skip
    rows = [
        [r["plant"], r["controller"], f"{r['no noise']['converged']:.0f}, {_tconv_pair(r['no noise'], False)}",
         f"{r['field']['converged']:.2f} +- {r['field']['converged_sd']:.2f}, {_tconv_pair(r['field'], True)}",
         f"{_num(r['field']['median_ratio']):.2f}"]  # fmt: skip
        for r in record["closed_loop"]
    ]
    return _markdown(head, rows)


def wheel_experiment1_table(record: dict) -> str:
    """wheel_dynamics.py's experiment 1: P1 on each structure, t_conv and the distance off the line."""
    head = ["plant", "sampling t_conv", "sampling: off the line", "continuous t_conv", "continuous: off the line"]
    rows = [
        [r["plant"], *(f(r[mode][k]) for mode in MODES for k, f in (("t_conv", seconds), ("off_line", _mm)))]
        for r in record["experiment1"]
    ]
    return _markdown(head, rows)


def _fitted(v: Any) -> str:
    return "none" if v is None else f"{v:.3g}"


def wheel_identification_table(record: dict) -> str:
    """wheel_dynamics.py's identification: window rms error (mm) of each structure's fit to each
    recording, the best in bold, the fitted fields in brackets."""
    ident = record["identification"]
    structures = list(next(iter(ident.values()))["fits"])
    rows = []
    for truth, row in ident.items():
        cells = []
        for name in structures:
            fit = row["fits"][name]
            if "failed" in fit:
                cells.append("failed")
                continue
            cell = f"{1e3 * fit['window_rms_error_m']:.2f}"
            if name == row["best"]:
                cell = f"**{cell}**"
            if fit["fitted"]:
                cell += " (" + ", ".join(_fitted(v) for v in fit["fitted"].values()) + ")"
            cells.append(cell)
        rows.append([truth, *cells])
    return _markdown(["recording \\ fitted", *structures], rows)


def law_table(record: dict) -> str:
    """law_table.py's rows: each law, at its default gains and tuned, from ring32 and the held-out
    starts in the field, seeds x starts pooled."""
    head = ["law", "starts", "converged (per seed)", "median t_conv", "worst t_conv", "rests inside",
            "median ratio to the reference"]  # fmt: skip
    rows = [
        [r["law"], r["starts"], f"{r['converged']}/{r['runs']} ({', '.join(map(str, r['per_seed_converged']))})",
         _seconds3(r["median_t_conv"]), _seconds3(r["worst_t_conv"]), f"{100 * r['stops_inside']:.1f} %",
         "none" if r["median_ratio"] is None else f"{r['median_ratio']:.2f}"]  # fmt: skip
        for r in record["rows"]
    ]
    return _markdown(head, rows)


def law_verdict(record: dict) -> str:
    """The sentences that read law_table.py's record: each law's converged count, median and worst
    t_conv from ring32 and the held-out starts, by the record's names."""
    rows = {(r["law"], r["starts"]): r for r in record["rows"]}

    def said(law: str, starts: str) -> str:
        r = rows[(law, starts)]
        worst = f", worst {_seconds3(r['worst_t_conv'])}" if r["converged"] == r["runs"] else ""
        return f"{r['converged']}/{r['runs']} converge, median {_seconds3(r['median_t_conv'])}{worst}"

    lines = []
    for starts, where in (("ring32", "From ring32"), ("held-out", "From the held-out starts")):
        laws = [law for law, s in rows if s == starts and ("(tuned)" in law or "(shipped)" in law)]
        lines.append(f"{where}: " + "; ".join(f"{law.replace(' (tuned)', '')} {said(law, starts)}" for law in laws) + ".")
    defaults = [law for law, s in rows if s == "ring32" and "(default)" in law]
    lines.append(
        "At their default gains, from ring32: "
        + "; ".join(f"{law.split(' ')[0]} {rows[(law, 'ring32')]['converged']}/{rows[(law, 'ring32')]['runs']}" for law in defaults)
        + "."
    )
    return "\n".join(lines) + "\n"


def lag_stop_table(record: dict) -> str:
    """lag_stop.py's rows: the shipped file's stop rule, and it with more allowance, under wheel lags
    the controller is not told of, ring32 x seeds pooled."""
    head = ["stop rule", "plant's wheel lag", "converged", "median / worst t_conv", "rests inside",
            "out in heading alone / in position", "largest heading at rest"]  # fmt: skip
    rows = [
        [r["rule"], f"{r['lag']:g} s", f"{r['converged']}/{r['runs']}",
         f"{_seconds3(r['median_t_conv'])} / {_seconds3(r['worst_t_conv'])}", f"{100 * r['stops_inside']:.1f} %",
         f"{r['out_in_heading_only']} / {r['out_in_position']}", f"{r['largest_rest_heading']:.3f} rad"]  # fmt: skip
        for r in record["rows"]
    ]
    return _markdown(head, rows)


def limits_table(record: dict) -> str:
    """limits_why.py's rows: the shipped file with one limit of the Burger changed at a time, in
    its profile and in the plant alike, ring32 x seeds pooled."""
    head = ["robot", "wheel speed limit", "converged", "median t_conv (sd over seeds)", "worst t_conv",
            "reference median", "median ratio", "least saturated fraction"]  # fmt: skip
    rows = [
        [r["row"], f"{r['wheel_speed_limit']:.3f} m/s", f"{r['converged']}/{r['runs']}",
         f"{r['median_t_conv']:.3f} +- {r['median_t_conv_sd']:.3f} s", f"{r['worst_t_conv']:.3f} s",
         f"{r['median_reference']:.3f} s", f"{r['median_ratio']:.3f}", f"{r['min_saturated_fraction']:.3f}"]  # fmt: skip
        for r in record["rows"]
    ]
    return _markdown(head, rows)


# block name (record:block) -> (page, render); the record is the name's first part
BLOCKS: dict[str, tuple[str, Callable[[dict], str]]] = {
    "reproduce_paper:observations": ("docs/paper.md", observation_table),
    "reproduce_paper:plants": ("docs/paper.md", plants_table),
    "reproduce_paper:restored": ("docs/paper.md", restored_table),
    "reproduce_paper:presets": ("docs/results.md", presets_table),
    "realism_table:realism": ("docs/results.md", realism_table),
    "stops:tuned": ("docs/results.md", stops_table),
    "flow_time_vs_tuned:tuned": ("docs/results.md", tuned_table),
    "law_table:laws": ("docs/results.md", law_table),
    "law_table:verdict": ("docs/results.md", law_verdict),
    "wheel_dynamics:closed_loop": ("docs/robot-profile.md", wheel_closed_loop_table),
    "wheel_dynamics:experiment1": ("docs/robot-profile.md", wheel_experiment1_table),
    "wheel_dynamics:identification": ("docs/robot-profile.md", wheel_identification_table),
    "lag_stop:rules": ("docs/robot-profile.md", lag_stop_table),
    "limits_why:rows": ("docs/results.md", limits_table),
}


def record_of(block: str) -> str:
    return block.split(":")[0]


def read_record(path: str) -> dict:
    """A benchmark's JSON object from a file: the whole file (a record written by --out), or its
    last line (a script's stdout kept whole, the object being its last line)."""
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return json.loads(text.strip().splitlines()[-1])


def load_record(name: str = "reproduce_paper") -> dict:
    """A committed record by name (RECORDS)."""
    return read_record(os.path.join(ROOT, RECORDS[name]))


def current(text: str, name: str) -> str:
    """The generated block ``name`` of a page (between its markers)."""
    m = re.search(re.escape(marker(name)) + r"\n(.*?)" + re.escape(marker(name, True)), text, flags=re.S)
    if not m:
        raise ValueError(f"no {marker(name)} ... {marker(name, True)} block")
    return m.group(1)


def replace(text: str, name: str, block: str) -> str:
    current(text, name)  # the markers must be there
    pattern = re.escape(marker(name)) + r"\n.*?" + re.escape(marker(name, True))
    return re.sub(pattern, lambda _: f"{marker(name)}\n{block}{marker(name, True)}", text, flags=re.S)


def render(block: str) -> str:
    page, fn = BLOCKS[block]
    return fn(load_record(record_of(block)))


def write(blocks: list[str] | None = None) -> None:
    """Rewrite ``blocks`` (default all) on their pages from the committed records."""
    for name in blocks or list(BLOCKS):
        path = os.path.join(ROOT, BLOCKS[name][0])
        with open(path, encoding="utf-8") as fh:
            text = replace(fh.read(), name, render(name))  # before the page is opened to be written
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="rewrite the blocks on their pages from the records")
    ap.add_argument("blocks", nargs="*", choices=[[], *BLOCKS], help="the blocks (default all)")
    args = ap.parse_args()
    if args.write:
        write(args.blocks)
    else:
        for name in args.blocks or BLOCKS:
            print(f"{BLOCKS[name][0]} {name}:\n{render(name)}")


if __name__ == "__main__":
    main()

"""What ``lyapopt tune`` prints and writes after its search: the report table within 100 columns,
the report JSON and the summary lines (docs/tune.md, "Outputs")."""

from __future__ import annotations

import json
import math

from controllers.laws import LAWS

from ._common import render

CHECKPOINTS = (60, 150, 300, 600)  # s, where the history is summarised

# the report's table on stdout, within 100 columns: (header, row key, format); every other field
# of a row (the robot, worst ratio, stop errors, largest inputs, ...) is in the --report JSON
TABLE_COLUMNS = (
    ("config", "config", "{}"),
    ("model", "model", "{}"),
    ("mode", "mode", "{}"),
    ("tol mm", "tol_position", "{:.0f}"),
    ("conv", None, "{}"),
    ("median s", "median_t_conv", "{:.2f}"),
    ("worst s", "worst_t_conv", "{:.2f}"),
    ("ratio", "median_ratio", "{:.2f}"),
    ("inside", "stops_inside", "{:.2f}"),
    ("chatter", "chattering", "{:.3g}"),
)


def report_table(rows: list[dict]) -> str:
    """The report's rows as an aligned table within 100 columns: converged / starts, the median and
    worst t_conv, the median ratio to the reference, the share of stops resting inside the
    tolerance and the chattering (m/s^2); "-" where a row has no value."""

    def cell(row: dict, key: str | None, fmt: str) -> str:
        if key is None:
            return f"{row['converged']}/{row['starts']}"
        value = row.get(key)
        if value is None:
            return "-"
        if key == "tol_position":
            value = 1000 * value
        return fmt.format(value) if not (isinstance(value, float) and math.isinf(value)) else "inf"

    heads = [h for h, _, _ in TABLE_COLUMNS]
    cells = [{h: cell(r, key, fmt) for h, key, fmt in TABLE_COLUMNS} for r in rows]
    return render(cells, "table", heads)


def report_document(rows, result, objective, opts, vfile_doc: dict, search: dict, seconds) -> dict:
    """The report JSON (docs/tune.md): the rows, the targets met, the tuned V and gains, the search,
    the best objective at each checkpoint of the budget, and the (search, report, report ahead) ``seconds``."""
    from controllers.tune import report

    budget_curve = {
        f"{s}": report.best_at(result.history, s) for s in CHECKPOINTS if s <= opts.budget_s * 1.001
    }
    return {
        "rows": report.json_rows(rows),
        "targets_met": report.targets_met(rows, objective.profile),
        **tuned_section(vfile_doc),
        "search": search,
        "best_objective_at_s": budget_curve,
        # report: after the search; report_ahead: its thread beside the search (None: not run)
        "seconds": {
            "search": round(seconds[0], 3),
            "report": round(seconds[1], 3),
            "report_ahead": None if seconds[2] is None else round(seconds[2], 3),
        },
    }


def tuned_section(doc: dict) -> dict:
    """What the report says was tuned: the V file's controller section, V and J_X; a peer file's
    law and gains."""
    if "family" not in doc:
        return {"tuned": dict(doc["controller"])}
    return {
        "tuned": dict(doc["controller"]),
        "family": doc["family"],
        "params": doc["params"],
        **({"matrix": doc["matrix"]} if "matrix" in doc else {}),  # quadratic families
        "J": doc["J"],
    }


def write_json(path: str, doc: dict) -> None:
    with open(path, "w") as fh:
        json.dump(doc, fh, indent=2)
        fh.write("\n")


def print_init(result, args) -> None:
    """The --init file's own value on this objective beside the best (nothing without --init)."""
    if result.init_value:
        scored = ", ".join(f"{v:.4f} s ({m.value})" for m, v in result.init_value.items())
        print(f"--init {args.init} on this objective: {scored}; best {result.value:.4f} s")


def print_summary(rows, doc: dict, vfile_doc: dict, result, objective, opts, args, paths, seconds) -> None:
    """The report table and the tuned configuration, the warm start's objective, the best by budget,
    the targets and the wall time (search, report ``seconds``) on stdout."""
    search_s, report_s, _ = seconds
    print(report_table(rows), end="")
    if "family" in vfile_doc:
        c = vfile_doc["controller"]
        tuned = (
            f"tuned ({c['mode']}): gamma = {c['gamma']:.4g}, k1 = {c['k1']:.4g}, k2 = {c['k2']:.4g}, "
            f"eps = {2 * math.pi / c['omega']:.4g} s, J = {vfile_doc['J']:.4f}"
        )
    else:
        c = vfile_doc["controller"]
        gains = LAWS[c["law"]].gains_type._fields
        tuned = f"tuned {c['law']}: " + ", ".join(f"{k} = {c[k]:.4g}" for k in gains)
    print(
        f"\n{tuned}; objective {result.value:.4f} s "
        f"({objective.statistic}, T = {objective.horizon:g} s) after {result.generations} generations, "
        f"{doc['search']['runs']} runs in {result.seconds:.0f} s"
    )
    print_init(result, args)
    print("best objective by budget: " + ", ".join(f"{k} s: {v:.4f}" for k, v in doc["best_objective_at_s"].items()))
    print("targets: " + ", ".join(f"{m} {'met' if ok else 'NOT met'}" for m, ok in doc["targets_met"].items()))
    print(f"wall time: search {search_s:.0f} s (budget {opts.budget_s:g} s), report {report_s:.0f} s")
    print("wrote " + ", ".join(paths[k] for k in ("out", "report", "history", "plot")))

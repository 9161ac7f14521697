"""Re-simulate the report of a tuned V file with the simulator as it is now: the rows ``lyapopt
tune`` wrote beside the file (the tuned law, P1..P4 and the polar baselines under the ideal box,
the tuning profile and the field), from the file's own V and gains, under tune's default objective
(``lyapopt_cli.default_search``). The search's own record in the report (generations,
budget, best objective) is kept; the rows and the targets are replaced, and the changed median
and worst times are printed.

    python benchmarks/report_rows.py [--V examples/tuned.json] [--report examples/tuned.report.json]
        [--tune-flag=--family=quadratic ...]

The last line is one JSON object {"changed": [[config, model, old median, new median, old worst,
new worst], ...]}.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

import numpy as np


def main() -> None:
    import lyapopt

    lyapopt.configure()
    from controllers.spec import file_spec
    from controllers.tune import report
    from controllers.tune.space import Configs
    from lyapopt import vfile
    from lyapopt_cli import default_search

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--V", default="examples/tuned.json")
    ap.add_argument("--report", default=None, help="default: the V file's stem + .report.json")
    ap.add_argument("--tune-flag", action="append", default=[], help="a flag of lyapopt tune the file was tuned with")
    args = ap.parse_args()
    path = args.report or args.V.removesuffix(".json") + ".report.json"
    vf = vfile.load(args.V)
    c = file_spec(vf)
    g = c.gains
    with open(path) as f:
        doc = json.load(f)
    _, objective, _ = default_search(*args.tune_flag)
    objective = dataclasses.replace(objective, horizon=doc["search"]["report_horizon"])
    configs = Configs(
        {k: np.asarray(v)[None] for k, v in vf.params.items()},
        *(np.array([v]) for v in (g.gamma, g.k1, g.k2, g.omega, 2 * math.pi / g.omega)),
    )
    rows = report.report_rows(objective, configs, c.mode.value, horizon=objective.horizon)
    old = {(r["config"], r["model"]): r for r in doc["rows"]}
    changed = []
    for r in report.json_rows(rows):
        o = old.get((r["config"], r["model"]), {})
        if (o.get("median_t_conv"), o.get("worst_t_conv")) != (r["median_t_conv"], r["worst_t_conv"]):
            changed.append([r["config"], r["model"], o.get("median_t_conv"), r["median_t_conv"],
                            o.get("worst_t_conv"), r["worst_t_conv"]])  # fmt: skip
            print(f"{r['config']:>22} {r['model']:>8}: median {o.get('median_t_conv')} -> {r['median_t_conv']}, "
                  f"worst {o.get('worst_t_conv')} -> {r['worst_t_conv']}")  # fmt: skip
    doc["rows"] = report.json_rows(rows)
    doc["targets_met"] = report.targets_met(rows, objective.profile)
    with open(path, "w") as f:
        json.dump(doc, f, indent=2)
        f.write("\n")
    print(f"wrote {path}; targets: {doc['targets_met']}")
    print(json.dumps({"changed": changed}))


if __name__ == "__main__":
    main()

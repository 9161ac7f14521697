"""Heading at rest under a wheel lag the controller is not told of (docs/robot-profile.md, "A wheel
lag"): the shipped file in the field with a first-order lag of each wheel's speed (0, 0.05 and
0.1 s), under its own stop rule (its look again at rest, settle 0.5 s), a shorter settle time,
none, and none with a longer latency allowance and a wider heading margin. Not a timing
benchmark: closed-loop results.

    python benchmarks/lag_stop.py [--V examples/tuned.json] [--seeds 4] [--out benchmarks/records/lag_stop.json]

Each row: ring32 x the seeds, pooled (``controllers.evaluation.evaluate_file``, as ``lyapopt
evaluate FILE --field --wheel-time-constant TAU --seeds N`` runs it): converged, median and worst
t_conv, the share of stops resting inside the tolerance, and how many rest outside it in heading
alone. Prints a line per row and, as the last line, one JSON object.
"""

from __future__ import annotations

import numpy as np

LAGS = (0.0, 0.05, 0.1)  # s
RULES = {  # the file's rule with these fields changed (None: as it is)
    "file's rule": {},
    "settle 0.3 s": {"settle": 0.3},
    "no look again (settle 0)": {"settle": 0.0},
    "settle 0, latency 0.1 s, heading margin 0.03 rad": {"settle": 0.0, "latency": 0.1, "heading_margin": 0.03},
}


def main() -> None:
    import lyapopt

    lyapopt.configure()
    from _output import (  # benchmarks/, the script's folder, is on sys.path
        emit,
        file_study_args,
        with_controller,
    )

    from controllers.evaluation import evaluate_file, plant_profile
    from lyapopt import vfile
    from lyapopt.jsonsafe import json_safe
    from lyapopt.stoprule import stop_rule_json

    args = file_study_args(__doc__)
    from controllers.spec import file_spec
    from controllers.starts import ring32

    vf = vfile.load(args.V)
    rule = file_spec(vf).stop
    rows = []
    for name, change in RULES.items():
        changed = with_controller(vf, stop=stop_rule_json(rule._replace(**change)))
        for lag in LAGS:
            robot = plant_profile(changed, field=True).replace(wheel_time_constant=lag)
            ev = evaluate_file(changed, ring32(), tuple(range(args.seeds)), robot=robot)
            pooled = ev.pooled()
            tol_p, tol_h = ev.tol
            rest_e = np.concatenate([r.metrics["final_error"] for r in ev.runs])
            rest_h = np.concatenate([r.metrics["final_heading"] for r in ev.runs])
            row = {
                "rule": name, "stop": stop_rule_json(rule._replace(**change)), "lag": lag,
                "runs": pooled["runs"], "converged": pooled["converged"], "median_t_conv": pooled["median_t_conv"],
                "worst_t_conv": pooled["worst_t_conv"], "stops_inside": pooled["stops_inside"],
                "out_in_heading_only": int(np.sum((rest_h > tol_h) & (rest_e <= tol_p))),
                "out_in_position": int(np.sum(rest_e > tol_p)), "largest_rest_heading": float(rest_h.max()),
            }  # fmt: skip
            rows.append(row)
            print(
                f"{name:40s} lag {lag:.2f} s: {row['converged']}/{row['runs']}, median {row['median_t_conv']:.3f} s, "
                f"inside {100 * row['stops_inside']:.1f} %, out in heading only {row['out_in_heading_only']}, "
                f"in position {row['out_in_position']}",
                flush=True,
            )
    emit(json_safe({"V": args.V, "seeds": list(range(args.seeds)), "rows": rows}), args.out)


if __name__ == "__main__":
    main()

"""Where a V file's controller really stops: ring32 on the Burger in the field (10 ms command
latency, 1 mm pose noise, poses at 20 Hz) with instant wheels and with wheels that accelerate
at 1 m/s^2, over several noise seeds, under the file's stop rule and under the published rule
(stop at once). Per case: the share of stops whose true resting pose is inside the tolerance,
the largest and 99th-percentile true stop distance, the mean over seeds of the median and worst
t_conv (true pose inside for good) with their spread, and the median stop decision time. Not a
timing benchmark: closed-loop results (docs/math.md section 2, "Stopping").

    python benchmarks/stops.py [--V examples/tuned.json] [--seeds 8] [--T 60] [--out FILE]

Prints a table and, as the last line, one JSON object (also written to --out; the record
benchmarks/records/stops.json is the second table of docs/results.md, "The tuned controller").
"""

from __future__ import annotations

import argparse

import numpy as np


def _spread(values: np.ndarray) -> float:
    """The standard deviation over seeds; inf where a seed's value is (no NaN from inf - inf)."""
    return float(np.std(values)) if np.all(np.isfinite(values)) else float("inf")


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--V", default="examples/tuned.json")
    ap.add_argument("--seeds", type=int, default=8, help="noise seeds, >= 1 (default 8)")
    ap.add_argument("--T", type=float, default=60.0, help="horizon, s (default 60)")
    ap.add_argument("--out", default="", help="also write the JSON object to this file")
    args = ap.parse_args()
    if args.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {args.seeds}")
    return args


def case(
    c, starts: np.ndarray, kw: dict, rule_name: str, over: dict, wheels: str, accel, seeds: int, T: float
) -> dict:
    """The starts in the field with the file's profile's wheels at ``accel`` (None: instant),
    under the file's stop rule changed by ``over``, over noise seeds 0 to ``seeds`` - 1: the row."""
    from controllers import simulate
    from controllers.scoring import stop_summary
    from controllers.simulator import controller_settings
    from controllers.tune.objective import field_robot

    tol_p, tol_h = c.tol_position, c.tol_heading
    robot = field_robot(c.profile).replace(wheel_acceleration=accel)
    settings = controller_settings(c, robot, T, **over)
    per = {k: [] for k in ("t_conv", "t_stop", "final_error", "final_heading")}
    for seed in range(seeds):
        m, _ = simulate(settings, starts, seed=seed, **kw)
        for k in per:
            per[k].append(np.asarray(getattr(m, k)))
    t, t_stop, err, head = (np.array(per[k]) for k in per)
    stopped = np.isfinite(t_stop)
    pooled = stop_summary(t_stop.ravel(), err.ravel(), head.ravel(), tol_p, tol_h)
    median, worst = np.median(t, axis=1), np.max(t, axis=1)
    return {
        "rule": rule_name,
        "wheels": wheels,
        "robot": robot.name,
        "seeds": seeds,
        "runs": int(t.size),
        "stopped": pooled["stopped"],
        "stops_inside": pooled["stops_inside"],
        "worst_stop_error_mm": pooled["worst_stop_error"] * 1e3,
        "p99_stop_error_mm": float(np.quantile(err[stopped], 0.99) * 1e3) if stopped.any() else float("inf"),
        "worst_stop_heading": float(head[stopped].max()) if stopped.any() else float("inf"),
        "median_t_conv": float(np.mean(median)),
        "median_t_conv_sd": _spread(median),
        "worst_t_conv": float(np.mean(worst)),
        "worst_t_conv_sd": _spread(worst),
        "median_t_stop": float(np.mean(np.median(t_stop, axis=1))),
    }


def print_row(row: dict) -> None:
    print(
        f"{row['rule']:12s} {row['wheels']:8s} inside {100 * row['stops_inside']:6.2f} %  worst "
        f"{row['worst_stop_error_mm']:6.2f} mm  p99 {row['p99_stop_error_mm']:6.2f} mm  t_conv median "
        f"{row['median_t_conv']:.3f} +- {row['median_t_conv_sd']:.3f} s  worst {row['worst_t_conv']:.3f} "
        f"+- {row['worst_t_conv_sd']:.3f} s  t_stop median {row['median_t_stop']:.3f} s",
        flush=True,
    )


def main() -> None:
    import lyapopt

    lyapopt.configure()
    from controllers.scoring import vfile_arguments
    from controllers.spec import file_spec
    from controllers.starts import ring32
    from lyapopt import vfile
    from lyapopt.jsonsafe import json_safe
    from lyapopt.stoprule import IMMEDIATE

    args = parse_args()
    from _output import emit  # benchmarks/, the script's folder, is on sys.path

    vf = vfile.load(args.V)
    c = file_spec(vf)
    starts = ring32()
    n = len(starts)
    kw = vfile_arguments(vf, n)
    rows = []
    for rule_name, over in (("file's rule", {}), ("immediate", {"stop": IMMEDIATE})):
        for wheels, accel in (("instant", None), ("1 m/s^2", 1.0)):
            row = case(c, starts, kw, rule_name, over, wheels, accel, args.seeds, args.T)
            rows.append(row)
            print_row(row)
    tol_p, tol_h = c.tol_position, c.tol_heading
    emit(json_safe({"V": args.V, "T": args.T, "tol_position": tol_p, "tol_heading": tol_h, "starts": n, "rows": rows}), args.out)


if __name__ == "__main__":
    main()

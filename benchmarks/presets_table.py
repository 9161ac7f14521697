"""t_conv of the published presets P1..P4 in both modes at two controller periods, and what each
realism option changes (issue: simulator). Not a timing benchmark: a table of closed-loop results.

    python benchmarks/presets_table.py [--T 60] [--periods 0.0005 0.0001] [--realism-preset P3]

Prints two markdown tables and, as the last line, one JSON object with every number.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

import lyapopt
from controllers import Limits, Realism
from controllers.presets import simulate_preset

REALISM = {
    "ideal": (Realism(), False),
    "truncate 0.01": (Realism(truncate=True), False),
    "pose latency 10 ms": (Realism(pose_latency=0.01), False),
    "command latency 10 ms": (Realism(command_latency=0.01), False),
    "pose noise 1 mm, 0.01 rad": (Realism(pose_noise=0.001, heading_noise=0.01), False),
    "dead zone 0.01 m/s": (Realism(dead_zone=0.01), False),
    "diamond limits": (Realism(), True),
    "all of the above": (
        Realism(
            truncate=True,
            pose_latency=0.01,
            command_latency=0.01,
            pose_noise=0.001,
            heading_noise=0.01,
            dead_zone=0.01,
        ),
        True,
    ),
}


def run(name: str, mode: str, dt: float, horizon: float, realism=Realism(), diamond=False) -> dict:
    m, _ = simulate_preset(
        name,
        mode=mode,
        dt_ctrl=dt,
        horizon=horizon,
        realism=realism,
        limits=Limits(diamond=diamond),
        block=max(1, int(round(0.01 / dt))),
    )
    return {k: float(np.asarray(v)[0]) for k, v in m._asdict().items()}


def fmt(t: float) -> str:
    return f"{t:.3f} s" if math.isfinite(t) else "none"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--T", type=float, default=60.0)
    ap.add_argument("--periods", type=float, nargs="+", default=[5e-4, 1e-4])
    ap.add_argument("--realism-preset", default="P3")
    args = ap.parse_args()
    lyapopt.configure()
    t0 = time.perf_counter()
    table = {}
    print(f"t_conv from the published start, horizon {args.T:g} s ('none': not within the horizon)\n")
    head = "| preset | " + " | ".join(
        f"{m} {dt * 1e3:g} ms" for dt in args.periods for m in ("sampling", "continuous")
    )
    print(head + " |")
    print("|---" * (1 + 2 * len(args.periods)) + "|")
    for name in ("P1", "P2", "P3", "P4"):
        cells = []
        for dt in args.periods:
            for mode in ("sampling", "continuous"):
                r = run(name, mode, dt, args.T)
                table[f"{name} {mode} {dt:g}"] = r
                cells.append(fmt(r["t_conv"]))
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    realism = {}
    dt = args.periods[0]
    print(f"\n{args.realism_preset} at {dt * 1e3:g} ms with each realism option (published start)\n")
    print("| option | mode | t_conv | final error, m | path, m | chattering, m/s^2 | saturated |")
    print("|---|---|---|---|---|---|---|")
    for label, (real, diamond) in REALISM.items():
        for mode in ("sampling", "continuous"):
            r = run(args.realism_preset, mode, dt, args.T, real, diamond)
            realism[f"{label} {mode}"] = r
            print(
                f"| {label} | {mode} | {fmt(r['t_conv'])} | {r['final_error']:.4f} | {r['path_length']:.3f} | "
                f"{r['chattering']:.3f} | {r['saturated_fraction']:.3f} |",
                flush=True,
            )
    out = {"presets": table, "realism": realism, "seconds": time.perf_counter() - t0}
    finite = lambda d: {
        k: (v if not (isinstance(v, float) and math.isinf(v)) else None) for k, v in d.items()
    }
    out = {key: {k: finite(v) for k, v in part.items()} for key, part in out.items() if key != "seconds"}
    out["seconds"] = time.perf_counter() - t0
    print(json.dumps(out))


if __name__ == "__main__":
    main()

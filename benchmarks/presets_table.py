"""t_conv of the published presets P1..P4 in both modes at two controller periods, under the
``ideal`` box and the ``burger`` firmware path, and what each imperfection of a robot profile
changes on each (docs/robot-profile.md). Not a timing benchmark: a table of closed-loop results.

    python benchmarks/presets_table.py [--T 60] [--periods 0.0005 0.0001] [--realism-preset P3]

Prints two markdown tables and, as the last line, one JSON object with every number.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from controllers.presets import simulate_preset
from controllers.profiles import BURGER, IDEAL
from controllers.simulator import block_for

PROFILES = {"ideal": IDEAL, "burger": BURGER}

# each imperfection as fields of a profile, applied on top of ideal and of burger
IMPERFECTIONS: dict[str, dict] = {
    "none": {},
    "truncate 0.01": {"truncate": 0.01},
    "pose latency 10 ms": {"pose_latency": 0.01},
    "command latency 10 ms": {"command_latency": 0.01},
    "pose noise 1 mm, 0.01 rad": {"pose_noise": 0.001, "pose_heading_noise": 0.01},
    "poses at 20 Hz": {"pose_rate_hz": 20.0},
    "dead zone 0.01 m/s": {"dead_zone": 0.01},
    "wheel acceleration 2 m/s^2": {"wheel_acceleration": 2.0},
    "all of the above": {
        "truncate": 0.01, "pose_latency": 0.01, "command_latency": 0.01, "pose_noise": 0.001,
        "pose_heading_noise": 0.01, "pose_rate_hz": 20.0, "dead_zone": 0.01, "wheel_acceleration": 2.0,
    },
}  # fmt: skip


def run(name: str, mode: str, dt: float, horizon: float, robot=IDEAL) -> dict:
    m, _ = simulate_preset(
        name, mode=mode, dt_ctrl=dt, horizon=horizon, robot=robot, block=block_for(dt)
    )
    return {k: float(np.asarray(v)[0]) for k, v in m._asdict().items()}


def fmt(t: float) -> str:
    return f"{t:.3f} s" if math.isfinite(t) else "none"


def main() -> None:
    from lyapopt import configure

    configure()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--T", type=float, default=60.0)
    ap.add_argument("--periods", type=float, nargs="+", default=[5e-4, 1e-4])
    ap.add_argument("--realism-preset", default="P3")
    args = ap.parse_args()
    t0 = time.perf_counter()
    table = {}
    print(f"t_conv from the published start, horizon {args.T:g} s ('none': not within the horizon)\n")
    head = "| preset | profile | " + " | ".join(
        f"{m} {dt * 1e3:g} ms" for dt in args.periods for m in ("sampling", "continuous")
    )
    print(head + " |")
    print("|---" * (2 + 2 * len(args.periods)) + "|")
    for name in ("P1", "P2", "P3", "P4"):
        for pname, profile in PROFILES.items():
            cells = []
            for dt in args.periods:
                for mode in ("sampling", "continuous"):
                    r = run(name, mode, dt, args.T, profile)
                    table[f"{name} {pname} {mode} {dt:g}"] = r
                    cells.append(fmt(r["t_conv"]))
            print(f"| {name} | {pname} | " + " | ".join(cells) + " |", flush=True)
    realism = {}
    dt = args.periods[0]
    print(f"\n{args.realism_preset} at {dt * 1e3:g} ms, each imperfection on each profile (published start)\n")
    print("| imperfection | profile | mode | t_conv | final error, m | path, m | chattering, m/s^2 | saturated |")
    print("|---|---|---|---|---|---|---|---|")
    for label, fields in IMPERFECTIONS.items():
        for pname, profile in PROFILES.items():
            robot = profile.replace(**fields) if fields else profile
            for mode in ("sampling", "continuous"):
                r = run(args.realism_preset, mode, dt, args.T, robot)
                realism[f"{label} {pname} {mode}"] = r
                print(
                    f"| {label} | {pname} | {mode} | {fmt(r['t_conv'])} | {r['final_error']:.4f} | "
                    f"{r['path_length']:.3f} | {r['chattering']:.3f} | {r['saturated_fraction']:.3f} |",
                    flush=True,
                )
    finite = lambda d: {
        k: (v if not (isinstance(v, float) and math.isinf(v)) else None) for k, v in d.items()
    }
    out = {key: {k: finite(v) for k, v in part.items()} for key, part in (("presets", table), ("realism", realism))}
    out["seconds"] = time.perf_counter() - t0
    print(json.dumps(out))


if __name__ == "__main__":
    main()

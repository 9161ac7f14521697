"""What each imperfection of a robot changes: P3 from the published start (its gains and
tolerance, docs/math.md section 5) in both modes, each imperfection added to the plant of the
``ideal`` box, of ``burger`` (wheels at 1 m/s^2) and of ``burger-instant``; the controller
saturates with the base profile whatever the plant, as the node does; the published stop rule
(stop at once, as docs/paper.md runs the presets). Not a timing benchmark: closed-loop results,
the table of docs/results.md ("Realism"). The rows with pose noise are the mean and spread over
--seeds noise seeds (default 4); the others are deterministic, one run.

    python benchmarks/realism_table.py [--T 200] [--dt 0.0005] [--preset P3] [--out FILE]

Prints the markdown table on stderr and, as the last stdout line, one JSON object (also
written to --out; the record is benchmarks/records/realism_table.json).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

from controllers.presets import simulate_preset
from controllers.profiles import BURGER, BURGER_INSTANT, IDEAL
from controllers.simulator import block_for

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # studies/ sits beside benchmarks/

PROFILES = {"ideal": IDEAL, "burger": BURGER, "burger-instant": BURGER_INSTANT}

# each imperfection as fields of a profile, applied to the plant on top of each base profile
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
MODES = ("sampling", "continuous")
METRICS = ("t_conv", "final_error", "path_length", "chattering", "saturated_fraction")


def run(preset: str, mode: str, dt: float, horizon: float, base, plant, seeds: int) -> dict:
    """One run, or with pose noise the mean and spread (sd) over ``seeds`` noise seeds; a
    t_conv mean over seeds of which some never converge is none (inf), their count says so."""
    from lyapopt.stoprule import IMMEDIATE

    noisy = plant.pose.noise > 0 or plant.pose.heading_noise > 0
    per = []
    for seed in range(seeds if noisy else 1):
        m, _ = simulate_preset(
            preset, seed=seed, mode=mode, dt_ctrl=dt, horizon=horizon, robot=plant, controller_profile=base,
            stop=IMMEDIATE, block=block_for(dt),
        )  # fmt: skip
        per.append([float(np.asarray(getattr(m, k))[0]) for k in METRICS])
    per = np.array(per)
    out = {k: float(np.mean(per[:, i])) for i, k in enumerate(METRICS)}
    out["seeds"] = len(per)
    out["converged"] = int(np.isfinite(per[:, 0]).sum())
    if noisy:
        out.update({f"{k}_sd": float(np.std(per[:, i])) if np.all(np.isfinite(per[:, i])) else math.inf
                    for i, k in enumerate(METRICS)})  # fmt: skip
    return out


def main() -> None:
    from lyapopt import configure
    from lyapopt.jsonsafe import json_safe

    configure()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--T", type=float, default=200.0, help="horizon, s (default 200)")
    ap.add_argument("--dt", type=float, default=5e-4, help="controller period, s (default 0.0005)")
    ap.add_argument("--preset", default="P3", choices=("P1", "P2", "P3", "P4"))
    ap.add_argument("--seeds", type=int, default=4, help="noise seeds of the rows with pose noise, >= 1 (default 4)")
    ap.add_argument("--out", default="", help="also write the JSON object to this file")
    args = ap.parse_args()
    if args.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {args.seeds}")
    from _output import emit  # benchmarks/, the script's folder, is on sys.path

    from studies.docblocks import realism_table

    t0 = time.perf_counter()
    rows = []
    for label, fields in IMPERFECTIONS.items():
        for name, base in PROFILES.items():
            plant = base.replace(**fields) if fields else base
            for mode in MODES:
                rows.append({"imperfection": label, "profile": name, "mode": mode,
                             **run(args.preset, mode, args.dt, args.T, base, plant, args.seeds)})  # fmt: skip
                print(f"{label} / {name} / {mode}: t_conv {rows[-1]['t_conv']:.3f} s", file=sys.stderr, flush=True)
    doc = {"preset": args.preset, "T": args.T, "dt": args.dt, "seeds": args.seeds, "rows": rows, "seconds": time.perf_counter() - t0}
    doc = json_safe(doc)
    print(realism_table(doc), file=sys.stderr)
    emit(doc, args.out)


if __name__ == "__main__":
    main()

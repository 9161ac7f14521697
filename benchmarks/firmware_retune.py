"""The shipped V file carried over to the ROS 2 Burger (docs/tune.md, "The shipped file"). Not a
timing benchmark: closed-loop results.

The former file (examples/tuned_clamp.json: V and gains tuned by ``lyapopt tune`` on the former
``burger-clamp`` model) gets the ROS 2 firmware's ``burger`` as its controller's profile (it then
saturates to the servo's limit, publishes only goals the servo accepts, and its stop rule allows
for the 20 ms motor loop) and a stop margin from a sweep: each margin is run on ring32 in the field
(``field_robot(burger)``: 30 ms command latency, 1 mm pose noise, poses at 20 Hz, the motor phase
drawn per run) over the noise seeds; the one kept is the fastest mean median t_conv among those
that converge from every start on every seed with every stop inside the tolerance (ties: the
larger margin). ``lyapopt tune --init`` from the former file for 600 s on the new default did not
beat it (docs/tune.md). Then the file kept and the former file run on each firmware in the field.

    python benchmarks/firmware_retune.py [--seeds 4] [--T 60] [--out FILE] [--write examples/tuned.json]

Prints a table and, as the last line, one JSON object (the record benchmarks/records/firmware_retune.json).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FORMER = os.path.join(ROOT, "examples", "tuned_clamp.json")
MARGINS = (0.0025, 0.002, 0.0015, 0.001)  # m; 0.0025 is the former file's


def field_runs(vf, controller, plant, seeds: int, horizon: float) -> dict:
    """ring32 of ``controller`` (a ControllerSpec or a controller section; with V and gains of
    ``vf``) on ``plant`` over the seeds."""
    from controllers import simulate
    from controllers.scoring import vfile_arguments
    from controllers.simulator import controller_settings
    from controllers.spec import ControllerSpec
    from controllers.starts import ring32

    starts = ring32()
    kw = vfile_arguments(vf, len(starts))
    spec = controller if isinstance(controller, ControllerSpec) else ControllerSpec.from_json(controller)
    settings = controller_settings(spec, plant, horizon)
    tol_p, tol_h = spec.tol_position, spec.tol_heading
    per_seed = []
    for seed in range(seeds):
        m, _ = simulate(settings, starts, seed=seed, **kw)
        t, stop = np.asarray(m.t_conv), np.asarray(m.t_stop)
        err, head = np.asarray(m.final_error), np.asarray(m.final_heading)
        stopped = np.isfinite(stop)
        per_seed.append({
            "converged": int(np.isfinite(t).sum()),
            "median": float(np.median(t)),
            "worst": float(t.max()),
            "stopped": int(stopped.sum()),
            "stops_inside": int((stopped & (err <= tol_p) & (head <= tol_h)).sum()),
            "farthest_rest_mm": float(err.max() * 1e3),
            "largest_rest_heading": float(head.max()),
        })  # fmt: skip
    medians = np.array([s["median"] for s in per_seed])
    return {
        "plant": plant.name,
        "seeds": per_seed,
        "all_converged": all(s["converged"] == len(starts) for s in per_seed),
        "all_inside": all(s["stops_inside"] == len(starts) for s in per_seed),
        "median_mean": float(medians.mean()),
        "median_sd": float(medians.std()) if np.all(np.isfinite(medians)) else float("inf"),
        "worst": float(max(s["worst"] for s in per_seed)),
        "farthest_rest_mm": float(max(s["farthest_rest_mm"] for s in per_seed)),
    }


def carried(former: dict, margin: float) -> dict:
    """The former controller section with the ROS 2 Burger as its profile and the stop margin."""
    from controllers.profiles import BURGER

    c = copy.deepcopy(former)
    c["robot"] = BURGER.to_json()
    c["stop"]["margin"] = margin
    return c


BEGIN, END = "<!-- firmware_retune table -->", "<!-- end firmware_retune table -->"


def render(doc: dict) -> str:
    """The table of docs/tune.md, "The shipped file", from the record (tests/test_firmware_retune.py
    holds the page to it)."""
    rows = ["| file | robot (in the field) | converged per seed | median t_conv, mean +- sd over seeds (s) | worst (s) | farthest rest (mm) |",
            "|---|---|---|---|---|---|"]  # fmt: skip
    names = {"kept": "examples/tuned.json", "former": "examples/tuned_clamp.json"}
    for r in doc["table"]:
        conv = ", ".join(str(s["converged"]) for s in r["seeds"])
        worst = "inf" if r["worst"] == float("inf") else f"{r['worst']:.3f}"
        rows.append(f"| {names[r['file']]} | {r['robot']} | {conv} | {r['median_mean']:.3f} +- {r['median_sd']:.3f} | "
                    f"{worst} | {r['farthest_rest_mm']:.2f} |")  # fmt: skip
    return "\n".join([BEGIN, *rows, END])


def main() -> None:
    import lyapopt

    lyapopt.configure()
    from controllers.profiles import BURGER, BURGER_CLAMP, BURGER_INSTANT, BURGER_ROS1
    from controllers.spec import file_spec
    from controllers.tune.objective import field_robot
    from lyapopt import vfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4, help="noise seeds, >= 4 (default 4)")
    ap.add_argument("--T", type=float, default=60.0, help="horizon, s (default 60)")
    ap.add_argument("--out", default="", help="also write the JSON object to this file")
    ap.add_argument("--write", default="", help="write the V file kept here (examples/tuned.json)")
    args = ap.parse_args()
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from _output import emit

    if args.seeds < 4:
        ap.error(f"--seeds must be >= 4 (a closed-loop figure with noise is a mean over 4 seeds), got {args.seeds}")
    vf = vfile.load(FORMER)
    former = file_spec(vf).to_json()  # the former section, its stop rule written out
    sweep = []
    for margin in MARGINS:
        row = {"margin": margin, **field_runs(vf, carried(former, margin), field_robot(BURGER), args.seeds, args.T)}
        sweep.append(row)
        print(f"margin {margin:.4f}: converged {[s['converged'] for s in row['seeds']]}, "
              f"median {row['median_mean']:.3f} +- {row['median_sd']:.3f} s, worst {row['worst']:.3f} s", file=sys.stderr)  # fmt: skip
    ok = [r for r in sweep if r["all_converged"] and r["all_inside"]]
    if not ok:
        raise SystemExit("no margin converges from every start on every seed: nothing kept")
    kept = min(ok, key=lambda r: (round(r["median_mean"], 3), -r["margin"]))
    controller = carried(former, kept["margin"])
    plants = {"burger": BURGER, "burger-instant": BURGER_INSTANT, "burger-ros1": BURGER_ROS1, "burger-clamp": BURGER_CLAMP}
    table = []
    for file_name, section in (("kept", controller), ("former", former)):
        for name, plant in plants.items():
            row = field_runs(vf, section, field_robot(plant), args.seeds, args.T)
            table.append({"file": file_name, "robot": name, **row})
    print(f"{'file':7} {'robot (field)':15} {'converged per seed':20} {'median (mean +- sd)':20} {'worst':>7} {'rest mm':>7}")
    for r in table:
        conv = ",".join(str(s["converged"]) for s in r["seeds"])
        print(f"{r['file']:7} {r['robot']:15} {conv:20} {r['median_mean']:7.3f} +- {r['median_sd']:5.3f}    "
              f"{r['worst']:7.3f} {r['farthest_rest_mm']:7.2f}")  # fmt: skip
    doc = {"former": "examples/tuned_clamp.json", "margins": list(MARGINS), "kept_margin": kept["margin"],
           "sweep": sweep, "table": table, "seeds": args.seeds, "horizon": args.T}  # fmt: skip
    if args.write:
        out = json.load(open(FORMER))
        out["controller"] = controller
        out["provenance"] = {
            **out["provenance"],
            "command": f"{out['provenance']['command']} (on burger-clamp); then python benchmarks/firmware_retune.py "
                       f"--write {os.path.relpath(args.write, ROOT)} (the ROS 2 burger, stop margin {kept['margin']:g})",
        }  # fmt: skip
        vfile.write(args.write, out)
    emit(doc, args.out)


if __name__ == "__main__":
    main()

"""The closed-loop result of each shipped V file, start by start: ring32 t_conv (and t_stop and the
resting error) of every V file under ``examples/`` on the ideal box, the Burger, and the Burger in
the field (10 ms command latency, 1 mm pose noise, 20 Hz poses) with noise seeds 0..3, written to
one JSON file. A refactor that must not change behaviour records this before and after and
compares them (``--compare BEFORE.json``: each start whose t_conv changed, listed).

Two readings of the plant: the file's controller run on each robot as the V file deploys it (its
own profile saturates and predicts: ``controller_settings``), labelled ``deployed``.

    python benchmarks/tconv_record.py --out before.json
    python benchmarks/tconv_record.py --out after.json --compare before.json

The last line is one JSON object {"cases": N, "starts": M, "changed": K}.
"""

from __future__ import annotations

import argparse
import glob
import json
import math

import numpy as np

SEEDS = (0, 1, 2, 3)


def record() -> dict:
    import lyapopt

    lyapopt.configure()
    from controllers import simulate
    from controllers.profiles import BURGER, IDEAL
    from controllers.scoring import vfile_arguments
    from controllers.simulator import controller_settings
    from controllers.spec import file_spec
    from controllers.starts import ring32
    from controllers.tune.objective import field_robot
    from lyapopt import vfile

    starts = ring32()
    n = len(starts)
    cases = {}
    for path in sorted(glob.glob("examples/*.json")):
        if path.endswith(".report.json"):
            continue
        vf = vfile.load(path)
        c = file_spec(vf, path)
        kw = vfile_arguments(vf, n)
        for robot, seeds in ((IDEAL, (0,)), (BURGER, (0,)), (field_robot(BURGER), SEEDS)):
            settings = controller_settings(c, robot, 60.0)
            for seed in seeds:
                m, _ = simulate(settings, starts, seed=seed, **kw)
                cases[f"{path}|{robot.name}|seed{seed}"] = {
                    k: [float(v) for v in np.asarray(getattr(m, k))] for k in ("t_conv", "t_stop", "final_error")
                }
    return cases


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="the JSON file to write")
    ap.add_argument("--compare", help="a JSON file written by this script before: list every change")
    args = ap.parse_args()
    cases = record()
    with open(args.out, "w") as f:
        json.dump(cases, f, indent=1)
    changed = 0
    if args.compare:
        with open(args.compare) as f:
            before = json.load(f)
        for name in sorted(set(before) | set(cases)):
            if name not in before or name not in cases:
                print(f"{name}: only in {'after' if name in cases else 'before'}")
                continue
            old, new = np.array(before[name]["t_conv"]), np.array(cases[name]["t_conv"])
            for i in np.flatnonzero(~((old == new) | (np.isinf(old) & np.isinf(new)))):
                changed += 1
                print(f"{name} start {i}: t_conv {old[i]:.4f} -> {new[i]:.4f} s")
    for name, case in cases.items():
        t = np.array(case["t_conv"])
        print(f"{name}: converged {int(np.isfinite(t).sum())}/{len(t)}, median {np.median(t):.3f} s, worst {t.max():.3f} s")
    starts = len(next(iter(cases.values()))["t_conv"]) if cases else 0
    print(json.dumps({"cases": len(cases), "starts": starts, "changed": changed if args.compare else None}))
    if any(math.isnan(v) for c in cases.values() for v in c["t_conv"]):
        raise SystemExit("NaN in a t_conv")


if __name__ == "__main__":
    main()

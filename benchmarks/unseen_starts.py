"""A tuned V file from starts it was not tuned on: uniformly random positions within 1 m of the
goal (radius 0.1 to 1 m) with any heading, under each robot of the tune report (the ideal box,
the file's profile, the profile in the field), with the ratio to the rotate-drive-rotate
reference of each start. Not a timing benchmark: closed-loop results.

    python benchmarks/unseen_starts.py [--V examples/tuned.json] [--starts 64] [--seed 1] [--T 60]

Prints a table and, as the last line, one JSON object.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def unseen_starts(count: int, seed: int) -> np.ndarray:
    """Positions uniform in the annulus 0.1 <= r <= 1 m (uniform in area), headings uniform."""
    rng = np.random.default_rng(seed)
    r = np.sqrt(rng.uniform(0.1**2, 1.0, count))
    bearing = rng.uniform(-np.pi, np.pi, count)
    heading = rng.uniform(-np.pi, np.pi, count)
    return np.stack([r * np.cos(bearing), r * np.sin(bearing), heading], axis=1)


def main() -> None:
    import lyapopt

    lyapopt.configure()
    from controllers import simulate
    from controllers.reference import reference_times
    from controllers.scoring import stop_summary, summarize_runs
    from controllers.simulator import controller_settings
    from controllers.spec import file_spec
    from controllers.tune.report import models
    from lyapopt import vfile
    from lyapopt.jsonsafe import json_safe

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--V", default="examples/tuned.json")
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--T", type=float, default=60.0)
    args = ap.parse_args()
    vf = vfile.load(args.V)
    c = file_spec(vf)
    starts = unseen_starts(args.starts, args.seed)
    n = len(starts)
    rows = []
    for model, robot in models(c.profile).items():
        settings = controller_settings(c, robot, args.T)
        m, _ = simulate(
            settings,
            starts,
            V=vf.family.V,
            v_params={k: np.repeat(np.asarray(v)[None], n, axis=0) for k, v in vf.params.items()},
            gains=c.gains,
        )
        ref = reference_times(starts, robot)["rotate_drive_rotate"]
        row = {"model": model, "robot": robot.name}
        stops = stop_summary(m.t_stop, m.final_error, m.final_heading, c.tol_position, c.tol_heading)
        row.update(summarize_runs(m.t_conv, m.chattering, m.max_u1, m.max_u2, reference=ref, stops=stops))
        rows.append(row)
        print(
            f"{model:8s} {robot.name:14s} {row['converged']:3d}/{row['starts']}  median {row['median_t_conv']:.3f} s  "
            f"worst {row['worst_t_conv']:.3f} s  ratio median {row['median_ratio']:.3f} worst {row['worst_ratio']:.3f}  "
            f"stops inside {100 * row['stops_inside']:.1f} %, worst {1e3 * row['worst_stop_error']:.2f} mm",
            flush=True,
        )
    print(json.dumps(json_safe({"V": args.V, "starts": n, "seed": args.seed, "rows": rows})))


if __name__ == "__main__":
    main()

"""The V that optimize-V returns, run with tune's gains, against the tuned V (docs/flow-time.md,
"Closed loop at tune's gains").

Searches, each with the defaults of ``lyapopt optimize-V`` (seed 0):
- ``--objective flow-time --gains examples/tuned.json --j-weight 4`` (the combined functional K)
  for the quadratic and the lateral family (the tuned V's family), over ring32;
- the same without ``--j-weight`` (T alone), quadratic;
- ``--objective J`` (the default) for the quadratic, for contrast.
Each V, and the tuned V of examples/tuned.json, runs under that file's controller section (tune's
gains, continuous mode, time scaling, 2 ms, the controller's own burger profile) from ring32 on
two plants: ``burger`` (the default profile; no pose noise, so one run per start is exact) and
``burger+field`` (tune's first plant: 20 Hz motion capture, 1 mm noise, 10 ms latency; 4 seeds,
mean and standard deviation over seeds of each statistic), and the ideal box (``ideal``: no
firmware path, instant wheels) to tell the robot's share from the law's. Horizon 60 s.

Per V: J_X, the mean flow time over ring32, and per plant the starts converged, median and worst
t_conv, and the median and largest final distance from the goal (where the robot stops).

Progress on stderr; the last stdout line is one JSON object (also written to --out).

    python benchmarks/flow_time_vs_tuned.py [--out benchmarks/records/flow_time_vs_tuned.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

import lyapopt

HERE = os.path.dirname(os.path.abspath(__file__))
TUNED = os.path.join(os.path.dirname(HERE), "examples", "tuned.json")
HORIZON = 60.0
SEEDS = 4
J_WEIGHT = 4.0  # K = T_flow (1 + 4 J_X), docs/flow-time.md


def log(msg: str, t0: float) -> None:
    print(f"[{time.perf_counter() - t0:7.1f} s] {msg}", file=sys.stderr, flush=True)


def closed_loop(family, params, controller, plant, seeds) -> dict:
    """ring32 of V under ``controller`` (a ControllerSpec) on ``plant`` over the seeds."""
    from controllers.settings import controller_settings
    from controllers.simulator import simulate
    from controllers.starts import ring32

    x0 = ring32()
    S = len(x0)
    prm = {k: np.repeat(np.asarray(v, float)[None], S, axis=0) for k, v in params.items()}
    g = controller.gains
    gains = type(g)(*(np.full(S, float(v)) for v in g))
    settings = controller_settings(controller, plant, HORIZON)
    per_seed = []
    for seed in seeds:
        m, _ = simulate(settings, x0, V=family.V, v_params=prm, gains=gains, seed=seed)
        t, d = np.asarray(m.t_conv), np.asarray(m.final_error)
        per_seed.append(
            {
                "converged": int(np.isfinite(t).sum()),
                "median_t_conv": float(np.median(t)),
                "worst_t_conv": float(np.max(t)),
                "median_final_mm": float(1e3 * np.median(d)),
                "max_final_mm": float(1e3 * np.max(d)),
            }
        )
    keys = per_seed[0].keys()
    out = {"seeds": len(per_seed), "starts": S}
    for k in keys:
        v = np.array([r[k] for r in per_seed], float)
        out[k] = round(float(v.mean()), 4) if np.isfinite(v).all() else "inf"
        if len(per_seed) > 1:
            out[k + "_sd"] = round(float(v.std(ddof=1)), 4) if np.isfinite(v).all() else None
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="", help="also write the JSON object to this file")
    args = ap.parse_args()
    from _output import emit  # benchmarks/, the script's folder, is on sys.path
    lyapopt.configure()
    import jax.numpy as jnp

    from controllers.profiles import BURGER, IDEAL, from_json
    from controllers.spec import file_spec
    from controllers.starts import ring32
    from lyapopt.candidates import get_family
    from lyapopt.optimize import SearchOptions, optimize_V
    from lyapopt.problem import Problem
    from lyapopt.vfile import load
    from lyapopt_cli._optimize import FLOW_RESTARTS

    t0 = time.perf_counter()
    tuned = load(TUNED)
    controller = file_spec(tuned)
    with open(TUNED) as fh:
        field = from_json(json.load(fh)["search"]["robots"][0], "burger+field")
    flow = controller.flow_setting(ring32())
    problem = Problem()
    candidates = {"tuned (examples/tuned.json)": (tuned.family, tuned.params, tuned.J, None)}
    for name, fam, objective, weight in (
        ("optimize-V quadratic, K", "quadratic", flow, J_WEIGHT),
        ("optimize-V lateral, K", "lateral", flow, J_WEIGHT),
        ("optimize-V quadratic, T_flow", "quadratic", flow, 0.0),
        ("optimize-V quadratic, J", "quadratic", None, 0.0),
    ):
        t = time.perf_counter()
        starts = FLOW_RESTARTS if objective is not None else get_family(fam).search_starts  # the command's defaults
        opts = SearchOptions(flow=objective, j_weight=weight, starts=starts)
        r = optimize_V(get_family(fam), problem, opts, progress=False)
        candidates[name] = (r.family, r.params, r.J, time.perf_counter() - t)
        log(f"{name}: J {r.J:.4f}, {r.steps_run} steps in {time.perf_counter() - t:.1f} s", t0)
    rows = []
    for name, (family, params, J, seconds) in candidates.items():
        ft = flow.summary(family.V, {k: jnp.asarray(v) for k, v in params.items()})
        row = {
            "V": name,
            "family": family.name,
            "params": {k: np.asarray(v).tolist() for k, v in params.items()},
            "J": round(float(J), 5),
            "T_flow_mean": round(ft["mean"], 4),
            "K": round(ft["mean"] * (1.0 + J_WEIGHT * float(J)), 4),
            "swing_median": round(ft["swing_median"], 3),
            "search_s": None if seconds is None else round(seconds, 1),
            "burger": closed_loop(family, params, controller, BURGER, [0]),
            "burger+field": closed_loop(family, params, controller, field, range(SEEDS)),
            "ideal": closed_loop(family, params, controller, IDEAL, [0]),
        }
        rows.append(row)
        log(f"{name}: T_flow {ft['mean']:.3f} s, burger {row['burger']}, field {row['burger+field']}", t0)
    doc = {"rows": rows, "horizon_s": HORIZON, "seconds": round(time.perf_counter() - t0, 1)}
    emit(doc, args.out)


if __name__ == "__main__":
    main()

"""J reached by optimize-V per family and kappa_max, with wall-clock times.

    python benchmarks/optimize.py [--quick] [--kappa 16 ...]

Runs the same searches as ``lyapopt optimize-V --family F --kappa-max K`` (sos and sosnet
warm-started from the full quadratic) and prints a table; the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import time

import jax.numpy as jnp
import numpy as np

import lyapopt
from lyapopt.candidates import VALPHA, get_family
from lyapopt.optimize import SearchOptions, optimize_V
from lyapopt.optimize.parameterisation import embed_quadratic
from lyapopt.optimize.search import PENALTY_MARGIN
from lyapopt.problem import Problem


def run(name: str, kappa: float, quick: bool) -> dict:
    problem = Problem()
    steps = 200 if quick else 600
    t0 = time.perf_counter()
    init, family = None, get_family(name)
    opts = SearchOptions(kappa_max=kappa, steps=steps, starts=8 if name == "sosnet" else 16)
    if name in ("sos", "sosnet"):
        quad = optimize_V(
            get_family("quadratic"), problem, SearchOptions(kappa_max=PENALTY_MARGIN * kappa), progress=False
        )
        P = np.asarray(quad.family.matrix({k: jnp.asarray(v) for k, v in quad.params.items()}))
        init = embed_quadratic(family, P)
        opts = SearchOptions(
            kappa_max=kappa, steps=steps, starts=opts.starts, learning_rate=0.01, spread=0.1, patience=300
        )
    r = optimize_V(family, problem, opts, progress=False, init=init)
    return {
        "family": name,
        "kappa_max": kappa,
        "J": r.J,
        "J_err": r.J_err,
        "kappa": r.kappa,
        "steps": r.steps_run,
        "seconds": time.perf_counter() - t0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--kappa", type=float, nargs="+", default=[16.0])
    ap.add_argument("--families", nargs="+", default=["valpha", "diag", "quadratic", "sos", "sosnet"])
    args = ap.parse_args()
    lyapopt.configure()
    rows = [run(f, k, args.quick) for k in args.kappa for f in args.families]
    ref = Problem().score(VALPHA, {"alpha": np.array([4.0])}, progress=False)
    print(f"published V_4 (kappa 16): J = {ref.value[0]:.6f}")
    print(f"{'family':<10}{'kappa_max':>10}{'J':>12}{'J_err':>10}{'kappa':>9}{'steps':>7}{'seconds':>9}")
    for r in rows:
        print(
            f"{r['family']:<10}{r['kappa_max']:>10g}{r['J']:>12.6f}{r['J_err']:>10.1e}{r['kappa']:>9.3f}{r['steps']:>7d}{r['seconds']:>9.1f}"
        )
    print(json.dumps({"V4_J": float(ref.value[0]), "results": rows}))


if __name__ == "__main__":
    main()

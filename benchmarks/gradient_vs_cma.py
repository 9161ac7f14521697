"""Gradient descent on a smooth surrogate against CMA-ES, at equal wall time, on the default tune
objective (``lyapopt tune``'s defaults: ring32, the lateral V, burger in the field, time scaling,
heading margin 0.5, T = 25 s, continuous mode), both from tune's starting point. The last line is one JSON object.

    python benchmarks/gradient_vs_cma.py [--budget-s 60] [--quick]

The number compared is the true objective (cvar of the effective times, s): CMA-ES reports the
best it evaluated, the gradient tuner the best of the points it visited (checked every 5 steps).
"""

from __future__ import annotations

import argparse
import json

import lyapopt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget-s", type=float, default=60.0)
    ap.add_argument("--quick", action="store_true", help="20 s each")
    ap.add_argument("--learning-rate", type=float, default=0.05)
    ap.add_argument("--surrogate-T", type=float, default=10.0, help="surrogate horizon, s (default 10)")
    args = ap.parse_args()
    lyapopt.configure()
    from controllers.tune import tune
    from controllers.tune.gradient import GradientOptions, gradient_tune
    from lyapopt_cli import default_search

    budget = 20.0 if args.quick else args.budget_s
    # the default tune's space and objective, continuous mode only
    space, objective, opts = default_search("--mode", "continuous", "--budget-s", repr(budget))
    cma = tune(space, objective, opts)
    grad = gradient_tune(
        space, objective, GradientOptions(budget_s=budget, learning_rate=args.learning_rate, horizon=args.surrogate_T)
    )
    surrogate = [row["surrogate"] for row in grad.history]
    print(f"budget {budget:g} s each, continuous mode, ring32 x (burger, burger+field), T = 25 s")
    print(f"CMA-ES:            objective {cma.value:8.3f} s  ({cma.generations} generations, {cma.evaluations} configurations)")
    print(
        f"gradient (Adam):   objective {grad.value:8.3f} s  ({grad.steps} steps; surrogate {surrogate[0]:.4f} -> "
        f"{surrogate[-1]:.4f} m)"
    )
    print(
        json.dumps(
            {
                "benchmark": "gradient_vs_cma",
                "budget_s": budget,
                "cma": {"objective": cma.value, "generations": cma.generations, "configurations": cma.evaluations},
                "gradient": {
                    "objective": grad.value,
                    "steps": grad.steps,
                    "surrogate_first": surrogate[0],
                    "surrogate_last": surrogate[-1],
                    "learning_rate": args.learning_rate,
                    "surrogate_horizon_s": args.surrogate_T,
                },
            }
        )
    )


if __name__ == "__main__":
    main()

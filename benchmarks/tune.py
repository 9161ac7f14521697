"""Throughput of the tune objective with 1 and 2 (forced host) devices, and time to a target.

For each device count a fresh process (``XLA_FLAGS=--xla_force_host_platform_device_count=N``)
evaluates one CMA-ES population (16 configurations x ring32, continuous mode, the objective
horizon T) with the batch sharded over its devices: closed-loop runs per second after the compile,
and state-steps per second. It then runs ``controllers.tune.tune`` from the default start and reports
the wall-clock seconds until the best objective first reaches ``--target``. On the default
device count it also times one population of the default ``lyapopt tune`` objective (the lateral
V in the field and its plant family, time scaling, heading margin, pose estimate, softening; T =
25 s) drawn around the default search's start and around ``examples/tuned.json`` (as late in a
search), with the simulator's early stop of settled chunks on and off (``Settings.stop_settled``),
under the default ``burger`` (wheels at 1 m/s^2) and under ``--robot burger-instant``: their ratio
of runs/s around the tuned file is the cost of the wheel dynamics to a search. The last line is
one JSON object.

    python benchmarks/tune.py [--quick] [--target S] [--budget S]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time


def worker(horizon: float, target: float, budget: float, repeats: int) -> dict:
    import lyapopt  # float64; the device count comes from XLA_FLAGS (see spawn)

    lyapopt.configure()
    import jax
    import numpy as np

    from controllers.tune import Objective, Space, TuneOptions, evaluate, ring32, tune

    space = Space()
    objective = Objective(starts=ring32(), horizon=horizon)
    rng = np.random.default_rng(0)
    z = space.from_unit(rng.uniform(0.3, 0.7, size=(16, space.dim)))
    configs = space.decode(z, "continuous")
    t0 = time.perf_counter()
    evaluate(objective, configs, "continuous")
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(repeats):
        evaluate(objective, configs, "continuous")
    seconds = (time.perf_counter() - t0) / repeats
    runs = 16 * len(objective.starts)
    steps = runs * round(horizon / objective.dt_ctrl)
    result = tune(space, objective, TuneOptions(budget_s=budget, modes=("continuous",)))
    reached = [r["seconds"] for r in result.history if r["best"] <= target]
    return {
        "devices": jax.device_count(),
        "runs_per_s": runs / seconds,
        "state_steps_per_s": steps / seconds,
        "first_call_s": compile_s,
        "generation_s": seconds,
        "time_to_target_s": reached[0] if reached else None,
        "best_objective": result.value,
        "generations": result.generations,
    }


def full_horizon(objective):
    """A copy of ``objective`` whose simulations run every block of the horizon (stop_settled=False)."""
    import dataclasses

    from controllers.tune import Objective

    class FullHorizon(Objective):
        def settings(self, *args, **kwargs):
            return dataclasses.replace(super().settings(*args, **kwargs), stop_settled=False)

    return FullHorizon(**{f.name: getattr(objective, f.name) for f in dataclasses.fields(objective)})


def default_objective_rates(repeats: int, *argv: str) -> dict:
    """runs/s of one population (16 x the objective's runs) of the default tune objective (with the
    flags ``argv``), early stop on and off, around the search's start point and around
    examples/tuned.json."""
    import pathlib

    import lyapopt

    lyapopt.configure()
    import numpy as np

    from controllers.spec import file_spec
    from controllers.tune import TuneOptions, evaluate
    from controllers.tune.space import lateral_fraction
    from lyapopt import vfile
    from lyapopt_cli import default_search

    space, objective, _ = default_search(*argv)
    start = TuneOptions()
    vf = vfile.load(str(pathlib.Path(__file__).parents[1] / "examples" / "tuned.json"))
    g, p = file_spec(vf).gains, vf.params
    centres = {
        "start": space.encode(gamma=start.gamma0, k1=start.k10, eps=start.eps0),
        "tuned": space.encode(
            gamma=g.gamma,
            k1=g.k1,
            eps=2 * np.pi / g.omega,
            eigenvalues=(p["l1"], p["l2"], p["l3"]),
            rotation=(p["r1"], p["r2"], p["r3"]),
            **(
                {"lateral_fraction": lateral_fraction(p["c"], (p["l1"], p["l2"], p["l3"]), space.kappa_max)}
                if space.lateral
                else {}
            ),
        ),
    }
    rng = np.random.default_rng(0)
    runs = 16 * objective.run_count
    out = {}
    for name, z0 in centres.items():
        u = np.clip(space.to_unit(z0) + rng.normal(0.0, 0.005, (16, space.dim)), 0.0, 1.0)
        configs = space.decode(space.from_unit(u), "continuous")
        pair = {"stop": objective, "full": full_horizon(objective)}
        best = dict.fromkeys(pair, float("inf"))
        for obj in pair.values():
            evaluate(obj, configs, "continuous")  # compile
        for _ in range(repeats):  # interleaved: both timed in the same stretch of the machine's speed
            for label, obj in pair.items():
                best[label] = min(best[label], _timed(evaluate, obj, configs, "continuous"))
        row = {f"{label}_runs_per_s": runs / t for label, t in best.items()}
        ev = evaluate(objective, configs, "continuous")
        row["converged"] = float(np.mean(np.isfinite(ev.t_conv)))
        row["speedup"] = row["stop_runs_per_s"] / row["full_runs_per_s"]
        out[name] = row
    return out


def _timed(call, *args) -> float:
    t0 = time.perf_counter()
    call(*args)
    return time.perf_counter() - t0


def spawn(devices: int, args) -> dict:
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}", JAX_PLATFORMS="cpu")
    cmd = [sys.executable, __file__, "--worker", "--T", str(args.T), "--target", str(args.target)]
    cmd += ["--budget", str(args.budget), "--repeats", str(args.repeats)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="T = 10 s, budget 30 s, target 9 s")
    p.add_argument("--T", type=float, default=None, help="objective horizon, s (default 25; quick 10)")
    p.add_argument(
        "--target", type=float, default=None, help="objective value to reach, s (default 7; quick 9)"
    )
    p.add_argument(
        "--budget", type=float, default=None, help="search budget per device count, s (default 300)"
    )
    p.add_argument("--repeats", type=int, default=None)
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    args.T = args.T or (10.0 if args.quick else 25.0)
    args.target = args.target or (9.0 if args.quick else 7.0)
    args.budget = args.budget or (30.0 if args.quick else 300.0)
    args.repeats = args.repeats or (3 if args.quick else 5)
    if args.worker:
        print(json.dumps(worker(args.T, args.target, args.budget, args.repeats)))
        return
    results = {str(n): spawn(n, args) for n in (1, 2)}
    rates = default_objective_rates(args.repeats)
    # the default profile's wheels take time; the instant Burger beside it (the ratio)
    instant = default_objective_rates(args.repeats, "--robot", "burger-instant")
    print(
        f"{'devices':>7}  {'runs/s':>9}  {'state-steps/s':>13}  {'gen (s)':>7}  {'to target (s)':>13}  best"
    )
    for n, r in results.items():
        tt = f"{r['time_to_target_s']:.1f}" if r["time_to_target_s"] is not None else "not reached"
        print(
            f"{n:>7}  {r['runs_per_s']:9.0f}  {r['state_steps_per_s']:13.3g}  {r['generation_s']:7.3f}  "
            f"{tt:>13}  {r['best_objective']:.3f}"
        )
    print("default tune objective, one population (16 x its runs), runs/s:")
    print(f"{'robot':>14}  {'around':>7}  {'converged':>9}  {'early stop':>10}  {'full horizon':>12}  speedup")
    for robot, table in (("burger", rates), ("burger-instant", instant)):
        for name, r in table.items():
            print(
                f"{robot:>14}  {name:>7}  {r['converged']:9.2f}  {r['stop_runs_per_s']:10.0f}  "
                f"{r['full_runs_per_s']:12.0f}  {r['speedup']:.2f}"
            )
    summary = {
        "benchmark": "tune",
        "quick": args.quick,
        "horizon_s": args.T,
        "target_s": args.target,
        "budget_s": args.budget,
        "population": 16,
        "starts": 32,
        "devices": results,
        "speedup_2_vs_1": results["2"]["runs_per_s"] / results["1"]["runs_per_s"],
        "default_objective": rates,
        "instant_objective": instant,
        "dynamic_vs_instant_runs_per_s": rates["tuned"]["stop_runs_per_s"] / instant["tuned"]["stop_runs_per_s"],
        "cpu_count": os.cpu_count(),
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()

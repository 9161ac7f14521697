"""The shipped V file on the MuJoCo Burger (controllers/physics/, docs/physics-plant.md) against
the kinematic model: ``examples/tuned.json`` from the 32 ring starts on the physics plant (the
XL430 at 12 V, and at the battery's nominal 11.1 V unless --quick) and on the default kinematic
profile (``controllers.simulate`` under ``controller_settings(c, BURGER, horizon)``), with the
MuJoCo wall time per simulated second. There is no NumPy reference of a contact-dynamics step to
compare against; the kinematic simulator's wall time for the same runs is printed beside it.

    python benchmarks/physics_plant.py [--quick] [--V examples/tuned.json] [--T 60] [--out FILE]

The last line is one JSON object {"engine": "mujoco", "ring32": {...}, "kinematic": {...}, ...}
(also written to --out).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def summary(t_conv: np.ndarray) -> dict:
    """converged count, median and worst t_conv (s) of the converged runs (null: none)."""
    t = np.asarray(t_conv, float)
    ok = np.isfinite(t)
    return {
        "converged": int(ok.sum()),
        "median_t_conv": round(float(np.median(t[ok])), 4) if ok.any() else None,
        "worst_t_conv": round(float(t[ok].max()), 4) if ok.any() else None,
    }


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the 12 V servo only")
    ap.add_argument("--V", default="examples/tuned.json", help="V file with a controller section")
    ap.add_argument("--T", type=float, default=60.0, help="horizon, s (the physics runs end once all rest)")
    ap.add_argument("--out", default="", help="also write the JSON object to this file")
    return ap.parse_args()


def kinematic_runs(vf, starts: np.ndarray, T: float):
    """The starts on the kinematic ``burger`` profile: (metrics, their summary, wall s of the runs
    after a compiling call)."""
    from controllers import simulate
    from controllers.profiles import BURGER
    from controllers.settings import controller_settings
    from controllers.spec import file_spec

    n = len(starts)
    spec = file_spec(vf)
    settings = controller_settings(spec, BURGER, T)
    kw = dict(
        V=vf.family.V,
        v_params={k: np.repeat(np.asarray(v)[None], n, axis=0) for k, v in vf.params.items()},
        gains=spec.gains,
    )
    simulate(settings, starts, **kw)  # compile
    t0 = time.perf_counter()
    km, _ = simulate(settings, starts, **kw)
    kin_wall = time.perf_counter() - t0
    kinematic = summary(np.asarray(km.t_conv))
    print(f"kinematic burger: {kinematic}, {kin_wall:.2f} s for {n} runs x {T:g} s")
    return km, kinematic, kin_wall


def mujoco_runs(
    controller, params, starts: np.ndarray, T: float, servo, km, kin_wall: float
) -> tuple[dict, dict]:
    """The starts on the MuJoCo Burger behind ``servo``: (summary, timing), its line printed beside
    the kinematic runs ``km`` (``kin_wall`` s)."""
    from controllers import physics

    n = len(starts)
    t0 = time.perf_counter()
    m, traj = physics.simulate_physics(controller, params, starts, T, servo=servo, log=True)
    wall = time.perf_counter() - t0
    simulated = float(traj["t"][0, -1]) + 0.01  # s of the loop (it ends once every run rests)
    result = summary(m["t_conv"])
    timing = {
        "wall_s": round(wall, 2),
        "simulated_s": round(simulated, 2),
        "wall_per_simulated_s": round(wall / simulated, 3),
        "wall_per_run_simulated_s": round(wall / (n * simulated), 4),
    }
    dt = m["t_conv"] - np.asarray(km.t_conv)
    both = np.isfinite(dt)
    print(
        f"mujoco, XL430 at {servo.voltage:g} V: {result}, stopped {int(m['stopped'].sum())}/{n}, "
        f"final error max {1e3 * m['final_error'].max():.2f} mm; t_conv - kinematic: median "
        f"{np.median(dt[both]):+.3f} s, range {dt[both].min():+.3f} .. {dt[both].max():+.3f} s; "
        f"{wall:.1f} s wall for {n} runs x {simulated:.2f} s: {wall / simulated:.2f} s per simulated second of "
        f"the batch, {timing['wall_per_run_simulated_s'] * 1e3:.1f} ms per run-second (the kinematic "
        f"simulator: {kin_wall:.2f} s for the same runs, {wall / kin_wall:.0f}x faster)"
    )
    return result, timing


def main() -> None:
    args = parse_args()
    from _output import emit  # benchmarks/, the script's folder, is on sys.path

    import lyapopt

    lyapopt.configure()
    from controllers import physics
    from controllers.starts import ring32
    from lyapopt import vfile

    vf = vfile.load(args.V)
    starts = ring32()
    n = len(starts)
    km, kinematic, kin_wall = kinematic_runs(vf, starts, args.T)

    servos = [("ring32", physics.XL430_12V)] + ([] if args.quick else [("ring32_11v1", physics.XL430_11V1)])
    out: dict = {"engine": "mujoco"}
    timing = {}
    controller, params = physics.vfile_law(vf, n, args.T)
    for key, servo in servos:
        out[key], timing[key] = mujoco_runs(controller, params, starts, args.T, servo, km, kin_wall)
    out["kinematic"] = kinematic
    out["timing"] = timing | {"kinematic_wall_s": round(kin_wall, 3), "kinematic_simulated_s": args.T}
    emit(out, args.out)


if __name__ == "__main__":
    main()

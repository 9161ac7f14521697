"""The closed-loop targets of a tuned V file on the Burger whose wheels take time (docs/tune.md,
"Targets on the wheel dynamics"). Not a timing benchmark: closed-loop results, each with noise a
mean over seeds 0..3 with its spread (sample standard deviation).

* ``target``: ring32 on ``burger`` (wheels 1 m/s^2 each) with 30 ms command latency, 1 mm pose
  noise and 20 Hz poses: 32/32, median <= 7.0 s, worst <= 9.0 s.
* ``unseen``: 32 starts the tune never saw (``benchmarks/unseen_starts.py``: within 1 m, any
  heading, seed 1) on the same plant: 32/32, median of t_conv / reference <= 1.6 (the reference
  is each start's rotate-drive-rotate time under the plant, accelerations included).
* ``mujoco``: ring32 on the MuJoCo Burger (docs/physics-plant.md) with the same 30 ms and 1 mm:
  32/32, median <= 7.5 s, worst <= 9.5 s.
* ``instant``: ring32 on ``burger-instant`` with the same field: median <= 6.5 s, worst <= 8.0 s.
* ``p1``: the published P1 from its start on ``burger`` without noise (one run each, the paper's
  conditions): continuous within 5 cm of the pi/4 line after a third of the distance; sampling
  converges within 120 s.

The controller is the V file's, with the V file's profile (what the node runs); only the plant
changes. ``--quick``: 2 seeds and no MuJoCo. The last line is one JSON object.

    python benchmarks/targets.py [--V examples/tuned.json] [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

SEEDS = (0, 1, 2, 3)
LATENCY, NOISE, RATE = 0.03, 0.001, 20.0  # s, m, Hz: the field of the targets


def _field(robot):
    return robot.replace(name=f"{robot.name}+30ms+1mm+20Hz", command_latency=LATENCY, pose_noise=NOISE, pose_rate_hz=RATE)


def _over_seeds(run, seeds, reference) -> dict:
    """Mean and spread over seeds of (converged, median, worst, median ratio) of ``run(seed)``'s t_conv."""
    per = []
    for seed in seeds:
        t = np.asarray(run(seed), dtype=float)
        r = t / reference
        per.append((np.isfinite(t).sum(), np.median(t), np.max(t), np.median(r)))
    a = np.array(per)
    sd = (lambda col: float(a[:, col].std(ddof=1))) if len(a) > 1 else (lambda col: 0.0)
    keys = ("converged", "median_t_conv", "worst_t_conv", "median_ratio")
    out = {k: float(a[:, i].mean()) for i, k in enumerate(keys)}
    out.update({f"{k}_sd": sd(i) for i, k in enumerate(keys)})
    out["seeds"] = len(seeds)
    return out


def kinematic(vf, starts, plant, seeds) -> dict:
    from controllers import simulate
    from controllers.reference import reference_times
    from controllers.scoring import vfile_arguments
    from controllers.simulator import controller_settings
    from controllers.spec import file_spec

    kw = vfile_arguments(vf, len(starts))
    settings = controller_settings(file_spec(vf), plant, 60.0)
    reference = reference_times(starts, plant)["rotate_drive_rotate"]
    return _over_seeds(lambda s: simulate(settings, starts, seed=s, **kw)[0].t_conv, seeds, reference)


def mujoco(vf, starts, seeds) -> dict:
    from controllers import physics
    from controllers.estimator import latency_updates
    from controllers.profiles import BURGER
    from controllers.reference import reference_times

    controller, params = physics.vfile_law(vf, len(starts), 60.0)
    delay = latency_updates(LATENCY, controller.period)
    reference = reference_times(starts, BURGER)["rotate_drive_rotate"]

    def run(seed):
        m, _ = physics.simulate_physics(
            controller, params, starts, 60.0, seed=seed, command_delay=delay, pose_noise=NOISE
        )
        return m["t_conv"]

    return _over_seeds(run, seeds, reference)


def p1() -> dict:
    """P1 on burger from the published start (docs/robot-profile.md, "Wheel dynamics")."""
    from controllers.presets import get_preset, simulate_preset
    from controllers.profiles import BURGER

    p = get_preset("P1")
    r0 = math.hypot(*p.x0[:2])
    out = {}
    for mode, horizon in (("continuous", 40.0), ("sampling", 150.0)):
        m, tr = simulate_preset("P1", mode=mode, robot=BURGER, horizon=horizon, log=True, dt_ctrl=0.002, block=5)
        x = np.asarray(tr[1])[0]
        late = np.hypot(x[:, 0], x[:, 1]) <= 2 * r0 / 3
        off = np.abs(x[:, 0] - x[:, 1]) / math.sqrt(2)
        out[mode] = {"t_conv": float(np.asarray(m.t_conv)[0]), "off_line_m": float(off[late].max())}
    return out


def judged(doc: dict) -> dict[str, bool]:
    t, u, i = doc["target"], doc["unseen"], doc["instant"]
    out = {
        "target": t["converged"] == 32 and t["median_t_conv"] <= 7.0 and t["worst_t_conv"] <= 9.0,
        "unseen": u["converged"] == 32 and u["median_ratio"] <= 1.6,
        "instant": i["median_t_conv"] <= 6.5 and i["worst_t_conv"] <= 8.0,
        "p1_continuous": doc["p1"]["continuous"]["off_line_m"] <= 0.05,
        "p1_sampling": doc["p1"]["sampling"]["t_conv"] < 120.0,
    }
    if "mujoco" in doc:
        m = doc["mujoco"]
        out["mujoco"] = m["converged"] == 32 and m["median_t_conv"] <= 7.5 and m["worst_t_conv"] <= 9.5
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--V", default="examples/tuned.json")
    ap.add_argument("--quick", action="store_true", help="2 seeds, no MuJoCo")
    args = ap.parse_args()
    import lyapopt

    lyapopt.configure()
    from unseen_starts import unseen_starts

    from controllers.profiles import BURGER, BURGER_INSTANT
    from controllers.spec import file_spec
    from controllers.starts import ring32
    from lyapopt import vfile
    from lyapopt.jsonsafe import json_safe

    vf = vfile.load(args.V)
    seeds = SEEDS[:2] if args.quick else SEEDS
    doc: dict = {"V": args.V, "controller_profile": file_spec(vf).profile.name}
    t0 = time.perf_counter()
    doc["target"] = kinematic(vf, ring32(), _field(BURGER), seeds)
    doc["unseen"] = kinematic(vf, unseen_starts(32, 1), _field(BURGER), seeds)
    doc["instant"] = kinematic(vf, ring32(), _field(BURGER_INSTANT), seeds)
    if not args.quick:
        doc["mujoco"] = mujoco(vf, ring32(), seeds)
    doc["p1"] = p1()
    doc["met"] = judged(doc)
    doc["seconds"] = round(time.perf_counter() - t0, 1)
    for k in ("target", "unseen", "instant", "mujoco"):
        if k in doc:
            r = doc[k]
            print(
                f"{k:8s} {r['converged']:5.2f}/32  median {r['median_t_conv']:.3f} +- {r['median_t_conv_sd']:.3f} s  "
                f"worst {r['worst_t_conv']:.3f} +- {r['worst_t_conv_sd']:.3f} s  ratio {r['median_ratio']:.2f}  "
                f"met {doc['met'][k]}",
                flush=True,
            )
    print(f"p1       {doc['p1']}  met {doc['met']['p1_continuous']} / {doc['met']['p1_sampling']}")
    print(json.dumps(json_safe(doc)))


if __name__ == "__main__":
    main()

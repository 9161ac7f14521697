"""Wheels that take time: what each dynamic structure of the robot profile (docs/robot-profile.md,
"Wheel dynamics") does to the shipped controller and to the published experiment 1, and which
structure identify picks from a recording of each.

1. Closed loop: ``examples/tuned.json`` from the 32 ring starts on the Burger with each
   structure: instant wheels (``burger-instant``), per-wheel acceleration 1 m/s^2 (Gazebo
   classic's ``max_wheel_acceleration``; the default ``burger``), the body's v rising at most
   1 m/s^2 with braking immediate (the Gazebo DiffDrive of the TurtleBot3 model,
   ``max_linear_acceleration`` 1.0, gz-math's SpeedLimiter leaving the lower bound at -inf), the
   same limit both ways, and first-order wheel lags of 0.1 s and 0.05 s. The controller
   saturates and predicts with the file's own profile (burger), and again with the plant's
   structure (the controller told). Without noise (one run decides) and in the field (10 ms
   latency, 1 mm noise, 20 Hz poses; mean and sd over seeds 0..3). Ratio: median of t_conv / the
   rotate-drive-rotate time under the plant's limits and accelerations, per start.
2. The published experiment 1 (P1 from its start, both modes, 0.5 ms, 400 s, the published stop
   rule; ``studies.paper``, the measures of docs/paper.md) on the ideal box and on the Burger
   with each structure: t_conv, and the period-mean path's distance from the pi/4 line after a
   third of the distance.
3. Identification: an open-loop drive of 30 s (straight runs at and beyond the wheel limit,
   reversals, turns in place, arcs; commands at 20 Hz), replayed through each structure as the
   truth and driven on the MuJoCo Burger (controllers.physics; poses at 30 Hz, 1 mm noise),
   fitted by ``controllers.field.identify`` with the latency, the scales and each structure's own
   fields in turn; the rms error of each fit.

    python benchmarks/wheel_dynamics.py [--quick] [--out FILE]

The last line is one JSON object {"closed_loop": ..., "experiment1": ..., "identification": ...}
(also written to --out; the record benchmarks/records/wheel_dynamics.json holds the tables of
docs/robot-profile.md).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # studies/ sits beside benchmarks/

SEEDS = (0, 1, 2, 3)


def plants():
    from controllers.profiles import BURGER
    from controllers.profiles import BURGER_INSTANT as INSTANT

    return {
        "instant": INSTANT,
        "per-wheel 1 m/s^2": BURGER,
        "Gazebo limiter, v rise 1 m/s^2": INSTANT.replace(name="burger+linear_acceleration", linear_acceleration=1.0),
        "v limited 1 m/s^2 both ways": INSTANT.replace(
            name="burger+linear_acceleration+deceleration", linear_acceleration=1.0, linear_deceleration=1.0
        ),
        "wheel lag 0.1 s": INSTANT.replace(name="burger+wheel_time_constant", wheel_time_constant=0.1),
        "wheel lag 0.05 s": INSTANT.replace(name="burger+wheel_time_constant", wheel_time_constant=0.05),
    }


def _summary(per_seed: list[tuple[int, float, float, float]]) -> dict:
    a = np.array(per_seed)
    finite = lambda col: np.all(np.isfinite(col))  # noqa: E731
    return {
        "seeds": len(a),
        "converged": float(a[:, 0].mean()),
        "converged_sd": float(a[:, 0].std()),
        "median_t_conv": float(a[:, 1].mean()),
        "median_t_conv_sd": float(a[:, 1].std()) if finite(a[:, 1]) else math.inf,
        "worst_t_conv": float(a[:, 2].mean()),
        "worst_t_conv_sd": float(a[:, 2].std()) if finite(a[:, 2]) else math.inf,
        "median_ratio": float(a[:, 3].mean()),
    }


def closed_loop(quick: bool) -> list[dict]:
    from controllers import simulate
    from controllers.reference import reference_times
    from controllers.scoring import vfile_arguments
    from controllers.simulator import controller_settings
    from controllers.spec import file_spec
    from controllers.starts import ring32
    from controllers.tune.objective import field_robot
    from lyapopt import vfile

    vf = vfile.load("examples/tuned.json")
    c = file_spec(vf)
    own = c.profile
    starts = ring32()
    kw = vfile_arguments(vf, len(starts))
    rows = []
    for name, robot in plants().items():
        reference = reference_times(starts, robot)["rotate_drive_rotate"]
        told = [("the file's (burger)", own)] + ([("the plant's", robot)] if robot != own else [])
        for label, profile in told:
            row = {"plant": name, "controller": label}
            for where, plant, seeds in (("no noise", robot, (0,)), ("field", field_robot(robot), SEEDS[: 2 if quick else 4])):
                per_seed = []
                for seed in seeds:
                    settings = controller_settings(c, plant, 60.0, controller_profile=profile)
                    m, _ = simulate(settings, starts, seed=seed, **kw)
                    t = np.asarray(m.t_conv)
                    per_seed.append((int(np.isfinite(t).sum()), float(np.median(t)), float(np.max(t)), float(np.median(t / reference))))
                row[where] = _summary(per_seed)
                r = row[where]
                print(f"{name:30s} {label:20s} {where:8s} {r['converged']:.2f}/32 median {r['median_t_conv']:.3f} s "
                      f"worst {r['worst_t_conv']:.3f} s ratio {r['median_ratio']:.2f}", flush=True)  # fmt: skip
            rows.append(row)
    return rows


def experiment1() -> list[dict]:
    from controllers.profiles import IDEAL
    from studies.paper import measures_of, simulate_experiments

    horizon = 400.0
    rows = []
    for name, robot in {"ideal": IDEAL, **plants()}.items():
        runs = simulate_experiments(robot, dt_ctrl=5e-4, horizon=horizon)
        runs = {k: v for k, v in runs.items() if k.startswith("P1/")}
        m = measures_of(runs, horizon=horizon)
        row = {"plant": name}
        for mode in ("sampling", "continuous"):
            row[mode] = {k: m[f"P1/{mode}"][k] for k in ("t_conv", "off_line", "final_error")}
        print(f"P1 on {name:30s} " + ", ".join(f"{mode} t_conv {row[mode]['t_conv']:.2f} s off {1e3 * row[mode]['off_line']:.1f} mm"
                                              for mode in ("sampling", "continuous")), flush=True)  # fmt: skip
        rows.append(row)
    return rows


def identification_drive(seconds: float = 30.0, rate: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """(t_cmd ns, u (M, 2)): segments of 1.5 s of straight runs, reversals, turns and arcs."""
    segments = [
        (0.1, 0.0), (0.22, 0.0), (0.0, 0.0), (-0.15, 0.0), (0.0, 2.0), (0.0, -2.84), (0.15, 1.0),
        (0.22, -1.5), (-0.1, 0.5), (0.0, 0.0), (0.2, 0.0), (-0.2, 0.0), (0.05, 2.5), (0.0, 0.0),
        (0.12, -0.8), (0.22, 2.84), (0.0, 1.0), (-0.22, -1.0), (0.1, 0.0), (0.0, 0.0),
    ]  # fmt: skip
    per = int(seconds * rate / len(segments))
    u = np.repeat(np.array(segments, float), per, axis=0)
    t = (1e9 / rate * np.arange(len(u))).astype(np.int64) + 10**9
    return t, u


def identification(quick: bool) -> dict:
    from controllers.field.identify import identify, replay_recording
    from controllers.field.recordings import Recording
    from controllers.profiles import BURGER_INSTANT

    t_cmd, u = identification_drive(20.0 if quick else 30.0)
    t_pose = np.arange(5 * 10**8, int(t_cmd[-1]) + 10**9, int(1e9 / 30)).astype(np.int64)
    structures = {
        "instant": (),
        "wheel_acceleration": ("wheel_acceleration",),
        "linear_acceleration": ("linear_acceleration",),
        "linear_acceleration+deceleration": ("linear_acceleration", "linear_deceleration"),
        "wheel_time_constant": ("wheel_time_constant",),
    }
    truths = {k: v for k, v in plants().items() if k not in ("instant", "wheel lag 0.05 s")}
    truths["mujoco"] = None  # the physics plant (controllers.physics), its servos behind the firmware
    rng = np.random.default_rng(0)
    out = {}
    for truth_name, truth in truths.items():
        if truth is None:
            from controllers.physics import open_loop_poses

            pose = open_loop_poses(t_cmd, u, t_pose)
        else:
            pose = replay_recording(truth, t_cmd, u, t_pose, (0.0, 0.0, 0.0))
        pose = pose + rng.normal(0.0, 0.001, pose.shape) * np.array([1.0, 1.0, 0.0])
        rec = Recording("synthetic", "/odom", t_pose, pose, "/cmd_vel", t_cmd, u)
        row = {}
        for s_name, fields in structures.items():
            t0 = time.perf_counter()
            try:
                fit = identify(rec, BURGER_INSTANT, ("command_latency", "linear_scale", "angular_scale", *fields))
            except FloatingPointError as exc:  # recorded, not hidden
                row[s_name] = {"failed": str(exc), "window_rms_error_m": float("inf"), "whole_rms_error_m": float("inf")}
                continue
            row[s_name] = {
                "whole_rms_error_m": fit.report["whole_rms_error_m"],
                "window_rms_error_m": fit.report["rms_error_m"],
                "fitted": {k: fit.values.get(k) for k in fields},  # None: not determined
                "unobservable": fit.unobservable,
                "seconds": round(time.perf_counter() - t0, 1),
            }
        best = min(row, key=lambda k: row[k]["window_rms_error_m"])
        out[truth_name] = {"fits": row, "best": best}
        print(f"truth {truth_name:30s} best {best:34s} "
              + ", ".join(f"{k} {v['window_rms_error_m'] * 1e3:.2f} mm" for k, v in row.items()), flush=True)  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 field seeds, no experiment 1, a 20 s drive")
    ap.add_argument("--out", default="", help="also write the JSON object to this file")
    args = ap.parse_args()
    from _output import emit  # benchmarks/, the script's folder, is on sys.path

    import lyapopt
    from lyapopt.jsonsafe import json_safe

    lyapopt.configure()
    t0 = time.perf_counter()
    doc = {"quick": args.quick, "closed_loop": closed_loop(args.quick)}
    if not args.quick:
        doc["experiment1"] = experiment1()
    doc["identification"] = identification(args.quick)
    doc["seconds"] = time.perf_counter() - t0
    emit(json_safe(doc), args.out)


if __name__ == "__main__":
    main()

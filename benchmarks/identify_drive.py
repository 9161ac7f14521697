"""How honest identify's stated errors are on the identification drive (docs/identify.md,
"Determined or not" and "The identification drive"): the drive's open-loop commands
(``controllers.field.excitation``, segments back to back at 50 Hz) replayed through a robot whose fields
identify is not told (burger with latency 0.03 s, wheel limit 0.2 m/s, acceleration 0.8 m/s^2,
scales 0.95 / 1.04), poses at 50 Hz with fresh Gaussian noise per copy; identify from burger
on each copy. Per field: the truth, the mean fit, the spread of the fits over the copies (their
standard deviation), their rms deviation from the truth, the mean stated error, and how many
copies are within two stated errors of the truth.

    python benchmarks/identify_drive.py [--copies 8] [--duration 18 40] [--noise 0.001] [--heading-noise 0.001]

The last line is one JSON object {duration: {field: {...}}}.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=8)
    ap.add_argument("--duration", type=float, nargs="+", default=[18.0, 40.0])
    ap.add_argument("--noise", type=float, default=0.001, help="m, on x and y")
    ap.add_argument("--heading-noise", type=float, default=0.001, help="rad")
    args = ap.parse_args()
    import lyapopt

    lyapopt.configure()
    from controllers.field import excitation
    from controllers.field.identify import identify, replay_recording
    from controllers.field.recordings import Recording
    from controllers.profiles import BURGER

    truth = BURGER.replace(
        command_latency=0.03, wheel_limit=0.2, wheel_acceleration=0.8, linear_scale=0.95, angular_scale=1.04
    )
    out = {}
    for duration in args.duration:
        p = excitation.plan(0.5, duration)
        t, u = excitation.commands(p, 0.02)
        tp = np.arange(0.01, t[-1] + 1.0, 0.02)
        tc, tpn = (t * 1e9).astype(np.int64), (tp * 1e9).astype(np.int64)
        clean = np.asarray(replay_recording(truth, tc, u, tpn, (0.2, -0.1, 0.3)))
        fits, errs, seconds = [], [], []
        for seed in range(args.copies):
            rng = np.random.default_rng(seed)
            pose = clean + rng.normal(0.0, 1.0, clean.shape) * np.array([args.noise, args.noise, args.heading_noise])
            t0 = time.perf_counter()
            fit = identify(Recording("synthetic", "/odom", tpn, pose, "/cmd_vel", tc, u), BURGER)
            seconds.append(time.perf_counter() - t0)
            fits.append(fit.values)
            errs.append(fit.stderr)
        row = {}
        for f in ("command_latency", "wheel_limit", "wheel_acceleration", "linear_scale", "angular_scale"):
            got = np.array([v.get(f, np.nan) for v in fits])
            err = np.array([e.get(f, np.nan) for e in errs])
            true = getattr(truth, f)
            row[f] = {
                "truth": true,
                "determined": int(np.isfinite(got).sum()),
                "mean": float(np.nanmean(got)),
                "spread": float(np.nanstd(got, ddof=1)),
                "rms_deviation": float(np.sqrt(np.nanmean((got - true) ** 2))),
                "mean_stated": float(np.nanmean(err)),
                "within_2_errors": int(np.sum(np.abs(got - true) <= 2 * err)),
            }
            r = row[f]
            print(f"{duration:5.0f} s  {f:20s} truth {true:<7g} mean {r['mean']:.5g}  spread {r['spread']:.2g}  "
                  f"rms dev {r['rms_deviation']:.2g}  stated {r['mean_stated']:.2g}  "
                  f"within 2 errors {r['within_2_errors']}/{args.copies}", flush=True)  # fmt: skip
        row["seconds_per_fit"] = float(np.mean(seconds))
        out[str(duration)] = row
    print(json.dumps(out))


if __name__ == "__main__":
    main()

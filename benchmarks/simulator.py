"""Closed-loop throughput: state-steps per second for a batch of P1 sampling runs.

Compares the jitted, vmapped simulator with a plain vectorised NumPy implementation of the same
step (sampling-mode gradient law, box saturation, stopping rule, exact integration, the same
metrics), in the same run. The last line is one JSON object.

    python benchmarks/simulator.py [--quick] [--batch 4096] [--T 10] [--devices 2]

Runs on one device, and sharded over all devices (``shard=True``; lyapopt gives one CPU device per
core by default, ``--devices N`` forces N). The JSON headline is float64 over all devices, under
the published stop rule (stop at once), the step the NumPy reference implements; one more row runs
the default stop rule (approach limit, believed wheels, predicted rest, braking: docs/math.md
section 2, "Stopping") to show its cost.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax
import numpy as np

import lyapopt
from controllers import IDEAL, GradientGains, Settings, get_preset, simulate
from lyapopt.candidates import VALPHA
from lyapopt.stoprule import IMMEDIATE, StopRule

ROUNDS = 7


def numpy_p1(x0: np.ndarray, steps: int, h: float, preset) -> np.ndarray:
    """The same closed loop in NumPy, vectorised over the batch; returns the final states."""
    x = x0.copy()
    n = len(x)
    a = np.zeros((n, 3))
    done = np.zeros(n, bool)
    t_conv = np.full(n, np.inf)
    path = np.zeros(n)
    per = int(round(2 * np.pi / preset.omega / h))
    for k in range(steps):
        t = k * h
        heading = x[:, 2] - 2 * np.pi * np.round(x[:, 2] / (2 * np.pi))  # modulo whole turns
        reached = (np.hypot(x[:, 0], x[:, 1]) <= preset.tol_position) & (np.abs(heading) <= preset.tol_heading)
        t_conv = np.where(reached & ~done, t, t_conv)
        done |= reached
        if k % per == 0:
            g = 2 * np.stack([preset.alpha * x[:, 0], x[:, 1] / preset.alpha, preset.alpha * x[:, 2]], 1)
            c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
            a = -preset.gamma * np.stack([c * g[:, 0] + s * g[:, 1], g[:, 2], s * g[:, 0] - c * g[:, 1]], 1)
        amp = np.sqrt(preset.omega * np.abs(a[:, 2]))
        u1 = a[:, 0] + preset.k1 * amp * np.sign(a[:, 2]) * np.cos(preset.omega * t)
        u2 = a[:, 1] + preset.k2 * amp * np.sin(preset.omega * t)
        u1 = np.where(done, 0.0, np.clip(u1, -0.22, 0.22))
        u2 = np.where(done, 0.0, np.clip(u2, -2.84, 2.84))
        half = 0.5 * u2 * h
        chord = u1 * h * np.sinc(half / np.pi)
        mid = x[:, 2] + half
        x = np.stack([x[:, 0] + chord * np.cos(mid), x[:, 1] + chord * np.sin(mid), x[:, 2] + 2 * half], 1)
        path += np.abs(u1) * h
    return x


def starts(batch: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    ang = rng.uniform(0, 2 * np.pi, batch)
    return np.stack([0.7 * np.cos(ang), 0.7 * np.sin(ang), rng.uniform(-np.pi, np.pi, batch)], 1)


def jax_run(batch: int, horizon: float, preset, precision: str = "float64", shard: bool = False, stop=IMMEDIATE):
    """(a compiled call that simulates the batch and waits for it, its controller updates)."""
    # the ideal box and the published stop rule: the NumPy reference below implements the same
    # step (no firmware path); every block of the horizon, as the NumPy reference runs it (no
    # early stop of settled chunks)
    settings = Settings(
        horizon=horizon, tol_position=preset.tol_position, precision=precision, robot=IDEAL,
        stop_settled=False, stop=stop,
    )  # fmt: skip
    x0 = starts(batch)
    args = dict(
        V=VALPHA.V,
        v_params={"alpha": np.full(batch, preset.alpha)},
        gains=GradientGains(preset.gamma, preset.k1, preset.k2, preset.omega),
        shard=shard,
    )

    def call():
        m, _ = simulate(settings, x0, **args)
        np.asarray(m.t_conv)

    call()  # compile
    return call, settings.steps


def seconds(call) -> float:
    t0 = time.perf_counter()
    call()
    return time.perf_counter() - t0


def time_jax(batch: int, horizon: float, preset, precision: str = "float64", repeats: int = 3, shard: bool = False):
    """Best of ``repeats`` timed calls after one compiling call; (seconds, steps)."""
    call, steps = jax_run(batch, horizon, preset, precision, shard)
    return min(seconds(call) for _ in range(repeats)), steps


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--T", type=float, default=None, help="horizon, s (default 10; quick 2)")
    ap.add_argument(
        "--devices", type=int, default=None, help="forced host devices (default: lyapopt's, one per core)"
    )
    return ap.parse_args()


def compiled_runs(batch: int, horizon: float, preset, devices: int) -> tuple[dict, int, int]:
    """Every implementation, compiled: (call and steps by key, the JAX steps, the NumPy steps)."""
    runs = {
        (shard, precision): jax_run(batch, horizon, preset, precision, shard=shard)
        for shard in ((False, True) if devices > 1 else (False,))
        for precision in ("float64", "float32")
    }
    runs["stop rule"] = jax_run(batch, horizon, preset, "float64", shard=devices > 1, stop=StopRule())
    steps = next(iter(runs.values()))[1]
    np_steps = min(steps, 400)
    x_np = starts(batch)
    runs["numpy"] = (lambda: numpy_p1(x_np, np_steps, 5e-4, preset), np_steps)
    return runs, steps, np_steps


def interleaved(runs: dict) -> dict:
    """The best seconds of each run over ROUNDS rounds."""
    # the machine's speed drifts by tens of percent over seconds (a shared VM): every round times
    # each implementation once, so that the best of each comes from the same stretch of time
    best = {key: np.inf for key in runs}
    for _ in range(ROUNDS):
        for key, (call, _) in runs.items():
            best[key] = min(best[key], seconds(call))
    return best


def scaling_rows(horizon: float, preset, devices: int) -> list[dict]:
    """Time against batch and horizon, float64, on one device and sharded; printed."""
    scaling = []
    print("scaling (float64):")
    for shard in (False, True) if devices > 1 else (False,):
        for b in (512, 4096, 16384):
            for T in (horizon / 5, horizon):
                t, s = time_jax(b, T, preset, repeats=1, shard=shard)
                n = devices if shard else 1
                scaling.append(
                    {"batch": b, "horizon": T, "devices": n, "seconds": t, "steps_per_s": b * s / t}
                )
                print(f"  {n} device(s), batch {b:>6}, horizon {T:>5g} s: {t:8.3f} s, {b * s / t:.3e} /s")
    return scaling


def main() -> None:
    args = parse_args()
    lyapopt.configure(args.devices)  # before the first JAX computation: float64, the device count

    horizon = args.T or (2.0 if args.quick else 10.0)
    preset = get_preset("P1")
    devices = jax.device_count()
    runs, steps, np_steps = compiled_runs(args.batch, horizon, preset, devices)
    best_shard = devices > 1
    best = interleaved(runs)
    t_np = best.pop("numpy")
    np_rate = args.batch * np_steps / t_np
    rates = {key: (best[key], args.batch * steps / best[key]) for key in best}
    print(
        f"P1 sampling, batch {args.batch}, dt_ctrl 0.5 ms, horizon {horizon:g} s ({steps} steps), "
        f"{devices} JAX device(s), {os.cpu_count()} cores; best of {ROUNDS} interleaved rounds"
    )
    print(f"{'implementation':<34}{'seconds':>10}{'state-steps/s':>16}{'vs numpy':>10}")
    print(f"{'numpy float64':<34}{t_np:>10.3f}{np_rate:>16.3e}{1.0:>10.2f}   ({np_steps} steps)")
    rule_rate = rates.pop("stop rule")[1]
    for (shard, precision), (t, rate) in rates.items():
        label = f"jax {precision}{' control' if precision == 'float32' else ''}, {devices if shard else 1} device(s)"
        print(f"{label:<34}{t:>10.3f}{rate:>16.3e}{rate / np_rate:>10.2f}")
    label = f"jax float64, default stop rule, {devices if best_shard else 1} device(s)"
    print(f"{label:<34}{args.batch * steps / rule_rate:>10.3f}{rule_rate:>16.3e}{rule_rate / np_rate:>10.2f}")
    scaling = [] if args.quick else scaling_rows(horizon, preset, devices)
    head, f32 = rates[(best_shard, "float64")][1], rates[(best_shard, "float32")][1]
    print(
        json.dumps(
            {
                "jax_steps_per_s": head,
                "numpy_steps_per_s": np_rate,
                "ratio": head / np_rate,
                "jax_float32_steps_per_s": f32,
                "ratio_float32": f32 / np_rate,
                "jax_one_device_steps_per_s": rates[(False, "float64")][1],
                "jax_stop_rule_steps_per_s": rule_rate,
                "stop_rule_cost": 1.0 - rule_rate / head,
                "devices": devices,
                "scaling": scaling,
            }
        )
    )


if __name__ == "__main__":
    main()

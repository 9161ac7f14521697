"""Flow time T[V] (lyapopt.flowtime): JAX (jit, vmap over starts and candidates) against a plain
NumPy implementation of the same computation, measured in the same run; the two values must agree.

The workload is the search's: full quadratics V = x^T P x, the 32 ring starts, tune's gains and
limits (examples/tuned.json), the search's pass (32 RK4 steps in log V, 16 phases) and the full
pass (64, 32). The NumPy reference vectorises over the starts and phases and loops over the
candidates and the RK4 steps, with grad V = 2 P x written out.

    python benchmarks/flow_time.py [--candidates 64] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np

import lyapopt

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def numpy_flow_time(P, x0, gains, limits, tol_points, steps, phases) -> np.ndarray:
    """T(x0) for V = x^T P x at every start x0 (S, 3), the RK4 of lyapopt.flowtime in NumPy."""
    gamma, k1, k2, omega, delta = gains
    vmax, wmax, wheel, sep = limits
    th = (np.arange(phases) + 0.5) * (2 * math.pi / phases)
    cos, sin = np.cos(th), np.sin(th)

    def rates(x):  # x (S, 3)
        v = np.einsum("si,ij,sj->s", x, P, x)
        p = 2.0 * x @ P
        pn2 = np.maximum(np.sum(p * p, axis=1), np.finfo(float).tiny)
        c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
        a = -gamma * np.stack([c * p[:, 0] + s * p[:, 1], p[:, 2], s * p[:, 0] - c * p[:, 1]], axis=1)
        amp = np.sqrt(omega) * (np.sqrt(np.abs(a[:, 2]) + delta) - np.sqrt(delta))  # the softened amplitude
        u1 = a[:, :1] + (k1 * amp * np.sign(a[:, 2]))[:, None] * cos
        u2 = a[:, 1:2] + (k2 * amp)[:, None] * sin
        ex = np.maximum(np.abs(u1) / vmax, np.abs(u2) / wmax)
        if wheel is not None:
            ex = np.maximum(ex, (np.abs(u1) + 0.5 * sep * np.abs(u2)) / wheel)
        sbar = np.maximum(ex, 1.0).mean(axis=1)
        return (v / pn2)[:, None] * p, sbar * v / (gamma * pn2)

    c_tol = np.min(np.einsum("ni,ij,nj->n", tol_points, P, tol_points))
    v0 = np.einsum("si,ij,sj->s", x0, P, x0)
    dm = (np.minimum(np.log(c_tol) - np.log(v0), 0.0) / steps)[:, None]
    x, total = x0.copy(), np.zeros(len(x0))
    for _ in range(steps):
        k1_, c1 = rates(x)
        k2_, c2 = rates(x + 0.5 * dm * k1_)
        k3_, c3 = rates(x + 0.5 * dm * k2_)
        k4_, c4 = rates(x + dm * k3_)
        x = x + dm / 6.0 * (k1_ + 2 * k2_ + 2 * k3_ + k4_)
        total += -dm[:, 0] / 6.0 * (c1 + 2 * c2 + 2 * c3 + c4)
    return total


def best_of(f, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t)
    return best


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=3)
    return ap.parse_args()


def workload(candidates: int):
    """The search's: tune's controller's flow setting from ring32, ``candidates`` random full
    quadratics P = I + 0.3 G G^T (seed 0), and the NumPy reference's arguments (starts, gains,
    limits, tolerance points)."""
    from controllers.spec import ControllerSpec
    from controllers.starts import ring32
    from lyapopt.flowtime import tolerance_points

    with open(os.path.join(ROOT, "examples", "tuned.json")) as fh:
        controller = ControllerSpec.from_json(json.load(fh)["controller"])
    setting = controller.flow_setting(ring32())
    rng = np.random.default_rng(0)
    g = rng.normal(size=(candidates, 3, 3))
    P = np.eye(3) + 0.3 * np.einsum("cij,ckj->cik", g, g)
    x0 = setting.starts
    g_ = setting.gains
    gains = (g_.gamma, g_.k1, g_.k2, g_.omega, g_.softening)
    lim = tuple(setting.limits)
    edge = tolerance_points(setting.tol)
    return setting, P, (x0, gains, lim, edge)


def quadratic_V(P, x):
    return x @ (P @ x)


def time_pass(setting, P, reference, name: str, steps: int, phases: int, repeats: int) -> dict:
    """One pass (``steps`` RK4 steps, ``phases`` phases) over every candidate, JAX against NumPy
    (``reference``: its starts, gains, limits and tolerance points); the table's row."""
    import jax
    import jax.numpy as jnp

    x0, gains, lim, edge = reference
    batch = jax.jit(jax.vmap(lambda p: setting.times(quadratic_V, p, steps, phases).time))
    Pj = jnp.asarray(P)
    t = time.perf_counter()
    jax.block_until_ready(batch(Pj))
    compile_s = time.perf_counter() - t
    jax_s = best_of(lambda: jax.block_until_ready(batch(Pj)), repeats)
    got = np.asarray(batch(Pj))
    numpy_s = best_of(lambda: [numpy_flow_time(p, x0, gains, lim, edge, steps, phases) for p in P], repeats)
    want = np.stack([numpy_flow_time(p, x0, gains, lim, edge, steps, phases) for p in P])
    err = float(np.max(np.abs(got - want) / want))
    assert err < 1e-8, f"JAX and NumPy differ by {err:.2e} (relative)"
    evals = len(P) * len(x0) * steps * 4 * phases  # (candidate, start, stage, phase)
    return {
        "pass": name,
        "candidates": len(P),
        "starts": len(x0),
        "jax_s": round(jax_s, 4),
        "numpy_s": round(numpy_s, 4),
        "ratio": round(numpy_s / jax_s, 2),
        "jax_evals_per_s": float(f"{evals / jax_s:.3g}"),
        "compile_s": round(compile_s, 2),
        "max_rel_diff": float(f"{err:.2g}"),
    }


def print_table(rows: list[dict]) -> None:
    print(f"{'pass':12s} {'JAX s':>8s} {'NumPy s':>8s} {'ratio':>6s} {'evals/s':>9s} {'compile':>7s} {'max rel diff':>12s}")
    for r in rows:
        print(
            f"{r['pass']:12s} {r['jax_s']:8.4f} {r['numpy_s']:8.4f} {r['ratio']:6.2f} {r['jax_evals_per_s']:9.3g} "
            f"{r['compile_s']:7.2f} {r['max_rel_diff']:12.2g}"
        )


def main() -> None:
    args = parse_args()
    lyapopt.configure()
    from lyapopt.flowtime import PHASES, STEPS, TRAIN_PHASES, TRAIN_STEPS

    setting, P, reference = workload(args.candidates)
    rows = [
        time_pass(setting, P, reference, name, steps, phases, args.repeats)
        for name, steps, phases in (("search pass", TRAIN_STEPS, TRAIN_PHASES), ("full pass", STEPS, PHASES))
    ]
    print_table(rows)
    print(json.dumps({"rows": rows}))


if __name__ == "__main__":
    main()

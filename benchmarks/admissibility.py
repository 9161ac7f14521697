"""Throughput of J_X on the unicycle with a diagonal quadratic.

Measures points per second of J_X[V] (value and error estimate, i.e. the primary Gauss-Legendre
rule with n nodes per axis plus its n/2 reference rule) for one candidate and for a batch of
candidates, against a plain vectorised NumPy implementation of the same two rules, in the same run.
The last line printed is one JSON object.

    python benchmarks/admissibility.py [--quick] [--n 64] [--batch 1024]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import lyapopt
from lyapopt.candidates import DIAG
from lyapopt.functional import admissibility_batch
from lyapopt.quadrature import GaussLegendre
from lyapopt.systems import UNICYCLE


def numpy_tensor_mean(c: np.ndarray, nodes, weights) -> float:
    """Plain vectorised NumPy: the whole grid at once, no structure exploited."""
    x1, x2, x3 = np.meshgrid(*nodes, indexing="ij")
    w = np.einsum("i,j,k->ijk", *weights)
    p1, p2, p3 = 2 * c[0] * x1, 2 * c[1] * x2, 2 * c[2] * x3
    rho = np.abs(p1 * np.sin(x3) - p2 * np.cos(x3))
    pn2 = p1 * p1 + p2 * p2 + p3 * p3
    valid = pn2 > 0
    ratio = np.where(valid, rho * rho / np.where(valid, pn2, 1.0), 0.0)
    return float(np.sum(w * ratio) / np.sum(w * valid))


def numpy_J(c: np.ndarray, rule: GaussLegendre, domain) -> tuple[float, float]:
    prim, ref = rule.primary(domain), rule.reference(domain)
    v = numpy_tensor_mean(c, prim.nodes, prim.weights)
    return v, abs(v - numpy_tensor_mean(c, ref.nodes, ref.weights))


def best_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller batch, fewer repeats")
    ap.add_argument("--n", type=int, default=64, help="Gauss-Legendre nodes per axis (default 64)")
    ap.add_argument("--batch", type=int, default=None, help="candidates in the batch (default 1024)")
    args = ap.parse_args()
    lyapopt.configure()
    batch = args.batch or (128 if args.quick else 1024)
    repeat = 2 if args.quick else 3
    domain = lyapopt.Box.cube()
    rule = GaussLegendre(args.n)
    points = rule.primary(domain).size + rule.reference(domain).size

    rng = np.random.default_rng(0)
    cands = rng.uniform(0.25, 4.0, size=(batch, 3))
    params = {f"c{i + 1}": cands[:, i] for i in range(3)}
    one = {k: v[:1] for k, v in params.items()}

    def jax_one():
        return admissibility_batch(DIAG.V, one, UNICYCLE, domain, rule=rule)

    def jax_batch():
        return admissibility_batch(DIAG.V, params, UNICYCLE, domain, rule=rule)

    ref = jax_one()  # compile
    jax_batch()
    t_one = best_time(jax_one, repeat)
    t_batch = best_time(jax_batch, repeat)

    n_np = 2 if args.quick else 4
    t_np = best_time(lambda: [numpy_J(c, rule, domain) for c in cands[:n_np]], repeat) / n_np
    v_np, _ = numpy_J(cands[0], rule, domain)
    assert abs(v_np - float(ref.value[0])) < 1e-12, (v_np, ref.value[0])

    rows = [
        ("numpy, 1 candidate", t_np, points / t_np),
        ("jax, 1 candidate", t_one, points / t_one),
        (f"jax, batch of {batch}", t_batch, batch * points / t_batch),
    ]
    print(f"J_X, unicycle, diagonal quadratic, Gauss-Legendre {args.n}^3 + {args.n // 2}^3 points, float64")
    print(f"{'case':<24}{'seconds':>12}{'points/s':>14}{'vs numpy':>10}")
    for name, t, pps in rows:
        print(f"{name:<24}{t:>12.4f}{pps:>14.3e}{pps / rows[0][2]:>10.1f}")
    result = {
        "jax_points_per_s": rows[2][2],
        "numpy_points_per_s": rows[0][2],
        "ratio": rows[2][2] / rows[0][2],
        "batch_candidates_per_s": batch / t_batch,
        "single_candidate_points_per_s": rows[1][2],
        "n": args.n,
        "batch": batch,
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()

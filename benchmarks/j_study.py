"""Does a lower J_X give closed-loop paths that track the gradient flow better? The paper's claim,
tested as pre-registered in docs/j-study.md ("Design").

For every candidate V (published, diag, quadratic, valpha, lateral, sos; not normalised): J_X
(X = [-1, 1]^3, U = R^2, q = 2, octant Gauss-Legendre 16 nodes per axis and octant), and the closed
loop at two gain sets (``own``: gamma the largest whose raw inputs at every start fit the ideal box,
k1 0.5, k2 8, omega 2 pi; ``fixed``: P1's) x two modes x two profiles (ideal, burger), from starts
inside X. Tracking metrics compare the closed-loop path with the gradient-flow path of the same V
from the same start (``studies.tracking``); t_conv runs are censored at the horizon and ranked
by the distance left. Spearman's rho of J_X with each metric over candidates, per family, with a
95 % percentile bootstrap interval (2000 resamples, seed 0).

Progress on stderr; the last stdout line is one JSON object (also written to --out).

    python benchmarks/j_study.py --quick [--out benchmarks/records/j_study_quick.json]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

import lyapopt
from lyapopt.candidates import ParamSpec, callable_family

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # studies/ sits beside benchmarks/

HERE = os.path.dirname(os.path.abspath(__file__))
FAMILIES = ("published", "diag", "quadratic", "valpha", "lateral", "sos")
MODES = ("sampling", "continuous")
PROFILES = ("ideal", "burger")
GAINS = ("own", "fixed")
TRACK_METRICS = ("tracking", "d50", "d90", "path_ratio", "excursion", "reversals")
# added after the first run (not pre-registered): the rms distance of the position alone, since the
# heading's share dominates the state distance of `tracking`
POST_HOC_METRICS = ("tracking_xy",)
METRICS = TRACK_METRICS + POST_HOC_METRICS + ("median_t_conv",)
K1, K2, OMEGA = 0.5, 8.0, 2 * math.pi  # P1's, k1 k2 = 4
FIXED_GAMMA = 0.05
BOX = (0.22, 2.84)  # the ideal box, m/s and rad/s
DT_CTRL, BLOCK = 1e-3, 10  # s, updates per logged sample (10 ms)
SAMPLE = DT_CTRL * BLOCK
T_INIT = 5.0  # s, the initial stage (five periods)
FLOW_SPAN = 4  # the flow is followed over FLOW_SPAN windows
TOL = (0.005, 0.05)


# ---------------------------------------------------------------- one V for every family


def _exponents():
    from lyapopt.candidates.polynomial import monomial_exponents

    return monomial_exponents(3, 2)  # x1, x2, x3, then the six of degree 2


def universal_V(params, x):
    """V = m(x)^T Q m(x) + c (x2 cos x3 - x1 sin x3)^2, m the monomials of degree 1 and 2: a
    quadratic is Q = blockdiag(P, 0), c = 0; the lateral family c > 0; sos a full Q."""
    from lyapopt.candidates.polynomial import monomials
    from lyapopt.candidates.quadratic import lateral_offset

    m = monomials(x, _exponents())
    return m @ (params["Q"] @ m) + params["c"] * lateral_offset(x) ** 2


UNIVERSAL = callable_family(
    "j-study", universal_V, (ParamSpec("Q", (9, 9)), ParamSpec("c")), description="m^T Q m + c lateral^2"
)


def _embed(p: np.ndarray) -> np.ndarray:
    q = np.zeros((9, 9))
    q[:3, :3] = p
    return q


def candidates(scale: int, seed: int = 0) -> tuple[dict[str, np.ndarray], list[str], list[str]]:
    """({"Q": (C, 9, 9), "c": (C,)}, family per candidate, name per candidate)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    Q, c, fam, names = [], [], [], []

    def add(q, cc, f, name):
        Q.append(q)
        c.append(cc)
        fam.append(f)
        names.append(name)

    table = [(1, 1, 1), (2, 1, 1), (0.5, 1, 1), (1, 2, 1), (1, 0.5, 1), (1, 1, 2), (1, 1, 0.5)]
    for t in table:
        add(_embed(np.diag(np.array(t, float))), 0.0, "published", "diag(%g,%g,%g)" % t)
    for a in (2.0, 4.0, 10.0):
        add(_embed(np.diag([a, 1 / a, a])), 0.0, "published", f"V_{a:g}")

    def rotated():
        lam = np.exp(rng.uniform(math.log(0.25), math.log(4.0), 3))
        rot = Rotation.random(random_state=rng).as_matrix()
        return (rot * lam) @ rot.T

    for i in range(25 * scale):
        add(_embed(np.diag(np.exp(rng.uniform(math.log(0.25), math.log(4.0), 3)))), 0.0, "diag", f"diag{i}")
    for i in range(25 * scale):
        add(_embed(rotated()), 0.0, "quadratic", f"quadratic{i}")
    for i in range(15 * scale):
        a = math.exp(rng.uniform(0.0, math.log(10.0)))
        add(_embed(np.diag([a, 1 / a, a])), 0.0, "valpha", f"valpha{i}")
    for i in range(20 * scale):
        add(_embed(rotated()), math.exp(rng.uniform(math.log(0.1), math.log(4.0))), "lateral", f"lateral{i}")
    for i in range(20 * scale):
        g = rng.normal(size=(9, 9))
        add(_embed(rotated()) + 0.25 * g @ g.T / 9 + 0.01 * np.eye(9), 0.0, "sos", f"sos{i}")
    params = {"Q": np.stack([0.5 * (q + q.T) for q in Q]), "c": np.array(c)}
    return params, fam, names


def starts(full: bool) -> np.ndarray:
    from controllers.starts import ring

    headings = (0.0, 0.75, -0.75) if full else (0.0,)
    return np.concatenate([ring(0.707, headings=(math.degrees(h),)) for h in headings])


# ---------------------------------------------------------------- J_X and the gains


def j_x(params):
    from lyapopt.problem import Problem
    from lyapopt.quadrature import GaussLegendre

    return Problem(rule=GaussLegendre(32)).score(UNIVERSAL, params, progress=False)


def own_gamma(params, x0: np.ndarray) -> np.ndarray:
    """Per candidate: the largest gamma <= 1 for which the raw inputs at every start fit the box,
    |a_1| + k1 sqrt(omega |a_12|) <= 0.22 and |a_2| + k2 sqrt(omega |a_12|) <= 2.84 (a = -gamma b,
    b = F^-1 grad V; bisection in log gamma, both sides grow with gamma)."""
    import jax
    import jax.numpy as jnp

    from lyapopt.systems import Unicycle

    def b_of(prm, x):
        return Unicycle.extended_matrix_inverse(x) @ jax.grad(lambda y: universal_V(prm, y))(x)

    b = np.abs(np.asarray(jax.vmap(lambda prm: jax.vmap(lambda x: b_of(prm, x))(jnp.asarray(x0)))(params)))  # (C, S, 3)

    def fits(g):
        amp = np.sqrt(OMEGA * g[:, None] * b[..., 2])
        u1 = g[:, None] * b[..., 0] + K1 * amp
        u2 = g[:, None] * b[..., 1] + K2 * amp
        return np.all((u1 <= BOX[0]) & (u2 <= BOX[1]), axis=1)

    lo, hi = np.full(len(b), math.log(1e-8)), np.zeros(len(b))
    ok_hi = fits(np.exp(hi))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        ok = fits(np.exp(mid))
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return np.where(ok_hi, 1.0, np.exp(lo))


# ---------------------------------------------------------------- closed loop and metrics


def run_setting(params_r, x0_r, gamma_r, mode, profile, window, horizon, flow, v_flow):
    """Per run: the tracking metrics over the window and the censored convergence inputs."""
    from controllers.laws import GradientGains
    from controllers.profiles import BURGER, IDEAL
    from controllers.simulator import Settings, simulate
    from studies import tracking

    robot = {"ideal": IDEAL, "burger": BURGER}[profile]
    gains = GradientGains(gamma_r, np.full_like(gamma_r, K1), np.full_like(gamma_r, K2), np.full_like(gamma_r, OMEGA))
    common = dict(mode=mode, dt_ctrl=DT_CTRL, robot=robot, block=BLOCK, tol_position=TOL[0], tol_heading=TOL[1])
    _, traj = simulate(Settings(horizon=window, log=True, **common), x0_r, V=universal_V, v_params=params_r, gains=gains)
    x, u1 = np.asarray(traj.x), np.asarray(traj.u)[..., 0]
    k = x.shape[1]
    v_x = tracking.values_along(universal_V, params_r, x)
    v0 = v_x[:, 0]
    init = int(round(T_INIT / SAMPLE))
    out = {
        "tracking": tracking.rms_distance(x, flow),
        "tracking_xy": tracking.rms_distance(x[..., :2], flow[..., :2]),
        "d50": tracking.progress_distance(x, flow, v_x, v_flow, v0, 0.5),
        "d90": tracking.progress_distance(x, flow, v_x, v_flow, v0, 0.9),
        "path_ratio": tracking.path_ratio(x),
        "excursion": tracking.excursion(x[:, :init], flow),
        "reversals": tracking.reversals(u1[:, :init]).astype(float),
    }
    assert k == int(round(window / SAMPLE))
    m, _ = simulate(Settings(horizon=horizon, **common), x0_r, V=universal_V, v_params=params_r, gains=gains)
    out["t_conv"] = np.asarray(m.t_conv)
    out["final_distance"] = np.hypot(np.asarray(m.final_error), np.asarray(m.final_heading))
    return out


def per_candidate(runs: dict, C: int, S: int, horizon: float) -> dict[str, np.ndarray]:
    from studies import tracking

    out = {k: np.median(runs[k].reshape(C, S), axis=1) for k in TRACK_METRICS + POST_HOC_METRICS}
    score = tracking.censored_score(runs["t_conv"], runs["final_distance"], horizon).reshape(C, S)
    out["median_t_conv"] = tracking.lower_median(score, axis=1)
    out["_score"] = score
    out["converged"] = np.isfinite(runs["t_conv"]).reshape(C, S).sum(axis=1)
    return out


def correlate(J, values: np.ndarray, resamples: int, seed: int):
    from studies import tracking

    r = tracking.spearman(J, values)
    ci = tracking.bootstrap_ci(J, values, resamples=resamples, seed=seed)
    return {"r": r, "ci95": None if ci is None else list(ci)}


def verdict(cell, predicted: int) -> str:
    """holds: the interval excludes 0 on the predicted side; contradicted: on the other side."""
    ci = cell["ci95"]
    if ci is None:
        return "n/a"
    if (predicted > 0 and ci[0] > 0) or (predicted < 0 and ci[1] < 0):
        return "holds"
    if (predicted > 0 and ci[1] < 0) or (predicted < 0 and ci[0] > 0):
        return "contradicted"
    return "inconclusive"


HYPOTHESES = {  # (metric, modes, predicted sign)
    "H1": (("tracking",), ("sampling",), +1),
    "H2": (("tracking",), ("continuous",), +1),
    "H3": (("d50", "d90"), MODES, +1),
    "H4": (("path_ratio",), MODES, +1),
    "H5": (("excursion", "reversals"), MODES, +1),
    "H6": (("median_t_conv",), MODES + ("both",), -1),
}


def _fmt(c) -> str:
    if c is None or c["r"] is None:
        return "n/a"
    ci = c["ci95"]
    return f"{c['r']:+.3f}" + ("" if ci is None else f" [{ci[0]:+.3f}, {ci[1]:+.3f}]")


def render(doc: dict) -> str:
    """The results tables of docs/j-study.md from the JSON object (``--render``): per
    (gains, profile, mode), rho with its 95 % interval, all candidates and per family."""
    lines = []
    cells = doc["cells"]
    for key in cells:
        if key.endswith("both"):
            continue
        lines += [f"**{key}** (converged runs within the horizon: {doc['converged'][key]} of {doc['candidates'] * doc['starts']})", ""]
        lines.append("| family | " + " | ".join(METRICS) + " |")
        lines.append("|---" * (len(METRICS) + 1) + "|")
        for f, ms in cells[key].items():
            n = doc["candidates"] if f == "all" else doc["families"][f]
            lines.append(f"| {f} ({n}) | " + " | ".join(_fmt(ms.get(m)) for m in METRICS) + " |")
        lines.append("")
    lines.append("median_t_conv with both modes' runs pooled (lower median of 2 x starts runs):")
    lines.append("")
    lines.append("| gains/profile | " + " | ".join(("all",) + FAMILIES) + " |")
    lines.append("|---" * (len(FAMILIES) + 2) + "|")
    for key in cells:
        if key.endswith("both"):
            lines.append(f"| {key.removesuffix('/both')} | " + " | ".join(_fmt(cells[key][f]["median_t_conv"]) for f in ("all",) + FAMILIES) + " |")
    return "\n".join(lines) + "\n"


def log(msg: str, t0: float) -> None:
    print(f"[{time.perf_counter() - t0:7.1f} s] {msg}", file=sys.stderr, flush=True)


def rnd(v, digits=4):
    return None if v is None else round(float(v), digits)


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="115 candidates x 8 starts, window 20 s, horizon 60 s")
    ap.add_argument("--seed", type=int, default=0, help="of the candidates and the bootstrap")
    ap.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples")
    ap.add_argument("--out", default="", help="also write the JSON object to this file")
    ap.add_argument("--render", default="", help="print the markdown tables of an earlier run's JSON file and exit")
    return ap.parse_args()


def run_all(params, x0: np.ndarray, gam: dict, C: int, window: float, horizon: float, t0: float) -> dict[str, dict]:
    """Every (gains, profile, mode) setting from every start, and per (gains, profile) both modes'
    runs pooled: the per-candidate metrics by key."""
    from studies import tracking

    S = len(x0)
    params_r = {k: np.repeat(v, S, axis=0) for k, v in params.items()}
    x0_r = np.tile(x0, (C, 1))
    window_k = int(round(window / SAMPLE))
    results: dict[str, dict] = {}
    for g in GAINS:
        gamma_r = np.repeat(gam[g], S)
        flow = tracking.gradient_flow_path(universal_V, params_r, x0_r, gamma_r, SAMPLE, FLOW_SPAN * window_k)
        v_flow = tracking.values_along(universal_V, params_r, flow)
        log(f"{g}: gradient-flow paths, median progress in the window {np.median(1 - v_flow[:, window_k - 1] / v_flow[:, 0]):.3f}", t0)
        for profile in PROFILES:
            for mode in MODES:
                runs = run_setting(params_r, x0_r, gamma_r, mode, profile, window, horizon, flow, v_flow)
                pc = per_candidate(runs, C, S, horizon)
                results[f"{g}/{profile}/{mode}"] = pc
                log(
                    f"{g}/{profile}/{mode}: converged {int(pc['converged'].sum())}/{C * S}, "
                    f"median tracking {np.median(pc['tracking']):.4f}",
                    t0,
                )
            both = np.concatenate([results[f"{g}/{profile}/{m}"]["_score"] for m in MODES], axis=1)
            results[f"{g}/{profile}/both"] = {"median_t_conv": tracking.lower_median(both, axis=1)}
    return results


def correlation_cells(results: dict, J: np.ndarray, fam: np.ndarray, resamples: int, seed: int) -> dict[str, dict]:
    """Spearman's rho of J_X with each metric of each setting, all candidates and per family."""
    C = len(fam)
    cells: dict[str, dict] = {}
    for key, pc in results.items():
        cells[key] = {}
        for f in ("all",) + FAMILIES:
            sel = np.ones(C, bool) if f == "all" else fam == f
            cells[key][f] = {
                m: correlate(J[sel], pc[m][sel], resamples, seed)
                for m in (METRICS if not key.endswith("both") else ("median_t_conv",))
            }
    return cells


def headline(cells: dict) -> dict:
    """All candidates, own gains, ideal: each metric per mode, and t_conv with both modes pooled."""
    head = {}
    for mode in MODES:
        for m in METRICS:
            head[f"{m}_{mode}"] = cells[f"own/ideal/{mode}"]["all"][m]
    head["median_t_conv"] = cells["own/ideal/both"]["all"]["median_t_conv"]
    return head


def hypothesis_verdicts(cells: dict) -> dict:
    """H1-H6's verdicts on the headline cells, and H7's counts over every cell."""
    verdicts = {}
    for h, (ms, modes, sign) in HYPOTHESES.items():
        verdicts[h] = {
            f"{m}_{mode}": verdict(cells[f"own/ideal/{mode}"]["all"][m], sign)
            for m in ms
            for mode in modes
            if m in cells[f"own/ideal/{mode}"]["all"]
        }
    # H7: every (gains, profile, mode, family) cell of H1-H5's metrics, counted by verdict
    h7: dict[str, dict[str, int]] = {}
    for key, fams in cells.items():
        if key.endswith("both"):
            continue
        for ms in fams.values():
            for m in TRACK_METRICS:
                v = verdict(ms[m], +1)
                h7.setdefault(m, {}).setdefault(v, 0)
                h7[m][v] += 1
    verdicts["H7"] = h7
    return verdicts


def print_headline(head: dict, C: int) -> None:
    print(f"Spearman rho of J_X, all {C} candidates, own gains, ideal (95 % bootstrap interval)")
    for k, c in head.items():
        ci = c["ci95"]
        print(f"  {k:<30} {c['r']:+.3f}  [{ci[0]:+.3f}, {ci[1]:+.3f}]" if c["r"] is not None and ci else f"  {k:<30} n/a")


def record(
    args, *, S: int, window: float, horizon: float, J, est, gam: dict, fam: np.ndarray, names, head: dict,
    verdicts: dict, cells: dict, results: dict, seconds: float,
) -> dict:
    """The JSON object: the headline, the verdicts, every cell, the post-hoc correlations and the
    per-candidate numbers."""
    C = len(fam)
    return {
        "spearman": {"J": {k: rnd(c["r"]) for k, c in head.items()}},
        "ci95": {"J": {k: (None if c["ci95"] is None else [rnd(v) for v in c["ci95"]]) for k, c in head.items()}},
        "candidates": C,
        "families": {f: int((fam == f).sum()) for f in FAMILIES},
        "starts": S,
        "window_s": window,
        "horizon_s": horizon,
        "resamples": args.resamples,
        "seed": args.seed,
        "verdicts": verdicts,
        "cells": {
            key: {f: {m: {"r": rnd(c["r"]), "ci95": None if c["ci95"] is None else [rnd(v) for v in c["ci95"]]} for m, c in ms.items()} for f, ms in fams.items()}
            for key, fams in cells.items()
        },
        "converged": {k: int(pc["converged"].sum()) for k, pc in results.items() if "converged" in pc},
        # added after the first run (not pre-registered): how J_X goes with the own gamma, a confounder
        # of every own-gains cell (a larger gamma is a faster flow and a faster closed loop)
        "post_hoc": {
            "J_vs_own_gamma": {
                f: correlate(J[sel], gam["own"][sel], args.resamples, args.seed)
                for f, sel in [("all", np.ones(C, bool))] + [(f, fam == f) for f in FAMILIES]
            }
        },
        "J_range": [rnd(J.min()), rnd(J.max())],
        "J_error_max": float(f"{est.error.max():.2g}"),
        "own_gamma_range": [rnd(gam["own"].min(), 5), rnd(gam["own"].max(), 5)],
        "per_candidate": {
            "name": names,
            "family": fam.tolist(),
            "J": [rnd(v, 6) for v in J],
            "own_gamma": [rnd(v, 6) for v in gam["own"]],
        },
        "seconds": seconds,
    }


def main() -> None:
    args = parse_args()
    from _output import emit, read  # benchmarks/, the script's folder, is on sys.path
    if args.render:
        print(render(read(args.render)), end="")
        return
    lyapopt.configure()

    t0 = time.perf_counter()
    full = not args.quick
    window, horizon = 20.0, (120.0 if full else 60.0)
    params, fam, names = candidates(2 if full else 1, args.seed)
    fam = np.array(fam)
    x0 = starts(full)
    C, S = len(fam), len(x0)
    log(f"{C} candidates ({', '.join(f'{int((fam == f).sum())} {f}' for f in FAMILIES)}), {S} starts", t0)
    est = j_x(params)
    J = est.value
    log(f"J_X {J.min():.4f} .. {J.max():.4f}, largest error estimate {est.error.max():.1e}", t0)
    gam = {"own": own_gamma(params, x0), "fixed": np.full(C, FIXED_GAMMA)}
    log(f"own gamma {gam['own'].min():.4g} .. {gam['own'].max():.4g} (median {np.median(gam['own']):.4g})", t0)
    results = run_all(params, x0, gam, C, window, horizon, t0)
    cells = correlation_cells(results, J, fam, args.resamples, args.seed)
    log("correlations done", t0)
    head = headline(cells)
    verdicts = hypothesis_verdicts(cells)
    print_headline(head, C)
    seconds = round(time.perf_counter() - t0, 1)
    log("done", t0)
    doc = record(
        args, S=S, window=window, horizon=horizon, J=J, est=est, gam=gam, fam=fam, names=names, head=head,
        verdicts=verdicts, cells=cells, results=results, seconds=seconds,
    )
    emit(doc, args.out)


if __name__ == "__main__":
    main()

"""What J_X predicts: rank correlation of J_X with closed-loop behaviour over sampled candidates
(docs/j-study.md, docs/math.md sections 2, 3 and 5).

Candidates: quadratics V = x^T P x of three families, sampled at random and normalised to
trace(P) = 3 (the trace of V_1), so that one gamma is one gain scale for all of them:
``diag`` (c_i log-uniform in [1/4, 4]), ``quadratic`` (eigenvalues log-uniform in [1, 16],
eigenvalue ratio <= 16, uniformly random rotation), ``valpha`` (alpha log-uniform in [1, 10];
alpha = 1 included). V_1 and the V of examples/tuned_quadratic.json (the quadratic V of the previous default tune) are added to the quadratic family.

For each candidate: J_X (X = [-1,1]^3, U = R^2, q = 2, octant Gauss-Legendre, 16 nodes per axis and
octant, error from the 8-node rule), and the modified functional J_U^gamma (see
:func:`j_bounded_scaled`) per setting. Settings (gains x robot profile):
``fixed`` = P1's gains (gamma 0.05, k1 0.5, k2 8, omega 2 pi, sampling); ``tuned`` = the controller
section of examples/tuned_quadratic.json (continuous mode, its gamma rescaled by trace(P_tuned) / 3 for the
trace normalisation), each under ``controllers.profiles.IDEAL`` and ``BURGER``, tolerance 5 mm /
0.05 rad. One batched ``controllers.simulate`` call per setting over candidates x starts (rings
around the goal at a few radii, 8 bearings x 4 headings).

Reported: Spearman rank correlation, over candidates, of each functional with median t_conv,
worst t_conv (non-converged runs have t = inf and rank after every finite time, ties averaged)
and median chattering, per setting; the headline is the mean of the four settings' correlations.
The last printed line is one JSON object.

    python benchmarks/j_vs_closed_loop.py [--quick] [--plot FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from typing import Any

import numpy as np

import lyapopt
from lyapopt.candidates import ParamSpec, callable_family

HERE = os.path.dirname(os.path.abspath(__file__))
# the quadratic tuned V (the study's candidates are quadratic; examples/tuned.json is lateral)
TUNED = os.path.join(HERE, os.pardir, "examples", "tuned_quadratic.json")
NEW = "J_U_gamma"  # the name of the modified functional in the JSON line
FLOW = "T_slow"  # tested after the first runs: the slowest descent time constant of the gradient flow
METRICS = ("median_t_conv", "worst_t_conv", "chattering")


def matrix_V(params, x):
    """V(x) = x^T P x for a symmetric P given as a parameter (one family for every candidate)."""
    return x @ (params["P"] @ x)


MATRIX = callable_family("matrix", matrix_V, (ParamSpec("P", (3, 3)),), description="x^T P x")


# ---------------------------------------------------------------- rank correlation


def ranks(values: np.ndarray) -> np.ndarray:
    """Ranks 1..n, ties averaged; inf ranks after every finite value (all infs tie)."""
    from scipy.stats import rankdata

    v = np.asarray(values, dtype=float)
    if np.any(np.isnan(v)):
        raise ValueError("ranks: NaN values cannot be ranked")
    return rankdata(v, method="average")


def spearman(a: np.ndarray, b: np.ndarray) -> float | None:
    """Spearman's rho of a and b via :func:`ranks` (so t = inf ranks last); None when either is
    constant (no ranking to correlate)."""
    from scipy.stats import spearmanr

    ra, rb = ranks(a), ranks(b)
    if np.ptp(ra) == 0 or np.ptp(rb) == 0:
        return None
    return float(spearmanr(ra, rb).statistic)


# ---------------------------------------------------------------- candidates


def _normalise(p: np.ndarray, trace: float = 3.0) -> np.ndarray:
    p = 0.5 * (p + p.T)
    return p * (trace / np.trace(p))


def tuned_controller():
    """The tuned file's controller (a ControllerSpec) and its matrix P."""
    from controllers.spec import ControllerSpec

    with open(TUNED) as fh:
        doc = json.load(fh)
    return ControllerSpec.from_json(doc["controller"]), np.array(doc["matrix"], dtype=float)


def sample_candidates(n_diag: int, n_quad: int, n_valpha: int, seed: int = 0) -> tuple[np.ndarray, list[str]]:
    """(P (C, 3, 3) with trace 3, family label per candidate)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    mats, labels = [], []
    for _ in range(n_diag):
        mats.append(np.diag(np.exp(rng.uniform(math.log(0.25), math.log(4.0), 3))))
        labels.append("diag")
    extra = [np.eye(3), tuned_controller()[1]]
    for i in range(n_quad):
        if i < len(extra):
            mats.append(extra[i])
        else:
            lam = np.exp(rng.uniform(0.0, math.log(16.0), 3))
            rot = Rotation.random(random_state=rng).as_matrix()
            mats.append((rot * lam) @ rot.T)
        labels.append("quadratic")
    alphas = np.concatenate([[1.0], np.exp(rng.uniform(0.0, math.log(10.0), max(n_valpha - 1, 0)))])[:n_valpha]
    for a in alphas:
        mats.append(np.diag([a, 1.0 / a, a]))
        labels.append("valpha")
    return np.stack([_normalise(m) for m in mats]), labels


# ---------------------------------------------------------------- functionals


NODES = 32  # per axis: 16 per axis and octant (docs/math.md section 3); error estimate against 8


def rule(n: int = NODES):
    from lyapopt.quadrature import GaussLegendre

    return GaussLegendre(n)


def j_x(P: np.ndarray, n: int = NODES):
    """J_X per candidate (Estimate), U = R^2, q = 2, X = [-1, 1]^3."""
    from lyapopt.problem import Problem

    return Problem(rule=rule(n)).score(MATRIX, {"P": P}, progress=False)


def input_set(profile):
    """The set the profile lets the published command into: the wheel diamond
    |u_1| + (d/2)|u_2| <= W (inside the box for the burger), or the box when there is no wheel
    limit or the box is the smaller set in both axes."""
    from lyapopt.inputs import BoxInputs, DiffDrive

    if profile.wheel_limit is None:
        return BoxInputs((profile.max_linear, profile.max_angular))
    inside = profile.wheel_limit <= profile.max_linear and 2 * profile.wheel_limit / profile.separation <= profile.max_angular
    if not inside:
        raise NotImplementedError("box and diamond both active: the intersection is not an InputSet yet")
    return DiffDrive(profile.wheel_limit, profile.separation)


def j_bounded_scaled(P: np.ndarray, gamma: float, inputs, n: int = NODES):
    """The modified functional J_U^gamma: J_X with the robot's input set U (bounded) and the
    gradient at the scale the closed loop actually follows, gamma grad V:

        J_U^gamma[V] = (1 / mu(X)) Int_X  inf_{u in U} ||u_1 f_1 + u_2 f_2 + gamma grad V||^2
                                          / ||gamma grad V||^2 dx

    For U = R^2 it is J_X for every gamma (the infimum scales with gamma); for bounded U it also
    counts the part of the flow the robot cannot follow because it is too fast (saturation).
    """
    from lyapopt.problem import Problem

    return Problem(rule=rule(n), inputs=inputs).score(MATRIX, {"P": gamma * P}, progress=False)


def slowest_descent(P: np.ndarray, n: int = NODES) -> np.ndarray:
    """T_slow[V] = max over X of V(x) / ||grad V(x)||^2, per candidate (s per unit gamma; the
    maximum is taken over the quadrature nodes).

    Along the gradient flow x' = -gamma grad V (the motion the oscillating controller
    approximates, docs/math.md section 2) dV/dt = -gamma ||grad V||^2, so V / (gamma ||grad V||^2)
    is the local time constant of the descent of V, and T_slow / gamma the slowest one on X.
    It ignores admissibility altogether: J_X measures the direction of the flow, T_slow its speed.
    For V = x^T P x the ratio is x^T P x / (4 x^T P^2 x), whose maximum is 1 / (4 lambda_min(P)),
    attained on the eigenvector of lambda_min (the nodes come close to it, not onto it).
    """
    from lyapopt.domain import PUBLISHED_DOMAIN

    nodes = rule(n).primary(PUBLISHED_DOMAIN)
    grids = np.meshgrid(*nodes.nodes, indexing="ij")
    x = np.stack([g.ravel() for g in grids], axis=-1)  # (N, 3)
    px = np.einsum("cij,nj->cni", P, x)
    v = np.einsum("ni,cni->cn", x, px)
    g2 = 4.0 * np.einsum("cni,cni->cn", px, px)
    return np.max(v / g2, axis=1)


# ---------------------------------------------------------------- closed loop


def starts_for(radii: tuple[float, ...]) -> np.ndarray:
    from controllers.starts import ring

    return np.concatenate([ring(radius=r) for r in radii])


def settings_for(quick: bool) -> list[dict[str, Any]]:
    from controllers.laws import GradientGains
    from controllers.presets import get_preset
    from controllers.profiles import BURGER, IDEAL

    p1 = get_preset("P1")
    ctrl, p_tuned = tuned_controller()
    g = ctrl.gains
    gamma_tuned = g.gamma * np.trace(p_tuned) / 3.0
    out = []
    for profile in (IDEAL, BURGER):
        out.append(
            dict(
                name=f"fixed/{profile.name}", profile=profile, mode="sampling", dt_ctrl=1e-3, block=10,
                horizon=120.0, gains=GradientGains(p1.gamma, p1.k1, p1.k2, p1.omega),
            )
        )
        out.append(
            dict(
                name=f"tuned/{profile.name}", profile=profile, mode=ctrl.mode.value, dt_ctrl=ctrl.period,
                block=5, horizon=30.0,
                gains=GradientGains(gamma_tuned, g.k1, g.k2, g.omega, softening=g.softening),
                # the tuned law as it runs: its saturation and its heading rule
                saturation=ctrl.saturation.value, heading_margin=ctrl.heading_margin,
                estimator_gain=ctrl.estimator_gain,
                # the estimate predicts with the V file's profile, as the node does, on either plant
                controller_profile=ctrl.profile,
            )
        )
    return out


def closed_loop(P: np.ndarray, starts: np.ndarray, s: dict[str, Any], horizon_scale: float = 1.0) -> dict[str, np.ndarray]:
    """Per candidate: median and worst t_conv (inf when any start fails), median chattering."""
    from controllers.simulator import Settings, simulate

    c, n = len(P), len(starts)
    settings = Settings(
        controller="gradient", mode=s["mode"], dt_ctrl=s["dt_ctrl"], horizon=s["horizon"] * horizon_scale, robot=s["profile"],
        tol_position=0.005, tol_heading=0.05, block=s["block"], saturation=s.get("saturation", "clip"),
        heading_margin=s.get("heading_margin", math.inf), estimator_gain=s.get("estimator_gain"),
        controller_profile=s.get("controller_profile"),
    )
    m, _ = simulate(settings, np.tile(starts, (c, 1)), V=MATRIX.V, v_params={"P": np.repeat(P, n, axis=0)}, gains=s["gains"])
    t = np.asarray(m.t_conv).reshape(c, n)
    chat = np.asarray(m.chattering).reshape(c, n)
    return {
        "median_t_conv": np.median(t, axis=1),
        "worst_t_conv": np.max(t, axis=1),
        "chattering": np.median(chat, axis=1),
        "converged": np.isfinite(t).sum(axis=1),
    }


def correlations(functional: np.ndarray, cl: dict[str, np.ndarray]) -> dict[str, float | None]:
    return {k: spearman(functional, cl[k]) for k in METRICS}


def mean_r(rows: list[dict[str, float | None]]) -> dict[str, float | None]:
    out = {}
    for k in METRICS:
        vals = [r[k] for r in rows if r[k] is not None]
        out[k] = float(np.mean(vals)) if vals else None
    return out


def plot(path: str, J: np.ndarray, labels: list[str], results: dict[str, dict], names: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 8), sharex=True)
    colors = {"diag": "tab:blue", "quadratic": "tab:orange", "valpha": "tab:green"}
    lab = np.array(labels)
    for ax, name in zip(axes.T.ravel(), names):
        t = results[name]["median_t_conv"]
        top = np.nanmax(np.where(np.isfinite(t), t, np.nan)) if np.any(np.isfinite(t)) else 1.0
        for fam, col in colors.items():
            sel = lab == fam
            fin = sel & np.isfinite(t)
            ax.scatter(J[fin], t[fin], s=14, c=col, label=fam)
            ax.scatter(J[sel & ~np.isfinite(t)], np.full((sel & ~np.isfinite(t)).sum(), top * 1.08), marker="^", c=col, s=14)
        ax.set_title(f"{name}  (triangles: median not converged)")
        ax.set_ylabel("median t_conv, s")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("J_X")
    axes[0, 0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def log(msg: str, t0: float) -> None:
    print(f"[{time.perf_counter() - t0:7.1f} s] {msg}", file=sys.stderr, flush=True)


def fmt(r: float | None) -> str:
    return "   n/a" if r is None else f"{r:+.3f}"


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="52 candidates x 64 starts (2 radii)")
    ap.add_argument("--plot", default="j_vs_closed_loop.png", help="PNG of J_X vs median t_conv ('' for none)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--save", default="", help="also write every per-candidate number to this .npz")
    ap.add_argument("--horizon-scale", type=float, default=None, help="times the horizons 120 s (fixed) and 30 s (tuned); default 1, full run 2.5")
    return ap.parse_args()


def run_settings(
    P: np.ndarray, starts: np.ndarray, J: np.ndarray, T: np.ndarray, settings, horizon_scale: float, t0: float
):
    """The closed loop of every candidate in each setting, the modified functional for its input
    set, and the correlations: (results, the modified functional's values, the table), by setting."""
    results, new_values, table = {}, {}, {}
    for s in settings:
        results[s["name"]] = closed_loop(P, starts, s, horizon_scale)
        cl = results[s["name"]]
        log(
            f"closed loop {s['name']}: {int(cl['converged'].sum())} / {len(P) * len(starts)} runs converged, "
            f"median t_conv {np.median(cl['median_t_conv']):.2f} s",
            t0,
        )
        new = j_bounded_scaled(P, float(s["gains"].gamma), input_set(s["profile"]))
        new_values[s["name"]] = new.value
        log(f"{NEW} {s['name']}: {new.value.min():.4f} .. {new.value.max():.4f} (err {new.error.max():.1e})", t0)
        table[s["name"]] = {"J": correlations(J, cl), NEW: correlations(new.value, cl), FLOW: correlations(T, cl)}
    return results, new_values, table


def print_table(P: np.ndarray, starts: np.ndarray, results: dict, table: dict, names: list[str]) -> dict:
    """The correlation table, per setting and their mean; the mean by functional."""
    print(f"Spearman rank correlation over {len(P)} candidates ({len(starts)} starts each; t = inf ranked last)")
    print(f"{'setting':<16}{'functional':<12}{'median t':>10}{'worst t':>10}{'chatter':>10}{'converged':>12}")
    for name in names:
        conv = results[name]["converged"]
        for fn in ("J", NEW, FLOW):
            r = table[name][fn]
            print(f"{name:<16}{fn:<12}" + "".join(f"{fmt(r[k]):>10}" for k in METRICS) + f"{int(conv.sum()):>7}/{conv.size * len(starts)}")
    headline = {fn: mean_r([table[n][fn] for n in names]) for fn in ("J", NEW, FLOW)}
    print(f"{'mean':<16}{'J':<12}" + "".join(f"{fmt(headline['J'][k]):>10}" for k in METRICS))
    for fn in (NEW, FLOW):
        print(f"{'mean':<16}{fn:<12}" + "".join(f"{fmt(headline[fn][k]):>10}" for k in METRICS))
    return headline


def main() -> None:
    args = parse_args()
    lyapopt.configure()  # float64 and one CPU device per core, before the first computation
    t0 = time.perf_counter()
    if args.horizon_scale is None:
        args.horizon_scale = 1.0 if args.quick else 2.5
    counts = (20, 20, 12) if args.quick else (60, 60, 30)
    radii = (0.35, 0.707) if args.quick else (0.2, 0.45, 0.707, 1.0)
    P, labels = sample_candidates(*counts, seed=args.seed)
    starts = starts_for(radii)
    log(f"{len(P)} candidates ({', '.join(f'{c} {f}' for c, f in zip(counts, ('diag', 'quadratic', 'valpha')))}), {len(starts)} starts", t0)
    est = j_x(P)
    J = est.value
    log(f"J_X: {J.min():.4f} .. {J.max():.4f}, max error estimate {est.error.max():.1e}", t0)
    T = slowest_descent(P)
    log(f"{FLOW}: {T.min():.4f} .. {T.max():.4f}", t0)
    settings = settings_for(args.quick)
    results, new_values, table = run_settings(P, starts, J, T, settings, args.horizon_scale, t0)
    names = [s["name"] for s in settings]
    headline = print_table(P, starts, results, table, names)
    if args.plot:
        plot(args.plot, J, labels, results, names)
        log(f"plot written to {args.plot}", t0)
    if args.save:
        flat = {f"{n}:{k}": v for n, r in results.items() for k, v in r.items()}
        flat.update({f"{n}:{NEW}": v for n, v in new_values.items()})
        np.savez(args.save, P=P, labels=np.array(labels), J=J, T_slow=T, starts=starts, **flat)
        log(f"numbers written to {args.save}", t0)
    log("done", t0)
    print(
        json.dumps(
            {
                "spearman": {fn: headline[fn] for fn in ("J", NEW)},
                "also_tested": {FLOW: headline[FLOW]},
                "candidates": len(P),
                "starts": len(starts),
                "per_setting": table,
                "seconds": round(time.perf_counter() - t0, 1),
            }
        )
    )


if __name__ == "__main__":
    main()

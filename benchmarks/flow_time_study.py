"""What should optimize-V minimise? J_X against the flow time T[V] (lyapopt.flowtime) as predictors
of closed-loop tracking and speed, on the J study's candidates (docs/flow-time.md).

For every candidate of ``benchmarks/j_study.py --quick`` (115, seed 0): J_X, and the flow time
T[V] at each setting's gains and limits (median over the setting's starts). Settings:

- ``tuned``: the controller of examples/tuned.json (tune's gains, continuous mode, time scaling,
  2 ms, its own burger profile to saturate and predict with) on the default ``burger`` plant, from
  the 32 ring starts (``ring32``), horizon 60 s;
- ``own/ideal`` and ``fixed/ideal``, both modes: the J study's own and fixed gains on the ideal box
  from its 8 starts (``j_study.run_setting``), horizon 60 s.

Closed-loop metrics per candidate (median over starts): ``median_t_conv`` (censored runs ranked
by the distance left), ``d50`` and ``d90`` (distance from the flow at matched progress),
``path_ratio``, and ``excursion`` (the largest distance of the position from the flow's path over
the first 5 s). Spearman's rho of each predictor with each metric over the candidates, with a 95 %
percentile bootstrap interval (2000 resamples, seed 0). The deterministic profiles (no pose noise)
make one run per start exact.

Progress on stderr; the last stdout line is one JSON object (also written to --out).

    python benchmarks/flow_time_study.py [--out benchmarks/records/flow_time_study.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

import numpy as np

import lyapopt

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import j_study  # noqa: E402  (the candidates, the J study's settings and runner)

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # studies/ sits beside benchmarks/

WINDOW = 20.0  # s, logged for the tracking metrics
HORIZON = 60.0  # s, t_conv
T_INIT = 5.0  # s, the excursion's initial stage
METRICS = ("median_t_conv", "d50", "d90", "path_ratio", "excursion")
PREDICTORS = ("J", "T_flow", "swing", "K")  # K = T_flow (1 + J_WEIGHT J_X)
J_WEIGHT = 4.0  # chosen on seed 0 (docs/flow-time.md, "The combined functional"), confirmed on seed 1
TUNED = os.path.join(os.path.dirname(HERE), "examples", "tuned.json")


def flow_times(params, setting, gamma) -> tuple[np.ndarray, np.ndarray]:
    """Per candidate the medians over the starts of T[V] (s) and of the heading swing along the
    flow (rad) (lyapopt.flowtime) under ``setting`` (a FlowSetting), with gamma per candidate."""
    import jax
    import jax.numpy as jnp

    @jax.jit
    def one(prm, g):
        return dataclasses.replace(setting, gains=setting.gains._replace(gamma=g)).times(j_study.universal_V, prm)

    C = len(params["c"])
    args = ({k: jnp.asarray(v) for k, v in params.items()}, jnp.asarray(gamma, float) * jnp.ones(C))
    time_, swing = (np.asarray(a) for a in jax.lax.map(lambda a: one(a[0], a[1]), args))
    if not (np.isfinite(time_).all() and np.isfinite(swing).all()):
        raise FloatingPointError("flow time not finite for some candidate")
    return np.median(time_, axis=1), np.median(swing, axis=1)


def tuned_runs(params, x0, controller, chunk: int, t0: float) -> dict[str, np.ndarray]:
    """The tuned controller on the burger plant for every candidate and start: per candidate the
    metrics of the module docstring (``controller``: a ControllerSpec)."""
    from controllers.profiles import BURGER
    from controllers.settings import controller_settings
    from controllers.simulator import simulate
    from studies import tracking

    C, S = len(params["c"]), len(x0)
    g = controller.gains
    sample = 0.01
    window_k = int(round(WINDOW / sample))
    init = int(round(T_INIT / sample))
    log_settings = controller_settings(controller, BURGER, WINDOW, log=True)
    conv_settings = controller_settings(controller, BURGER, HORIZON)
    out = {m: np.empty(C) for m in METRICS}
    out["converged"] = np.empty(C, int)
    for lo in range(0, C, chunk):
        hi = min(C, lo + chunk)
        n = hi - lo
        prm = {k: np.repeat(v[lo:hi], S, axis=0) for k, v in params.items()}
        xr = np.tile(x0, (n, 1))
        gains = type(g)(*(np.full(n * S, float(v)) for v in g))
        _, traj = simulate(log_settings, xr, V=j_study.universal_V, v_params=prm, gains=gains)
        x = np.asarray(traj.x)
        assert x.shape[1] == window_k, x.shape
        flow = tracking.gradient_flow_path(j_study.universal_V, prm, xr, gains.gamma, sample, window_k)
        v_x, v_flow = tracking.values_along(j_study.universal_V, prm, x), tracking.values_along(j_study.universal_V, prm, flow)
        runs = {
            "d50": tracking.progress_distance(x, flow, v_x, v_flow, v_x[:, 0], 0.5),
            "d90": tracking.progress_distance(x, flow, v_x, v_flow, v_x[:, 0], 0.9),
            "path_ratio": tracking.path_ratio(x),
            "excursion": tracking.excursion(x[:, :init], flow),
        }
        m, _ = simulate(conv_settings, xr, V=j_study.universal_V, v_params=prm, gains=gains)
        score = tracking.censored_score(
            np.asarray(m.t_conv), np.hypot(np.asarray(m.final_error), np.asarray(m.final_heading)), HORIZON
        ).reshape(n, S)
        out["median_t_conv"][lo:hi] = tracking.lower_median(score, axis=1)
        out["converged"][lo:hi] = np.isfinite(np.asarray(m.t_conv)).reshape(n, S).sum(axis=1)
        for k, v in runs.items():
            out[k][lo:hi] = np.median(v.reshape(n, S), axis=1)
        j_study.log(f"tuned: candidates {hi}/{C}", t0)
    return out


def study_runs(params, x0, gamma, mode, t0) -> dict[str, np.ndarray]:
    """The J study's setting (gains gamma per candidate, ideal box, ``mode``): per candidate."""
    from studies import tracking

    C, S = len(params["c"]), len(x0)
    sample = j_study.SAMPLE
    window_k = int(round(WINDOW / sample))
    params_r = {k: np.repeat(v, S, axis=0) for k, v in params.items()}
    x0_r = np.tile(x0, (C, 1))
    gamma_r = np.repeat(gamma, S)
    flow = tracking.gradient_flow_path(j_study.universal_V, params_r, x0_r, gamma_r, sample, j_study.FLOW_SPAN * window_k)
    v_flow = tracking.values_along(j_study.universal_V, params_r, flow)
    runs = j_study.run_setting(params_r, x0_r, gamma_r, mode, "ideal", WINDOW, HORIZON, flow, v_flow)
    pc = j_study.per_candidate(runs, C, S, HORIZON)
    return {m: pc[m] for m in METRICS} | {"converged": pc["converged"]}


def correlations(predictors: dict[str, np.ndarray], metrics: dict[str, np.ndarray], resamples: int, seed: int) -> dict:
    predictors = predictors | {"K": predictors["T_flow"] * (1.0 + J_WEIGHT * predictors["J"])}
    return {
        p: {m: j_study.correlate(predictors[p], metrics[m], resamples, seed) for m in METRICS} for p in predictors
    }


def render(doc: dict) -> str:
    """The tables of docs/flow-time.md from the JSON object (``--render``): per setting, rho of each
    predictor with each metric and its 95 % interval."""
    lines = []
    for key, cell in doc["cells"].items():
        starts = doc["starts"][key.split("/")[0]]
        lines += [
            f"**{key}** (seed {doc['seed']}; converged runs within the horizon: {doc['converged'][key]} of "
            f"{doc['candidates'] * starts})",
            "",
            "| predictor | " + " | ".join(METRICS) + " |",
            "|---" * (len(METRICS) + 1) + "|",
        ]
        for p, ms in cell.items():
            lines.append(f"| {p} | " + " | ".join(j_study._fmt(ms[m]) for m in METRICS) + " |")
        lines.append("")
    return "\n".join(lines)


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples")
    ap.add_argument("--seed", type=int, default=0, help="of the random candidates (0: the J study's; 1: the confirmation set)")
    ap.add_argument("--chunk", type=int, default=23, help="candidates per simulated batch (tuned setting)")
    ap.add_argument("--out", default="", help="also write the JSON object to this file")
    ap.add_argument("--render", default="", help="print the markdown tables of an earlier run's JSON file and exit")
    return ap.parse_args()


def tuned_cell(params, J: np.ndarray, ring: np.ndarray, chunk: int, resamples: int, t0: float):
    """Tune's gains on ``burger`` from ``ring``: (the correlations, the metrics, the predictors
    T_flow and swing)."""
    from controllers.spec import ControllerSpec

    with open(TUNED) as fh:
        controller = ControllerSpec.from_json(json.load(fh)["controller"])
    tuned = controller.flow_setting(ring)  # its gains, softening included
    T, sw = flow_times(params, tuned, tuned.gains.gamma)
    j_study.log(f"tuned: T_flow {T.min():.3f} .. {T.max():.3f} s, swing {sw.min():.2f} .. {sw.max():.2f} rad", t0)
    metrics = tuned_runs(params, ring, controller, chunk, t0)
    cell = correlations({"J": J, "T_flow": T, "swing": sw}, metrics, resamples, 0)
    return cell, metrics, (T, sw)


def study_cells(
    params, J: np.ndarray, C: int, resamples: int, t0: float,
    cells: dict, converged: dict, predictors_out: dict, medians: dict,
) -> np.ndarray:
    """The J study's own and fixed gains on the ideal box, both modes, into ``cells``,
    ``converged``, ``predictors_out`` and ``medians``; its starts."""
    from controllers.profiles import IDEAL, profile_limits
    from lyapopt.flowtime import flow_setting
    from lyapopt.oscillation import GradientGains

    x0 = j_study.starts(False)
    # the J study's gains (gamma per candidate, no softening) on the ideal box, its tolerances
    gains = GradientGains(1.0, j_study.K1, j_study.K2, j_study.OMEGA)
    study = flow_setting(gains, j_study.TOL, x0, profile_limits(IDEAL))
    gam = {"own": j_study.own_gamma(params, x0), "fixed": np.full(C, j_study.FIXED_GAMMA)}
    for g in ("own", "fixed"):
        T, sw = flow_times(params, study, gam[g])
        predictors_out[g] = (T, sw)
        for mode in j_study.MODES:
            key = f"{g}/ideal/{mode}"
            metrics = study_runs(params, x0, gam[g], mode, t0)
            cells[key] = correlations({"J": J, "T_flow": T, "swing": sw}, metrics, resamples, 0)
            converged[key] = int(metrics["converged"].sum())
            medians[key] = metrics
            j_study.log(f"{key}: rho(T_flow, t_conv) {cells[key]['T_flow']['median_t_conv']['r']:+.3f}", t0)
    return x0


def main() -> None:
    args = parse_args()
    from _output import emit, read  # benchmarks/, the script's folder, is on sys.path
    if args.render:
        print(render(read(args.render)), end="")
        return
    lyapopt.configure()
    from controllers.starts import ring32

    t0 = time.perf_counter()
    params, fam, names = j_study.candidates(1, args.seed)
    C = len(fam)
    J = j_study.j_x(params).value
    j_study.log(f"{C} candidates, J_X {J.min():.4f} .. {J.max():.4f}", t0)

    ring = ring32()
    cells, converged, predictors_out, medians = {}, {}, {}, {}
    key = "tuned/burger/continuous"
    cells[key], metrics, predictors_out["tuned"] = tuned_cell(params, J, ring, args.chunk, args.resamples, t0)
    converged[key] = int(metrics["converged"].sum())
    medians[key] = metrics
    x0 = study_cells(params, J, C, args.resamples, t0, cells, converged, predictors_out, medians)

    doc = {
        "candidates": C,
        "seed": args.seed,
        "j_weight": J_WEIGHT,
        "starts": {"tuned": len(ring), "own": len(x0), "fixed": len(x0)},
        "resamples": args.resamples,
        "cells": cells,
        "converged": converged,
        "per_candidate": {
            "name": list(names),
            "family": list(fam),
            "J": [round(float(v), 5) for v in J],
            **{f"T_flow_{k}": [round(float(v), 4) for v in t[0]] for k, t in predictors_out.items()},
            **{f"swing_{k}": [round(float(v), 4) for v in t[1]] for k, t in predictors_out.items()},
            **{f"{m}/{key}": [round(float(v), 4) for v in ms[m]] for key, ms in medians.items() for m in METRICS},
        },
        "seconds": round(time.perf_counter() - t0, 1),
    }
    emit(doc, args.out)


if __name__ == "__main__":
    main()

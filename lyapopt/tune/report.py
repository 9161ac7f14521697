"""What ``lyapopt tune`` hands back: the tuned configuration beside the published P1 to P4 on the
same start set (full horizon, ideal model and the realism robot), the V file with its
``controller`` section, and the search history (CSV and plot)."""

from __future__ import annotations

import csv
import dataclasses
import math
from typing import Any

import numpy as np

from controllers import PRESETS, Realism
from controllers.presets import Preset

from .. import vfile
from ..candidates import QUADRATIC, VALPHA
from ..optimize import measured_constraint
from ..problem import Problem
from .objective import ROBOT, Objective, evaluate
from .search import TuneResult
from .space import Configs

MODELS: dict[str, Realism] = {"ideal": Realism(), "robot": ROBOT}
REPORT_HORIZON = 60.0  # s

# The targets on the start set (s): every start converges; median and worst bounds.
TARGETS = {"ideal": {"median": 8.0, "worst": 12.0}, "robot": {"median": 12.0, "worst": math.inf}}


def preset_configs(preset: Preset) -> Configs:
    """A published parameter set (V_alpha, gamma, k1, k2, omega) as a batch of one."""
    return Configs(
        {"alpha": np.array([preset.alpha])},
        *(
            np.array([v])
            for v in (preset.gamma, preset.k1, preset.k2, preset.omega, 2 * math.pi / preset.omega)
        ),
    )


def _summary(
    name: str, model: str, mode: str, objective: Objective, configs: Configs, family, horizon: float
) -> dict[str, Any]:
    ev = evaluate(objective, configs, mode, horizon=horizon, family=family)
    t = ev.t_conv[0]
    return {
        "config": name,
        "model": model,
        "mode": mode,
        "tol_position": objective.tol_position,
        "converged": int(np.isfinite(t).sum()),
        "starts": int(t.size),
        "median_t_conv": float(np.median(t)),
        "worst_t_conv": float(np.max(t)),
        "chattering": float(np.median(ev.chattering[0])),
        "max_u1": float(ev.max_u1[0].max()),
        "max_u2": float(ev.max_u2[0].max()),
    }


def report_rows(
    objective: Objective,
    configs: Configs,
    mode: str,
    presets=tuple(PRESETS.values()),
    horizon: float = REPORT_HORIZON,
) -> list[dict]:
    """Tuned configuration and the presets (each with its published tolerance, sampling mode, at
    the tuning controller period) over ``horizon`` s, under each of MODELS; one run per start."""
    rows = []
    for model, realism in MODELS.items():
        obj = dataclasses.replace(objective, realism=(realism,))
        rows.append(_summary("tuned", model, mode, obj, configs, QUADRATIC, horizon))
        for p in presets:
            obj_p = dataclasses.replace(obj, tol_position=p.tol_position, tol_heading=p.tol_heading)
            rows.append(_summary(p.name, model, "sampling", obj_p, preset_configs(p), VALPHA, horizon))
    return rows


def targets_met(rows: list[dict], limits) -> dict[str, bool]:
    """Per model: the tuned row converges from every start within the median and worst bounds
    of TARGETS and its applied inputs stay within the limits."""
    out = {}
    for row in rows:
        if row["config"] != "tuned":
            continue
        goal = TARGETS[row["model"]]
        out[row["model"]] = bool(
            row["converged"] == row["starts"]
            and row["median_t_conv"] <= goal["median"]
            and row["worst_t_conv"] <= goal["worst"]
            and row["max_u1"] <= limits.max_linear * (1 + 1e-12)
            and row["max_u2"] <= limits.max_angular * (1 + 1e-12)
        )
    return out


def json_rows(rows: list[dict]) -> list[dict]:
    """Rows for JSON: times that never happened (inf) become null."""
    return [{k: (None if isinstance(v, float) and math.isinf(v) else v) for k, v in r.items()} for r in rows]


def document(
    result: TuneResult,
    objective: Objective,
    kappa_max: float,
    command: list[str],
    search: dict,
    problem: Problem = Problem(),
) -> dict[str, Any]:
    """The V file of the tuned configuration: the quadratic V (largest eigenvalue 1), J_X with its
    error on ``problem``, the eigenvalue constraint, and the ``controller`` section."""
    params = {k: np.asarray(v[0], float) for k, v in result.configs.v_params.items()}
    est = problem.score(QUADRATIC, {k: v[None] for k, v in params.items()}, progress=False)
    constraint = measured_constraint(QUADRATIC, params, problem.domain, kappa_max)
    provenance = vfile.provenance(command, search.get("seed"))
    doc = vfile.build_document(
        QUADRATIC, params, problem, float(est.value[0]), float(est.error[0]), constraint, provenance, search
    )
    c = result.configs
    doc["controller"] = vfile.controller_section(
        gamma=float(c.gamma[0]),
        k1=float(c.k1[0]),
        k2=float(c.k2[0]),
        omega=float(c.omega[0]),
        mode=result.mode,
        period=objective.dt_ctrl,
        max_linear=objective.limits.max_linear,
        max_angular=objective.limits.max_angular,
        tol_position=objective.tol_position,
        tol_heading=objective.tol_heading,
    )
    return doc


def best_at(history: list[dict], seconds: float) -> float:
    """The best objective value reached within ``seconds`` of the start (inf before the first)."""
    values = [r["best"] for r in history if r["seconds"] <= seconds]
    return min(values) if values else math.inf


def write_history_csv(path: str, history: list[dict]) -> None:
    """One row per generation (search.py's history rows)."""
    if not history:
        return
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(history[0]))
        writer.writeheader()
        writer.writerows(history)


def plot_history(path: str, history: list[dict], title: str) -> None:
    """Best objective so far and each generation's best against wall-clock time, per mode; the
    best configuration's median and worst time to the tolerance."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    secs = np.array([r["seconds"] for r in history])
    fig, (ax, ax_t) = plt.subplots(1, 2, figsize=(11, 4.2))
    for i, mode in enumerate(("sampling", "continuous")):
        m = np.array([r["mode"] == mode for r in history])
        if m.any():
            ax.scatter(
                secs[m],
                [r["gen_best"] for r, k in zip(history, m) if k],
                s=6,
                color=f"C{i}",
                alpha=0.5,
                label=f"{mode}: generation best",
            )
    ax.plot(secs, [r["best"] for r in history], color="k", lw=1.8, label="best so far")
    ax.set_yscale("log")
    ax.set_xlabel("wall clock (s)")
    ax.set_ylabel("objective (s)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    for key, label in (("best_median_t", "median t_conv"), ("best_worst_t", "worst t_conv")):
        values = [r[key] if math.isfinite(r[key]) else np.nan for r in history]  # gaps: not converged
        ax_t.plot(secs, values, label=f"best so far: {label}")
    ax_t.set_xlabel("wall clock (s)")
    ax_t.set_ylabel("time to the tolerance within the objective horizon (s)")
    ax_t.set_yscale("log")
    ax_t.grid(True, which="both", alpha=0.3)
    ax_t.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

"""History of a search: CSV rows and a convergence plot (matplotlib)."""

from __future__ import annotations

import csv
from typing import Any

import numpy as np


def _objective(history: list[dict[str, Any]]) -> str:
    """The history's objective column: J_train, or T_flow for a flow-time search."""
    fixed = ("step", "start", "loss", "kappa")
    return next((k for k in history[0] if k not in fixed), "J_train") if history else "J_train"


def write_history_csv(path: str, history: list[dict[str, Any]]) -> None:
    """One row per (step, start): step, start, loss, the objective (J_train or T_flow), kappa."""
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["step", "start", "loss", _objective(history), "kappa"])
        writer.writeheader()
        writer.writerows(history)


def plot_history(
    path: str, history: list[dict[str, Any]], kappa_max: float | None, title: str, best: int
) -> None:
    """The objective (J_train or T_flow) and kappa per start against the step; the kept start
    drawn bold."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([r["step"] for r in history])
    starts = np.array([r["start"] for r in history])
    objective = _objective(history)
    j = np.array([r[objective] for r in history])
    kappa = np.array([r["kappa"] for r in history])
    fig, (ax_j, ax_k) = plt.subplots(1, 2, figsize=(11, 4.2))
    for s in np.unique(starts):
        m = starts == s
        style = (
            dict(lw=2.2, color="C3", zorder=3, label=f"start {s} (kept)")
            if s == best
            else dict(lw=0.8, color="0.6")
        )
        ax_j.plot(steps[m], j[m], **style)
        ax_k.plot(steps[m], kappa[m], **style)
    ax_j.set_yscale("log")
    ax_j.set_xlabel("step")
    ax_j.set_ylabel("J_X on the training rule" if objective == "J_train" else f"{objective} (mean flow time T, s)")
    ax_j.set_title(title)
    ax_j.legend(loc="upper right")
    ax_j.grid(True, which="both", alpha=0.3)
    if kappa_max is not None:
        ax_k.axhline(kappa_max, color="k", ls="--", lw=1, label=f"kappa_max = {kappa_max:g}")
        ax_k.legend(loc="lower right")
    ax_k.set_xlabel("step")
    ax_k.set_ylabel("kappa = max / min of V(x)/|x|^2")
    ax_k.set_yscale("log")
    ax_k.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

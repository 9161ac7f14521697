"""Figures of closed-loop runs, as in the published experiment: path, states, inputs."""

from __future__ import annotations

import numpy as np


def save_figure(fig, axes, path: str, dpi: int = 100) -> None:
    """Grid on every panel, tight layout, write the PNG, free the figure."""
    import matplotlib.pyplot as plt

    for ax in np.ravel(axes):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def finish_path_axes(ax, start, title: str) -> None:
    """The x1-x2 panel's start and goal markers, equal aspect, labels, title and legend."""
    ax.plot(start[0], start[1], "go", label="start")
    ax.plot(0, 0, "r*", ms=12, label="goal")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x1 (m)")
    ax.set_ylabel("x2 (m)")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)


def plot_runs(path: str, runs: list[dict], robot) -> None:
    """One column per run: x1-x2 path, states over time, u_1 and u_2 over time with the bounds.

    Each run is {"label", "t", "x" (T, 3), "u" (T, 2), "t_conv"}; the bounds drawn are the robot
    profile's box.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = len(runs)
    fig, axes = plt.subplots(4, cols, figsize=(5.2 * cols, 12), squeeze=False)
    for c, run in enumerate(runs):
        t, x, u = np.asarray(run["t"]), np.asarray(run["x"]), np.asarray(run["u"])
        title = (
            f"{run['label']}: t_conv = {run['t_conv']:.2f} s"
            if np.isfinite(run["t_conv"])
            else f"{run['label']}: no convergence"
        )
        ax = axes[0, c]
        ax.plot(x[:, 0], x[:, 1], lw=0.8)
        finish_path_axes(ax, x[0], title)
        ax = axes[1, c]
        for i, name in enumerate(("x1 (m)", "x2 (m)", "x3 (rad)")):
            ax.plot(t, x[:, i], lw=0.9, label=name)
        if np.isfinite(run["t_conv"]):
            ax.axvline(run["t_conv"], color="k", ls=":", lw=1)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("state")
        ax.legend(loc="best", fontsize=8)
        for r, (i, bound, name) in enumerate(
            ((0, robot.max_linear, "u1 (m/s)"), (1, robot.max_angular, "u2 (rad/s)"))
        ):
            ax = axes[2 + r, c]
            ax.plot(t, u[:, i], lw=0.5)
            for sgn in (1, -1):
                ax.axhline(sgn * bound, color="r", ls="--", lw=1)
            ax.set_xlabel("t (s)")
            ax.set_ylabel(name)
    save_figure(fig, axes, path)

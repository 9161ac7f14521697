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


REST_SHOWN = 1.0  # s of rest a figure shows after the robot's last motion


def shown_until(t: np.ndarray, u: np.ndarray, t_conv: float) -> float:
    """Where a run's figure ends: REST_SHOWN after its last motion (the last sample with u != 0)
    or after t_conv, whichever is later, and at the last sample at most."""
    moving = np.flatnonzero(np.any(np.asarray(u) != 0, axis=1))
    last = float(t[moving[-1]]) if len(moving) else 0.0
    if np.isfinite(t_conv):
        last = max(last, float(t_conv))
    return min(float(t[-1]), last + REST_SHOWN)


def command_limits(profile, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bounds (T,) the controller keeps |u_1| and |u_2| within at each sample of u (T, 2), as
    ``controllers.robot.published`` clips: the box (with the board's body constraint) and each
    wheel within the profile's wheel speed limit, |u_1| + (d / 2) |u_2| <= limit, so that the
    bound on one input is what the other leaves of the wheel's speed."""
    from .robot import command_box

    box_v, box_w = command_box(profile)
    u = np.abs(np.asarray(u, float))
    lim, half = profile.wheel_speed_limit, 0.5 * profile.separation
    if lim is None:
        return np.full(len(u), box_v), np.full(len(u), box_w)
    return np.minimum(box_v, np.maximum(lim - half * u[:, 1], 0.0)), np.minimum(box_w, np.maximum(lim - u[:, 0], 0.0) / half)


def plot_runs(path: str, runs: list[dict], profile) -> None:
    """One column per run: x1-x2 path, states over time, u_1 and u_2 over time with the limits the
    controller keeps to (``profile``: the one it saturates with; :func:`command_limits`: the box
    dashed, what the wheel speed limit leaves of each input given the other dotted). Each run is
    {"label", "t", "x" (T, 3), "u" (T, 2), "t_conv"}; the time axis ends shortly after the robot
    rests (:func:`shown_until`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = len(runs)
    fig, axes = plt.subplots(4, cols, figsize=(5.2 * cols, 12), squeeze=False)
    for c, run in enumerate(runs):
        t, x, u = np.asarray(run["t"]), np.asarray(run["x"]), np.asarray(run["u"])
        shown = t <= shown_until(t, u, run["t_conv"])
        t, x, u = t[shown], x[shown], u[shown]
        limits = command_limits(profile, u)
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
        boxes = command_limits(profile, np.zeros((1, 2)))
        for i, name in enumerate(("u1 (m/s)", "u2 (rad/s)")):
            ax = axes[2 + i, c]
            ax.plot(t, u[:, i], lw=0.5, label="applied")
            for sgn in (1, -1):
                ax.axhline(sgn * boxes[i][0], color="r", ls="--", lw=1, label="box" if sgn > 0 else None)
                if profile.wheel_speed_limit is not None:
                    ax.plot(t, sgn * limits[i], color="r", ls=":", lw=0.8, label="wheel limit" if sgn > 0 else None)
            ax.set_xlabel("t (s)")
            ax.set_ylabel(name)
            ax.legend(loc="upper right", fontsize=7)
    save_figure(fig, axes, path)


def plot_experiment(path: str, title: str, columns: list[dict], flow: dict, robot, dpi: int = 55) -> None:
    """One figure of a published experiment (docs/paper.md): a column per run (plant and mode),
    rows: the x1-x2 path with the gradient-flow path overlaid, the states, V(t) (log scale, with
    V along the gradient flow), u_1 and u_2 with the bounds of ``robot``'s box.

    Each column is {"label", "t" (T,), "x" (T, 3), "u" (T, 2) applied, "V" (T,), "t_conv"};
    ``flow`` is {"t" (S,), "x" (S, 3), "V" (S,), "label"}. A column's time axis ends a tenth
    after its t_conv, or at its last sample."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = len(columns)
    fig, axes = plt.subplots(5, cols, figsize=(4.2 * cols, 14), squeeze=False)
    fig.suptitle(title, fontsize=11)
    for c, run in enumerate(columns):
        t, x, u, v = (np.asarray(run[k]) for k in ("t", "x", "u", "V"))
        converged = np.isfinite(run["t_conv"])
        t_end = min(t[-1], 1.1 * run["t_conv"]) if converged else t[-1]
        shown = t <= t_end
        head = f"{run['label']}\n" + (f"t_conv = {run['t_conv']:.2f} s" if converged else "no convergence")
        ax = axes[0, c]
        ax.plot(flow["x"][:, 0], flow["x"][:, 1], "k--", lw=1.2, label=flow["label"])
        ax.plot(x[shown, 0], x[shown, 1], lw=0.5, label="closed loop")
        finish_path_axes(ax, x[0], head)
        ax.legend(loc="lower right", fontsize=6)
        ax = axes[1, c]
        for i, name in enumerate(("x1 (m)", "x2 (m)", "x3 (rad)")):
            ax.plot(t[shown], x[shown, i], lw=0.6, label=name)
        ax.set_ylabel("state")
        ax.legend(loc="best", fontsize=7)
        ax = axes[2, c]
        ax.semilogy(t[shown], np.maximum(v[shown], 1e-12), lw=0.8, label="V(x(t))")
        flow_shown = flow["t"] <= t_end
        ax.semilogy(flow["t"][flow_shown], flow["V"][flow_shown], "k--", lw=1, label=flow["label"])
        ax.set_ylim(max(1e-12, 0.1 * v[shown].min()), 3 * v[shown].max())  # the flow's tail would dwarf the run
        ax.set_ylabel("V")
        ax.legend(loc="best", fontsize=7)
        for r, (i, bound, name) in enumerate(
            ((0, robot.max_linear, "u1 (m/s)"), (1, robot.max_angular, "u2 (rad/s)"))
        ):
            ax = axes[3 + r, c]
            ax.plot(t[shown], u[shown, i], lw=0.3)
            for sgn in (1, -1):
                ax.axhline(sgn * bound, color="r", ls="--", lw=1)
            ax.set_ylim(-1.15 * bound, 1.15 * bound)
            ax.set_ylabel(name)
        for r in range(1, 5):
            axes[r, c].set_xlabel("t (s)")
            axes[r, c].set_xlim(0, t_end)
            if converged:
                axes[r, c].axvline(run["t_conv"], color="k", ls=":", lw=1)
    save_figure(fig, axes, path, dpi=dpi)

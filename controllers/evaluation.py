"""The closed loop of a V file (``lyapopt evaluate``, docs/commands.md): the controller its
``controller`` section records (law, gains, mode, period, tolerances, stop rule and the profile it
saturates and predicts with: ``controllers.settings.controller_settings``, the robot node's
controller) run from a start set under one or more noise seeds on a plant, which may differ from
that profile: a kinematic robot profile (``controllers.simulate``), that profile in the field
(:func:`controllers.tune.objective.field_robot`) or the MuJoCo Burger behind its firmware path
(``controllers.physics``).

Per seed and pooled over the seeds the figures are those of ``score --closed-loop`` and ``tune``'s
report (:func:`controllers.scoring.summarize_runs` with :func:`controllers.scoring.stop_summary`
and the rotate-drive-rotate reference of :mod:`controllers.reference`, taken under the plant),
plus the farthest rest (the largest final distance to the goal); over two or more seeds the mean
and sample standard deviation across seeds of the per-seed converged count, median and worst
t_conv. A run's rest pose is the true pose at its last logged sample (one per 10 ms block: the
robot's resting pose once it has stopped and come to rest before the horizon's last block).

Any other driftless system (``lyapopt evaluate --system NAME``) has no robot and no controller
section: :func:`evaluate_driftless` runs the law of :mod:`controllers.driftless` on the ideal plant
from a set of starts in R^n, with V from a V file naming the system or a diagonal quadratic
(:func:`driftless_potential`), and :class:`DriftlessEvaluation` gives its figures
(:func:`driftless_summary`: converged, median and worst t_conv, median and largest final |x|).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lyapopt.errors import InputError

from .profiles import RobotProfile
from .reference import ratios, reference_times
from .scoring import stop_summary, summarize_runs, vfile_arguments
from .settings import controller_settings
from .spec import ControllerSpec, file_spec

PLANTS = ("kinematic", "mujoco")
SPREAD_KEYS = ("converged", "median_t_conv", "worst_t_conv")  # the per-seed figures given as mean +- std
RUN_KEYS = ("t_conv", "t_stop", "final_error", "final_heading", "chattering", "max_u1", "max_u2")


def controller_of_file(vf: Any, where: str = "the V file") -> ControllerSpec:
    """The controller the V file records (``controllers.spec.file_spec``); InputError naming
    ``where`` when it has none."""
    return file_spec(vf, where)


def plant_profile(vf: Any, robot: RobotProfile | None = None, field: bool = False) -> RobotProfile:
    """The robot the controller drives: ``robot``, else the profile the V file records (the
    controller's own), in the field (``field_robot``: its own command latency or 30 ms, 1 mm pose
    noise, 20 Hz poses, the motor phase drawn) when ``field``."""
    from .tune.objective import field_robot

    base = robot or controller_of_file(vf).profile
    return field_robot(base) if field else base


@dataclass(frozen=True)
class SeedRuns:
    """One seed's runs from every start: ``metrics`` (the simulator's Metrics names, arrays (S,)),
    ``rest`` (S, 3) the true pose at the last logged sample, ``paths`` (S, n, 2) the logged (x1, x2)
    when kept, and the wall time (s)."""

    seed: int
    metrics: dict[str, np.ndarray]
    rest: np.ndarray
    paths: np.ndarray | None
    wall_s: float


def run_seed(
    vf: Any, starts: np.ndarray, robot: RobotProfile, horizon: float, seed: int, plant: str = "kinematic",
    keep_paths: bool = False,
) -> SeedRuns:  # fmt: skip
    """The V file's controller from every start on ``robot`` under noise seed ``seed``, as
    ``lyapopt simulate --V`` runs it (the same Settings, logged, so the same numbers bit for bit):
    ``plant`` kinematic (``controllers.simulate``) or mujoco (``controllers.physics``, ``robot``
    its firmware path and pose noise; the caller refuses what that plant does not model, as
    ``lyapopt simulate --plant mujoco`` does)."""
    c = controller_of_file(vf)
    n = len(starts)
    t0 = time.perf_counter()
    if plant == "kinematic":
        from .simulator import simulate

        settings = controller_settings(c, robot, horizon, log=True)
        m, traj = simulate(settings, starts, seed=seed, **vfile_arguments(vf, n))
        metrics = {k: np.asarray(v, dtype=float) for k, v in m._asdict().items()}
        x = np.asarray(traj.x)
    elif plant == "mujoco":
        from . import physics
        from .estimator import latency_updates

        controller, params = physics.vfile_law(vf, n, horizon, robot)
        m, traj = physics.simulate_physics(
            controller, params, starts, horizon, robot, seed=seed, log=True,
            command_delay=latency_updates(robot.command_latency, controller.period),
            pose_noise=robot.pose.noise, heading_noise=robot.pose.heading_noise,
        )  # fmt: skip
        metrics = {k: np.asarray(v, dtype=float) for k, v in m.items() if k != "stopped"}
        x = np.asarray(traj["x"])
    else:
        raise InputError(f"plant must be one of {', '.join(PLANTS)}, got {plant!r}")
    paths = x[:, :, :2].copy() if keep_paths else None
    return SeedRuns(int(seed), metrics, x[:, -1].copy(), paths, time.perf_counter() - t0)


def summary(
    metrics: dict[str, np.ndarray], reference: np.ndarray, tol: tuple[float, float]
) -> dict[str, Any]:
    """The figures of a set of runs (arrays over runs): ``summarize_runs`` with the ratio to
    ``reference`` and ``stop_summary`` (stopped, stops_inside, worst_stop_error, median_t_stop),
    and ``farthest_rest``, the largest final distance to the goal (m)."""
    m = metrics
    stops = stop_summary(m["t_stop"], m["final_error"], m["final_heading"], *tol)
    out = summarize_runs(
        m["t_conv"], m["chattering"], m["max_u1"], m["max_u2"], reference=reference, stops=stops
    )
    out["farthest_rest"] = float(np.max(m["final_error"]))
    return out


def spread(per_seed: Sequence[dict[str, Any]]) -> dict[str, dict[str, float]] | None:
    """Mean and sample standard deviation (ddof 1, as benchmarks/targets.py) across seeds of each
    of SPREAD_KEYS; inf where a seed's figure is inf (a start that never converged); None for
    fewer than two seeds."""
    if len(per_seed) < 2:
        return None
    out = {}
    for key in SPREAD_KEYS:
        a = np.array([s[key] for s in per_seed], dtype=float)
        finite = bool(np.all(np.isfinite(a)))
        out[key] = {
            "mean": float(a.mean()) if finite else math.inf,
            "std": float(a.std(ddof=1)) if finite else math.inf,
        }
    return out


@dataclass(frozen=True)
class FileEvaluation:
    """The closed loop of a V file over a start set and seeds (:func:`evaluate_file`)."""

    starts: np.ndarray  # (S, 3)
    runs: tuple[SeedRuns, ...]
    robot: RobotProfile  # the plant's profile
    controller_profile: RobotProfile  # the profile the controller saturates and predicts with
    plant: str
    horizon: float
    tol: tuple[float, float]  # (tol_position m, tol_heading rad), the V file's

    @property
    def seeds(self) -> tuple[int, ...]:
        return tuple(r.seed for r in self.runs)

    @property
    def reference(self) -> np.ndarray:
        """Each start's rotate-drive-rotate time under the plant (s), (S,)."""
        return reference_times(self.starts, self.robot)["rotate_drive_rotate"]

    def per_seed(self) -> list[dict[str, Any]]:
        return [{"seed": r.seed, **summary(r.metrics, self.reference, self.tol)} for r in self.runs]

    def pooled(self) -> dict[str, Any]:
        """:func:`summary` over every run of every seed; ``runs`` counts them (seeds x starts)."""
        joined = {k: np.concatenate([r.metrics[k] for r in self.runs]) for k in RUN_KEYS}
        out = summary(joined, np.tile(self.reference, len(self.runs)), self.tol)
        out["runs"] = out.pop("starts")
        return out

    def run_rows(self) -> list[dict[str, Any]]:
        """One row per (seed, start): start index, x0, seed, t_conv, t_stop, the reference and
        t_conv over it, final error and heading, the rest pose (x, y, theta)."""
        reference = self.reference
        rows = []
        for r in self.runs:
            m = r.metrics
            ratio = ratios(m["t_conv"], reference)
            for i, x0 in enumerate(self.starts):
                rows.append({
                    "start": i, "x0": [float(v) for v in x0], "seed": r.seed,
                    "t_conv": float(m["t_conv"][i]), "t_stop": float(m["t_stop"][i]),
                    "t_reference": float(reference[i]), "ratio": float(ratio[i]),
                    "final_error": float(m["final_error"][i]), "final_heading": float(m["final_heading"][i]),
                    "rest": [float(v) for v in r.rest[i]],
                })  # fmt: skip
        return rows

    def document(self) -> dict[str, Any]:
        """Everything as one JSON-ready object (non-finite values still to be nulled, ``json_safe``)."""
        per_seed = self.per_seed()
        return {
            "plant": self.plant,
            "robot": self.robot.name,
            "controller_profile": self.controller_profile.name,
            "horizon": self.horizon,
            "tol_position": self.tol[0],
            "tol_heading": self.tol[1],
            "start_count": len(self.starts),
            "seeds": list(self.seeds),
            "per_seed": per_seed,
            "pooled": self.pooled(),
            "spread": spread(per_seed),
            "runs": self.run_rows(),
        }


def evaluate_file(
    vf: Any,
    starts: np.ndarray,
    seeds: Sequence[int] = (0,),
    robot: RobotProfile | None = None,
    horizon: float = 60.0,
    plant: str = "kinematic",
    keep_paths: bool = False,
    progress: Callable[[SeedRuns, dict[str, Any], int], None] | None = None,
) -> FileEvaluation:
    """The V file's controller from every start of ``starts`` (S, 3) under each seed on ``robot``
    (None: the profile the file records; :func:`plant_profile` gives the field), one batched call
    per seed (:func:`run_seed`); ``progress(runs, summary, index)`` after each seed."""
    c = controller_of_file(vf)
    robot = robot or plant_profile(vf)
    starts = np.asarray(starts, dtype=float)
    tol = (float(c.tol_position), float(c.tol_heading))
    reference = reference_times(starts, robot)["rotate_drive_rotate"]
    done = []
    for i, seed in enumerate(seeds):
        runs = run_seed(vf, starts, robot, horizon, seed, plant, keep_paths)
        done.append(runs)
        if progress is not None:
            progress(runs, summary(runs.metrics, reference, tol), i)
    return FileEvaluation(starts, tuple(done), robot, c.profile, plant, float(horizon), tol)


def plot_paths(path: str, ev: FileEvaluation, title: str) -> None:
    """Every run's path (x1, x2) from its start (the first seed's runs darker), converged runs
    blue, the others red; beside it the goal's neighbourhood: each run's rest position and the
    tolerance circle (``controllers.plots``' markers and figure handling; Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import finish_path_axes, save_figure

    tol = ev.tol[0]
    fig, axes = plt.subplots(1, 2, figsize=(12, 6), squeeze=False)
    ax, near = axes[0]
    for k, r in enumerate(ev.runs):
        ok = np.isfinite(r.metrics["t_conv"])
        for i in range(len(ev.starts)):
            colour = "tab:blue" if ok[i] else "tab:red"
            if r.paths is not None:
                ax.plot(
                    r.paths[i, :, 0], r.paths[i, :, 1], color=colour, lw=0.6, alpha=0.9 if k == 0 else 0.3
                )
            near.plot(r.rest[i, 0], r.rest[i, 1], ".", color=colour, ms=4)
    for a in (ax, near):
        a.add_patch(plt.Circle((0.0, 0.0), tol, fill=False, color="k", lw=1, ls="--"))
    converged = sum(int(np.isfinite(r.metrics["t_conv"]).sum()) for r in ev.runs)
    finish_path_axes(
        ax, ev.starts[:, :2].T, f"{title}: {converged}/{len(ev.runs) * len(ev.starts)} converged"
    )
    reach = max(3.0 * tol, 1.2 * max(float(np.max(np.abs(r.rest[:, :2]))) for r in ev.runs))
    near.plot(0, 0, "r*", ms=12)
    near.set_xlim(-reach, reach)
    near.set_ylim(-reach, reach)
    near.set_aspect("equal")
    near.set_xlabel("x1 (m)")
    near.set_ylabel("x2 (m)")
    near.set_title(f"rest positions, tolerance {1e3 * tol:g} mm (dashed)")
    save_figure(fig, axes, path)


# -- any other driftless system: the law of controllers.driftless on the ideal plant -------------



def driftless_summary(t_conv: np.ndarray, final_norm: np.ndarray) -> dict[str, Any]:
    """Converged count (t_conv finite), median and worst t_conv (inf counted), median and largest
    final |x| of a set of ideal-plant runs."""
    t, r = np.asarray(t_conv, dtype=float), np.asarray(final_norm, dtype=float)
    return {
        "converged": int(np.isfinite(t).sum()),
        "starts": int(t.size),
        "median_t_conv": float(np.median(t)),
        "worst_t_conv": float(np.max(t)),
        "median_final_norm": float(np.median(r)),
        "farthest_rest": float(np.max(r)),
    }


@dataclass(frozen=True)
class DriftlessEvaluation:
    """The closed loop of :mod:`controllers.driftless` from a set of starts (:func:`evaluate_driftless`)."""

    loop: Any  # controllers.driftless.Loop
    starts: np.ndarray  # (S, n)
    result: Any  # controllers.driftless.LoopResult
    potential: dict[str, Any]  # how V was given: {"kind": "diagonal", "weights": [...]} or {"kind": "file", ...}
    wall_s: float

    def summary(self) -> dict[str, Any]:
        return driftless_summary(self.result.t_conv, self.result.final_norm)

    def run_rows(self) -> list[dict[str, Any]]:
        """One row per start: its index, x0, t_conv, final |x|, the rest state and the largest |u_i|."""
        r = self.result
        return [
            {
                "start": i, "x0": [float(v) for v in x0], "t_conv": float(r.t_conv[i]),
                "final_norm": float(r.final_norm[i]), "rest": [float(v) for v in r.final_state[i]],
                "max_input": [float(v) for v in r.max_input[i]],
            }
            for i, x0 in enumerate(self.starts)
        ]  # fmt: skip

    def document(self) -> dict[str, Any]:
        """Everything as one JSON-ready object (non-finite values still to be nulled, ``json_safe``)."""
        loop, g = self.loop, self.loop.gains
        return {
            "system": loop.system.name,
            "plant": "ideal",
            "V": self.potential,
            "gains": {"gamma": g.gamma, "k1": g.k1, "k2": g.k2, "omega": g.omega, "eps": loop.eps},
            "frequency_multiples": list(_multiples(loop)),
            "mode": loop.mode,
            "dt_ctrl": loop.dt_ctrl,
            "substeps": loop.substeps,
            "horizon": loop.horizon_run,
            "tol": loop.tol,
            "start_count": len(self.starts),
            "summary": self.summary(),
            "runs": self.run_rows(),
        }


def _multiples(loop: Any) -> tuple[int, ...]:
    from .driftless import frequency_multiples

    return frequency_multiples(len(loop.system.brackets))


def driftless_potential(vf: Any = None, weights: Sequence[float] | None = None) -> tuple[Any, Any, dict[str, Any]]:
    """(V, params, description) of a V file (its family's V and parameters) or of the diagonal
    quadratic sum_i c_i x_i^2 with ``weights``; exactly one of the two."""
    from .driftless import diagonal_potential

    if (vf is None) == (weights is None):
        raise InputError("give a V file or the weights of a diagonal quadratic V, not both or neither")
    if vf is not None:
        return vf.family.V, {k: np.asarray(v) for k, v in vf.params.items()}, {"kind": "file", "family": vf.family.name}
    V, params = diagonal_potential(weights)
    return V, params, {"kind": "diagonal", "weights": [float(c) for c in weights]}


def evaluate_driftless(loop: Any, V: Any, params: Any, starts: np.ndarray, potential: dict[str, Any]) -> DriftlessEvaluation:
    """The closed loop ``loop`` (``controllers.driftless.Loop``) with V(params, x) from every start,
    one jitted batch (``controllers.driftless.simulate``)."""
    from .driftless import simulate

    t0 = time.perf_counter()
    starts = np.asarray(starts, dtype=float)
    result = simulate(loop, V, params, starts)
    return DriftlessEvaluation(loop, starts, result, potential, time.perf_counter() - t0)

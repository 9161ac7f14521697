"""What ``lyapopt tune`` hands back: the tuned configuration beside the published P1 to P4 and the
polar baselines on the same start set (full horizon; the ideal box, the tuning profile, and the
tuning profile in the field: docs/tune.md), the V file with its ``controller`` section (and the
profile it was tuned under), and the search history (CSV and plot)."""

from __future__ import annotations

import csv
import dataclasses
import math
import threading
import time
from typing import Any

import numpy as np

from lyapopt import vfile
from lyapopt.candidates import VALPHA
from lyapopt.jsonsafe import json_safe
from lyapopt.optimize import measured_constraint
from lyapopt.problem import Problem

from ..controller import Mode
from ..laws import AicardiGains, AstolfiGains, GradientGains
from ..presets import PRESETS, Preset
from ..profiles import IDEAL, RobotProfile
from ..reference import reference_times
from ..scoring import stop_summary, summarize_runs
from ..simulator import simulate
from ..spec import PEER_SCHEMA, ControllerSpec, spec_of_settings
from .objective import Objective, evaluate, field_robot
from .search import TuneResult, start_point
from .space import Configs, decoded_family

REPORT_HORIZON = 60.0  # s

# Targets on the start set (s), per model: every start converges; median and worst bounds. The
# field's are those of the issue "The wheels take time" (docs/tune.md, "Targets"): about 1.5 and
# 1.7 times the ring32 reference under burger, whose wheels follow at 1 m/s^2 (4.60 / 5.20 s)
TARGETS = {"ideal": {"median": 8.0, "worst": 12.0}, "field": {"median": 7.0, "worst": 9.0}}

# The polar baselines (docs/math.md section 6), each on the same starts and profile
BASELINES: dict[str, tuple[str, object]] = {
    "astolfi (3, 8, -1.5)": ("astolfi", AstolfiGains(3.0, 8.0, -1.5)),
    "astolfi (9, 15, -3)": ("astolfi", AstolfiGains(9.0, 15.0, -3.0)),
    "aicardi (1, 2, 1)": ("aicardi", AicardiGains(1.0, 2.0, 1.0)),
}


def models(robot: RobotProfile) -> dict[str, RobotProfile]:
    """The robots of the report: the ideal box, the tuning profile, and the profile in the field
    (its own command latency or 30 ms, 1 mm pose noise, poses at 20 Hz, the motor phase drawn: :func:`objective.field_robot`)."""
    return {"ideal": IDEAL, "profile": robot, "field": field_robot(robot)}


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
    return _evaluated_row(name, model, mode, objective, evaluate(objective, configs, mode, horizon=horizon, family=family))


def _evaluated_row(name: str, model: str, mode: str, objective: Objective, ev) -> dict[str, Any]:
    return _row(name, model, mode, objective, *(getattr(ev, k)[0] for k in _ROW_FIELDS))


# the per-run fields a report row summarises (controllers.metrics.Metrics, objective.Evaluation)
_ROW_FIELDS = ("t_conv", "chattering", "max_u1", "max_u2", "t_stop", "final_error", "final_heading")


def _row(name, model, mode, objective: Objective, t, chattering, max_u1, max_u2, t_stop, error, heading):
    mode = mode.value if isinstance(mode, Mode) else mode  # a row is JSON; "-": a baseline
    head = {"config": name, "model": model, "robot": objective.robot.name, "mode": mode}
    reference = reference_times(objective.starts, objective.robot)["rotate_drive_rotate"]
    stops = stop_summary(t_stop, error, heading, objective.tol_position, objective.tol_heading)
    summary = summarize_runs(t, chattering, max_u1, max_u2, reference=reference, stops=stops)
    return {**head, "tol_position": objective.tol_position, **summary}


def baseline_row(name: str, model: str, objective: Objective, horizon: float) -> dict[str, Any]:
    """A polar baseline of BASELINES from the objective's starts under its robot."""
    controller, gains = BASELINES[name]
    settings = dataclasses.replace(
        objective.settings("sampling", objective.robot, horizon), controller=controller
    )
    m, _ = simulate(settings, objective.starts, gains=gains, seed=objective.seed, shard=objective.shard)
    return _row(name, model, "-", objective, *(np.asarray(getattr(m, k)) for k in _ROW_FIELDS))


def peer_rows(objective: Objective, model: str, presets=tuple(PRESETS.values()), horizon: float = REPORT_HORIZON) -> list[dict]:
    """The rows of one model that do not depend on the search: the presets (each with its published
    tolerance, sampling mode, at the tuning controller period) and the BASELINES (at the tuning
    tolerance); ``objective`` holds that model's robot alone."""
    rows = []
    for p in presets:
        obj_p = dataclasses.replace(objective, tol_position=p.tol_position, tol_heading=p.tol_heading)
        rows.append(_summary(p.name, model, "sampling", obj_p, preset_configs(p), VALPHA, horizon))
    return rows + [baseline_row(name, model, objective, horizon) for name in BASELINES]


def report_rows(
    objective: Objective,
    configs: Configs,
    mode: str,
    presets=tuple(PRESETS.values()),
    horizon: float = REPORT_HORIZON,
    peers: dict[str, list[dict]] | None = None,
    space=None,
) -> list[dict]:
    """Tuned configuration (its V of the family its parameters decode to; a peer's space
    ``space``: its law's gains), then :func:`peer_rows` (``peers`` if given, by model:
    :class:`ReportAhead`'s), over ``horizon`` s under each of :func:`models`; one run per start."""
    rows = []
    peer = getattr(space, "family", True) is None  # a peers.LawSpace: no V, no mode
    for model, robot in models(objective.profile).items():
        obj = dataclasses.replace(objective, robots=(robot,))
        if peer:
            rows.append(_evaluated_row("tuned", model, "-", obj, space.evaluate(obj, configs, mode, horizon)))
        else:
            rows.append(_summary("tuned", model, mode, obj, configs, None, horizon))
        rows += peers[model] if peers is not None else peer_rows(obj, model, presets, horizon)
    return rows


WARM_HORIZON = 1.0  # s: the tuned law's loops are compiled by a run this long (the horizon is traced)


class ReportAhead(threading.Thread):
    """The report's work that does not wait for the search, done on a thread while it runs:
    :func:`peer_rows` simulated (the same computation as after the search, bit for bit), then the
    tuned law's loop compiled under each model, first for the mode the search leads with
    (:meth:`prefer`), then for the other modes raced (a WARM_HORIZON run of the search's start
    point ``warm``: horizon and gains are traced, so the tuned rows reuse the compile). It moves
    the report's compiles and simulations into the budget, at the price of the generations they
    take from the search on a busy machine (docs/tune.md, "Wall time"). ``rows()`` waits for it
    and gives the peers by model; ``cancel()`` stops it after the run in progress."""

    def __init__(self, objective: Objective, warm: Configs, modes, presets=tuple(PRESETS.values()),
                 horizon: float = REPORT_HORIZON, space=None) -> None:  # fmt: skip
        super().__init__(name="lyapopt-report-ahead", daemon=True)
        self._args = (objective, warm, presets, horizon)
        self._space = space  # whose law the warm-up runs (None: the gradient law's space.Space)
        self._modes = list(modes)
        self._cancelled = threading.Event()
        self._peers: dict[str, list[dict]] = {}
        self._error: BaseException | None = None
        self.seconds = 0.0

    @classmethod
    def started(cls, space, objective: Objective, opts, horizon: float = REPORT_HORIZON) -> ReportAhead:
        """One running for ``lyapopt tune``'s report, its warm-up runs at the search's start point
        (``search.start_point``) under ``objective`` (the report's horizon), for ``opts.modes``."""
        warm = space.decode(np.asarray(start_point(space, opts))[None], opts.modes[0])
        ahead = cls(objective, warm, opts.modes, horizon=horizon, space=space)
        ahead.start()
        return ahead

    def prefer(self, mode) -> None:
        """Compile the tuned law's loops for ``mode`` before the other modes' (the search's lead)."""
        if mode in self._modes:
            self._modes = [mode] + [m for m in self._modes if m != mode]

    def run(self) -> None:
        objective, warm, presets, horizon = self._args
        t0 = time.perf_counter()
        try:
            robots = {model: dataclasses.replace(objective, robots=(r,)) for model, r in models(objective.profile).items()}
            for model, obj in robots.items():
                if self._cancelled.is_set():
                    return
                self._peers[model] = peer_rows(obj, model, presets, horizon)
            warmed = []
            while not self._cancelled.is_set() and (left := [m for m in self._modes if m not in warmed]):
                warmed.append(left[0])
                for obj in robots.values():
                    if not self._cancelled.is_set():
                        score = self._space.evaluate if self._space is not None else evaluate
                        score(obj, warm, left[0], horizon=WARM_HORIZON)
        except BaseException as e:  # handed to the caller by rows()
            self._error = e
        finally:
            self.seconds = time.perf_counter() - t0

    def rows(self) -> dict[str, list[dict]]:
        """The peers' rows by model, once they are simulated (it raises what the thread raised);
        the tuned law's compiles still under way are cancelled (the report compiles what it needs)."""
        while self.is_alive() and len(self._peers) < len(models(self._args[0].profile)) and self._error is None:
            self.join(0.05)
        self._cancelled.set()
        self.join()
        if self._error is not None:
            raise self._error
        return self._peers

    def cancel(self) -> None:
        """Stop after the run in progress and wait for it."""
        self._cancelled.set()
        self.join()


def targets_met(rows: list[dict], robot: RobotProfile) -> dict[str, bool]:
    """Per model with a target: the tuned row converges from every start within the median and
    worst bounds of TARGETS and its applied inputs stay within the profile's box."""
    out = {}
    for row in rows:
        if row["config"] != "tuned" or row["model"] not in TARGETS:
            continue
        goal = TARGETS[row["model"]]
        out[row["model"]] = bool(
            row["converged"] == row["starts"]
            and row["median_t_conv"] <= goal["median"]
            and row["worst_t_conv"] <= goal["worst"]
            and row["max_u1"] <= robot.max_linear * (1 + 1e-12)
            and row["max_u2"] <= robot.max_angular * (1 + 1e-12)
        )
    return out


def json_rows(rows: list[dict]) -> list[dict]:
    """Rows for JSON: times that never happened (inf) become null."""
    return json_safe(rows)


def document(
    result: TuneResult,
    objective: Objective,
    kappa_max: float,
    command: list[str],
    search: dict,
    problem: Problem = Problem(),
) -> dict[str, Any]:
    """The V file of the tuned configuration: its V (quadratic or lateral, ``decoded_family``; P's largest
    eigenvalue 1), J_X with its error on ``problem``, the regularity constraint as measured, and the
    ``controller`` section."""
    params = {k: np.asarray(v[0], float) for k, v in result.configs.v_params.items()}
    family = decoded_family(params)
    est = problem.score(family, {k: v[None] for k, v in params.items()}, progress=False)
    constraint = measured_constraint(family, params, problem.domain, kappa_max)
    provenance = vfile.provenance(command, search.get("seed"))
    doc = vfile.build_document(
        family, params, problem, float(est.value[0]), float(est.error[0]), constraint, provenance, search
    )
    c = result.configs
    gains = GradientGains(*(float(g[0]) for g in (c.gamma, c.k1, c.k2, c.omega)), softening=objective.softening)
    doc["controller"] = spec_of_settings(gains, objective.settings(result.mode, objective.profile)).to_json()
    return doc


def peer_document(result: TuneResult, space, objective: Objective, command: list[str], search: dict) -> dict[str, Any]:
    """The file of a tuned peer (docs/tune.md, "Peers"; ``controllers.spec.load_peer`` reads it):
    its controller section (the law and gains, the period, tolerances, stop rule and profile it was
    tuned with, ``ControllerSpec.to_json``), the provenance and the search."""
    gains = type(result.configs.gains)(*(float(np.asarray(v)[0]) for v in result.configs.gains))
    spec = ControllerSpec.of_peer(
        space.law, gains, period=objective.dt_ctrl, robot=objective.profile, tol_position=objective.tol_position,
        tol_heading=objective.tol_heading, stop=objective.stop,
    )  # fmt: skip
    return {
        "schema": PEER_SCHEMA,
        "controller": spec.to_json(),
        "provenance": vfile.provenance(command, search.get("seed")),
        "search": json_safe(search),
    }


def best_at(history: list[dict], seconds: float) -> float:
    """The best objective value reached within ``seconds`` of the start (inf before the first)."""
    values = [r["best"] for r in history if r["seconds"] <= seconds]
    return min(values) if values else math.inf


class HistoryCSV:
    """The history CSV written as the search goes: ``add(row)`` appends one generation's row
    (search.py's history rows) and flushes it, so that a search killed at any point leaves every
    finished generation on disk. The file is created at the first row."""

    def __init__(self, path: str) -> None:
        self.path = path
        self._fh = None
        self._writer = None

    def add(self, row: dict) -> None:
        if self._writer is None:
            self._fh = open(self.path, "w", newline="")
            self._writer = csv.DictWriter(self._fh, fieldnames=list(row))
            self._writer.writeheader()
        self._writer.writerow(row)
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()


def write_history_csv(path: str, history: list[dict]) -> None:
    """One row per generation (search.py's history rows), at once."""
    out = HistoryCSV(path)
    for row in history:
        out.add(row)
    out.close()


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

"""What the published experiments 1 to 4 are judged by (docs/paper.md): the gradient-flow path of
V, the period mean of a logged path and the measures of one closed-loop run that the published
observations need. Pure functions; NumPy arrays in, floats out, except the gradient flow (JAX).
Also the runs they are judged on (``simulate_experiments``; ``simulate_observed``, the simulator's
loop with a marker ahead of the axle or a jittered command link, from ``studies.observed``) and the
ROS 2 Burger's tables of docs/paper.md (``BLOCKS``, ``python -m studies.paper --write``).

Every logged series here is sampled uniformly (the simulator's ``Trajectory``: one sample per
block), time first: t (T,), y (T,) or (T, k).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from lyapopt.errors import InputError

from . import tracking
from .observed import jitter_slots as jitter_slots
from .observed import simulate_observed
from .tracking import gradient_flow_path


def gradient_flow(
    V: Callable, params: Any, x0, t_end: float, steps: int, gamma: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """The gradient-flow path of V from x0: the solution of x' = -gamma grad V(x), x(0) = x0
    (the reference dynamics the controller approximates: a(x) = -gamma F^-1(x) grad V(x)^T,
    docs/math.md section 2, so that F(x) a(x) = -gamma grad V(x)), by classical fourth-order
    Runge-Kutta with the fixed step t_end / steps (``studies.tracking.gradient_flow_path`` for
    one run). V(params, x) for one x of shape (n,). Returns t (steps + 1,) and x (steps + 1, n),
    x[0] = x0."""
    if not (isinstance(steps, int) and steps >= 1):
        raise InputError(f"gradient_flow: steps must be an integer >= 1, got {steps!r}")
    if not (math.isfinite(t_end) and t_end > 0):
        raise InputError(f"gradient_flow: t_end must be a positive number of seconds, got {t_end!r}")
    h = t_end / steps
    one = jax.tree_util.tree_map(lambda a: jnp.asarray(a)[None], params)
    xs = gradient_flow_path(V, one, jnp.asarray(x0, jnp.float64)[None], gamma, h, steps + 1, substeps=1)[0]
    return np.arange(steps + 1) * h, xs


def values_along(V: Callable, params: Any, x) -> np.ndarray:
    """V(params, x_i) for each row of x (T, n) (``studies.tracking.values_along`` for one run)."""
    one = jax.tree_util.tree_map(lambda a: jnp.asarray(a)[None], params)
    return tracking.values_along(V, one, np.asarray(x, dtype=float)[None])[0]


def _samples_per(t: np.ndarray, period: float) -> int:
    """The whole, even number of samples of a uniformly sampled t that span ``period``."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) < 2:
        raise InputError(f"need a time axis of at least 2 samples, got shape {t.shape}")
    dt = np.diff(t)
    if np.any(np.abs(dt - dt[0]) > 1e-9 * max(1.0, abs(t[-1]))):
        raise InputError("the samples must be uniform in time")
    n = period / dt[0]
    if abs(n - round(n)) > 1e-6 * n or round(n) < 2 or round(n) % 2:
        raise InputError(
            f"the period ({period:g} s) must span an even number >= 2 of samples of {dt[0]:g} s, got {n:g}"
        )
    if round(n) >= len(t):
        raise InputError(f"the series ({len(t)} samples) is not longer than one period ({round(n)} samples)")
    return int(round(n))


def period_mean(t, y, period: float) -> tuple[np.ndarray, np.ndarray]:
    """The mean of y over one period centred on each sample: the trapezoidal rule over the n + 1
    samples from t - period/2 to t + period/2 (weights 1/2, 1, ..., 1, 1/2, over n), exact for
    a trigonometric polynomial of that period up to degree n - 1, so that an oscillation of the
    period averages out exactly. The period must span an even number n of samples. Returns the
    times t[n/2 : T - n/2] and the means there (T - n, ...)."""
    n = _samples_per(t, period)
    y = np.asarray(y, dtype=float)
    w = np.ones(n + 1)
    w[0] = w[-1] = 0.5
    w /= n
    flat = y.reshape(len(y), -1)
    mean = np.stack([np.convolve(flat[:, j], w, mode="valid") for j in range(flat.shape[1])], axis=1)
    return np.asarray(t, dtype=float)[n // 2 : len(t) - n // 2], mean.reshape((len(mean),) + y.shape[1:])


def excursion(t, y, period: float, t_end: float = math.inf) -> float:
    """How far y strays from its period mean: max over the samples with t <= t_end of
    ||y(t) - period_mean(y)(t)||. For a path (T, 2) this is the zigzag's lateral amplitude:
    x = (t, A sin(2 pi t / period)) gives A (sampled at its peaks)."""
    n = _samples_per(t, period)
    tm, mean = period_mean(t, y, period)
    y = np.asarray(y, dtype=float)[n // 2 : len(t) - n // 2]
    d = np.abs(y - mean) if y.ndim == 1 else np.linalg.norm(y - mean, axis=1)
    keep = tm <= t_end
    return float(d[keep].max()) if keep.any() else math.nan


def lateral_excursion(t, xy, period: float, t_end: float = math.inf) -> float:
    """The zigzag of a path xy (T, 2): the largest distance of the path from its period mean
    across the mean path's direction of travel, over the samples with t <= t_end at which the
    mean path moves (a back-and-forth along the direction of travel is no zigzag).
    x = (v t, A sin(2 pi t / period)) gives A (sampled at its peaks); x = (v t + B sin(...), 0)
    gives 0."""
    n = _samples_per(t, period)
    tm, mean = period_mean(t, xy, period)
    xy = np.asarray(xy, dtype=float)[n // 2 : len(t) - n // 2]
    heading = np.gradient(mean, axis=0)
    speed = np.hypot(heading[:, 0], heading[:, 1])
    keep = (tm <= t_end) & (speed > 1e-9)  # m per sample: the mean path stands still otherwise
    if not keep.any():
        return math.nan
    normal = np.stack([-heading[keep, 1], heading[keep, 0]], axis=1) / speed[keep, None]
    return float(np.max(np.abs(np.sum((xy[keep] - mean[keep]) * normal, axis=1))))


def length_over_chord(xy) -> float:
    """Path length over the distance from its first to its last point: 1 for a straight path,
    more the more it bends (``studies.tracking.path_ratio`` for one path (T, 2))."""
    return float(tracking.path_ratio(np.asarray(xy, dtype=float)[None])[0])


def off_line(xy, r0: float, fraction: float = 2 / 3, angle: float = math.pi / 4) -> float:
    """The largest distance from the line through the goal at ``angle`` of the path xy (T, 2)
    from the first point within fraction * r0 of the goal on (after 1 - fraction of the
    distance r0): |x1 sin(angle) - x2 cos(angle)|. inf if the path never gets that close."""
    xy = np.asarray(xy, dtype=float)
    inside = np.flatnonzero(np.hypot(xy[:, 0], xy[:, 1]) <= fraction * r0)
    if not len(inside):
        return math.inf
    late = xy[inside[0] :]
    return float(np.max(np.abs(late[:, 0] * math.sin(angle) - late[:, 1] * math.cos(angle))))


def settle_time(t, y, tol: float) -> float:
    """The time from which |y| <= tol for good: t[0] if always, inf if not at the last sample."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    above = np.flatnonzero(np.abs(y) > tol)
    if not len(above):
        return float(t[0])
    return math.inf if above[-1] == len(y) - 1 else float(t[above[-1] + 1])


def run_measures(
    t, x, u_raw, *, r0: float, period: float, initial_stage: float, settle_fraction: float, end: float
) -> dict[str, float]:
    """The measures of one logged run (t (T,), x (T, 3), u_raw (T, 2)) that the published
    observations use, up to ``end`` (its t_conv, or the horizon):

    * ``curvature``: length over chord of the period-mean path from the start to ``end``;
    * ``curvature_raw``: the same of the logged path (the zigzag included);
    * ``off_line``: the period-mean path's largest distance from the pi/4 line after a third of
      r0 (``off_line_raw``: the logged path's);
    * ``t_x1``, ``t_x2``: since when |x1|, |x2| stay within settle_fraction of their start;
    * ``zigzag``: the path's largest excursion across its period mean in the initial stage
      (t <= initial_stage); ``heading_swing``: the heading's largest excursion from its mean;
    * ``raw_max_u1``, ``raw_max_u2``: the largest logged |u_raw| (what the law asked for).
    """
    t, x, u_raw = (np.asarray(a, dtype=float) for a in (t, x, u_raw))
    upto = t <= end + 1e-9
    tm, xm = period_mean(t, x[:, :2], period)
    mean_upto = xm[tm <= end + 1e-9]
    x0 = x[0]
    return {
        "curvature": length_over_chord(np.concatenate([x0[None, :2], mean_upto])),
        "curvature_raw": length_over_chord(x[upto, :2]),
        "off_line": off_line(mean_upto, r0),
        "off_line_raw": off_line(x[upto, :2], r0),
        "t_x1": settle_time(t, x[:, 0], settle_fraction * abs(x0[0])),
        "t_x2": settle_time(t, x[:, 1], settle_fraction * abs(x0[1])),
        "zigzag": lateral_excursion(t, x[:, :2], period, initial_stage),
        "heading_swing": excursion(t, x[:, 2], period, initial_stage),
        "raw_max_u1": float(np.abs(u_raw[:, 0]).max()),
        "raw_max_u2": float(np.abs(u_raw[:, 1]).max()),
    }


PRESET_GROUPS = (("P1", "P2"), ("P3", "P4"))  # presets that share a tolerance: one batch each


def simulate_experiments(
    robot,
    *,
    dt_ctrl: float,
    horizon: float,
    seed: int = 0,
    block: int | None = None,
    stop=None,
    controller_profile=None,
    marker: float = 0.0,
    jitter: float = 0.0,
    **extra: Any,
) -> dict[str, dict[str, Any]]:
    """The published experiments 1 to 4 (P1..P4, both modes) on the plant ``robot``, from the
    published start with the published gains and tolerances (``controllers.presets``), the
    controller saturating with ``controller_profile`` (default None: the plant's own profile) and
    stopping by ``stop`` (default the published rule: at once, ``lyapopt.stoprule.IMMEDIATE``);
    ``extra``: further Settings fields (``sampling_restart``, ...). With a ``marker`` offset or a
    command ``jitter`` the runs are :func:`simulate_observed`'s, else the simulator's. One batch
    per mode and tolerance.
    Returns "P1/sampling", ... -> {"metrics": the simulator's Metrics as floats,
    "trajectory": {t, x, u_raw, u, u_published} as arrays}."""
    from controllers.presets import get_preset
    from controllers.settings import Settings, block_for
    from controllers.simulator import simulate
    from lyapopt.candidates import VALPHA
    from lyapopt.stoprule import IMMEDIATE

    stop = IMMEDIATE if stop is None else stop
    block = block_for(dt_ctrl) if block is None else block
    out: dict[str, dict[str, Any]] = {}
    for mode in ("sampling", "continuous"):
        for group in PRESET_GROUPS:
            presets = [get_preset(n) for n in group]
            p = presets[0]
            settings = Settings(
                mode=mode, dt_ctrl=dt_ctrl, horizon=horizon, robot=robot, tol_position=p.tol_position,
                tol_heading=p.tol_heading, stop=stop, block=block, log=True,
                controller_profile=controller_profile, **extra,
            )  # fmt: skip
            gains = type(p.gains())(*(np.array(g) for g in zip(*(q.gains() for q in presets))))
            args = dict(
                V=VALPHA.V, v_params={"alpha": np.array([q.alpha for q in presets])}, gains=gains, seed=seed
            )
            x0 = np.array([q.x0 for q in presets], dtype=float)
            if marker or jitter:
                metrics, tr = simulate_observed(settings, x0, marker=marker, jitter=jitter, **args)
            else:
                m, t = simulate(settings, x0, **args)
                metrics, tr = m._asdict(), t._asdict()
            for i, q in enumerate(presets):
                out[f"{q.name}/{mode}"] = {
                    "metrics": {k: float(np.asarray(v)[i]) for k, v in metrics.items()},
                    "trajectory": {k: np.asarray(v)[i] for k, v in tr.items()},
                }
    return out


def measures_of(
    runs: dict[str, dict[str, Any]], *, horizon: float, period: float | None = None
) -> dict[str, dict[str, float]]:
    """``simulate_experiments``'s runs -> the measures ``studies.observations.judge`` takes
    (``period``: the oscillation's, default the published 2 pi / omega = 1 s):
    the simulator's t_conv, chattering, max_u1, max_u2, final_error, saturated_fraction and
    ``run_measures`` of the logged run (up to t_conv, or the horizon)."""
    from controllers.presets import PUBLISHED_OMEGA

    from .observations import INITIAL_STAGE, SETTLE_FRACTION

    period = 2 * math.pi / PUBLISHED_OMEGA if period is None else period
    out = {}
    for key, run in runs.items():
        m, tr = run["metrics"], run["trajectory"]
        x0 = tr["x"][0]
        end = m["t_conv"] if math.isfinite(m["t_conv"]) else horizon
        out[key] = {
            k: m[k] for k in ("t_conv", "chattering", "max_u1", "max_u2", "final_error", "saturated_fraction")
        } | run_measures(
            tr["t"], tr["x"], tr["u_raw"], r0=float(np.hypot(x0[0], x0[1])), period=period,
            initial_stage=INITIAL_STAGE, settle_fraction=SETTLE_FRACTION, end=end,
        )  # fmt: skip
    return out


# -- the ROS 2 Burger's tables of docs/paper.md ------------------------------------------------
# Rendered from benchmarks/records/reproduce_paper.json's "ros2" section (benchmarks/
# reproduce_paper.py) between the markers <!-- reproduce_paper:ros2_...:begin/end --> of
# docs/paper.md by ``python -m studies.paper --write``; tests/test_paper.py holds them current.

ROS2 = "ROS 2 burger"  # the ROS 2 Burger's plant in the record (benchmarks/reproduce_paper.py)
PAGE = "docs/paper.md"


def _table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows]) + "\n"


def _ms(phase: float) -> str:
    return f"{1e3 * phase:g} ms"


def _short(name: str) -> str:
    """A variant's name without the base's ("ROS 2 burger, no refusal" -> "no refusal")."""
    return name[len(ROS2) + 2 :] if name.startswith(ROS2 + ", ") else name


def ros2_observation_table(record: dict) -> str:
    """Each observation on ideal, on the former model (burger-clamp, the record's ``burger``) and
    on the ROS 2 Burger: its measures at the first phase and its verdict at every phase."""
    from .docblocks import FORMATS, READS
    from .observations import verdict

    base = record["ros2"]["variants"][ROS2]
    phases = " / ".join(_ms(p) for p in base["phases"])
    first = base["per_phase"][0]
    head = ["observation", "measured as", "ideal", "burger-clamp", f"{ROS2}, phase {_ms(first['phase'])}",
            f"{ROS2} at the phases {phases}"]  # fmt: skip
    rows = []
    ideal, former = record["plants"]["ideal"]["observations"], record["plants"]["burger"]["observations"]
    for i, (a, b, r) in enumerate(zip(ideal, former, first["observations"])):
        oid = a["id"].split("@")[0]
        at = [p["observations"][i]["holds"] for p in base["per_phase"]]
        rows.append([
            f"`{oid}`", READS[oid], f"**{verdict(a['holds'])}**", f"**{verdict(b['holds'])}**",
            f"**{verdict(r['holds'])}**: {FORMATS[oid](r['measured'])}",
            f"{', '.join(verdict(h) for h in at)} (**{base['held'][i]} of {len(at)}**)",
        ])  # fmt: skip
    n = len(ideal)
    held = [sum(r["holds"] is True for r in record["plants"][p]["observations"]) for p in ("ideal", "burger")]
    every = sum(h == len(base["phases"]) for h in base["held"])
    some = sum(h > 0 for h in base["held"])
    rows.append([
        "**hold**", f"of {n}", f"**{held[0]}**", f"**{held[1]}**",
        f"**{sum(r['holds'] is True for r in first['observations'])}**",
        f"**{every}** at every phase, {some} at one or more",
    ])  # fmt: skip
    return _table(head, rows)


def _t_conv_range(values: list) -> str:
    from .docblocks import seconds

    finite = sorted(v for v in values if v is not None and math.isfinite(v))
    if not finite:
        return "none"
    span = (
        seconds(finite[0])
        if seconds(finite[0]) == seconds(finite[-1])
        else f"{finite[0]:.2f} to {seconds(finite[-1])}"
    )
    return span if len(finite) == len(values) else f"{len(finite)}/{len(values)}: {span}"


def ros2_tconv_table(record: dict) -> str:
    """t_conv of every run on every ROS 2 plant over its phases (the range; k/n: converged at k of n)."""
    head = ["plant", "phases"] + [
        f"{p} {m[0]}" for p in ("P1", "P2", "P3", "P4") for m in ("sampling", "continuous")
    ]
    rows = []
    for name, v in record["ros2"]["variants"].items():
        cells = [
            _t_conv_range([p["measures"][f"{pre}/{mode}"]["t_conv"] for p in v["per_phase"]])
            for pre in ("P1", "P2", "P3", "P4") for mode in ("sampling", "continuous")
        ]  # fmt: skip
        rows.append([_short(name) if name != ROS2 else f"**{ROS2}**", str(len(v["phases"]))] + cells)
    return _table(head, rows)


def ros2_effects_table(record: dict) -> str:
    """At how many of its phases each observation holds on each ROS 2 plant (in bold where a
    verdict differs from the ROS 2 Burger's at the same phase); ideal's and the former model's
    verdicts for comparison."""
    from .observations import verdict

    variants = record["ros2"]["variants"]
    base = variants[ROS2]
    at = {p["phase"]: [r["holds"] for r in p["observations"]] for p in base["per_phase"]}
    n = len(base["held"])
    head = ["plant", "effect", *map(str, range(1, n + 1)), "hold at every phase"]
    rows = []
    for name in ("ideal", "burger"):
        obs = record["plants"][name]["observations"]
        rows.append([
            "burger-clamp" if name == "burger" else name, "the former comparison", *(verdict(r["holds"]) for r in obs),
            str(sum(r["holds"] is True for r in obs)),
        ])  # fmt: skip
    for name, v in variants.items():
        k = len(v["phases"])
        differs = [
            any(p["observations"][i]["holds"] != at[p["phase"]][i] for p in v["per_phase"]) for i in range(n)
        ]
        cells = [f"**{h}/{k}**" if d else f"{h}/{k}" for h, d in zip(v["held"], differs)]
        label = f"**{ROS2}**" if name == ROS2 else _short(name)
        rows.append([label, v["effect"], *cells, str(sum(h == k for h in v["held"]))])
    return _table(head, rows)


def ros2_changes_table(record: dict) -> str:
    """Each observation whose verdict on the ROS 2 Burger differs from the former model's, and the
    ROS 2 plants on which it is the former model's again at every phase."""
    from .observations import verdict

    rows = [
        [
            f"`{oid}`",
            verdict(c["burger-clamp"]),
            ", ".join(verdict(h) for h in c[ROS2]),
            "; ".join(_short(n) for n in c["back_with"]) or "none",
        ]  # fmt: skip
        for oid, c in record["ros2"]["changes"].items()
    ]
    phases = " / ".join(_ms(p) for p in record["ros2"]["phases"])
    return _table(
        [
            "observation",
            "burger-clamp",
            f"{ROS2} at {phases}",
            "burger-clamp's verdict again at every phase on",
        ],
        rows,
    )


def ros2_refused_table(record: dict) -> str:
    """The share of P1's wheel goals the servos refuse, per phase and mode, up to the stop."""
    rows = []
    for phase, modes in record["ros2"]["refused"].items():
        for mode, r in modes.items():
            rows.append([
                phase, mode, str(r["goals"]), str(r["refused"]), f"{100 * r['share']:.1f} %",
                f"{100 * r['share_right']:.1f} % / {100 * r['share_left']:.1f} %", f"{100 * r['ticks_with_a_refusal']:.1f} %",
            ])  # fmt: skip
    return _table(["motor phase", "P1 mode", "goals sent before the stop", "refused", "share", "right / left wheel",
                   "ticks with a refusal"], rows)  # fmt: skip


BLOCKS: dict[str, Callable[[dict], str]] = {
    "reproduce_paper:ros2_observations": ros2_observation_table,
    "reproduce_paper:ros2_changes": ros2_changes_table,
    "reproduce_paper:ros2_effects": ros2_effects_table,
    "reproduce_paper:ros2_tconv": ros2_tconv_table,
    "reproduce_paper:ros2_refused": ros2_refused_table,
}


def render(text: str, record: dict) -> str:
    """``text`` (docs/paper.md) with its ROS 2 blocks rendered from ``record``."""
    from .docblocks import replace

    for name, fn in BLOCKS.items():
        text = replace(text, name, fn(record))
    return text


def write(page: str = PAGE) -> None:
    """Rewrite the ROS 2 blocks of ``page`` from the committed record."""
    import os

    from .docblocks import ROOT, load_record

    path = os.path.join(ROOT, page)
    with open(path, encoding="utf-8") as fh:
        text = render(fh.read(), load_record())
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(
        description="the ROS 2 Burger's tables of docs/paper.md, from the committed record"
    )
    ap.add_argument("--write", action="store_true", help="rewrite them on the page (else print them)")
    if ap.parse_args().write:
        write()
    else:
        from .docblocks import load_record

        for name, fn in BLOCKS.items():
            print(f"{name}:\n{fn(load_record())}")

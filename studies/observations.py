"""The published observations of experiments 1 to 4 (docs/paper.md) and the rules that judge
them against simulated runs. Pure functions of numbers: ``judge`` takes, for one plant, the
measures of the eight runs (P1..P4, both modes: ``studies.paper.run_measures`` with the
simulator's t_conv, chattering and largest applied inputs) and returns one record per
observation, {"id", "claim", "holds", "measured"}.

holds is True, False, or None where the runs cannot decide (the runs it compares converge in
neither case). "A clearly more than B" means A > (1 + CLEAR) B: a difference of a few per cent is
not what a published figure shows.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Iterable

CLEAR = 0.05  # a comparison holds when it holds by more than 5 % of the smaller value
OFF_LINE_TOL = 0.05  # m: "along the pi/4 line" (benchmarks/targets.py's P1 check)
X2_OVER_X1 = 2.0  # "fast x1, then slow x2": x2 settles at least twice as late as x1
SETTLE_FRACTION = 0.1  # settled: within 10 % of the start's coordinate
INITIAL_STAGE = 10.0  # s: the first ten oscillation periods (eps = 1 s)
BOUND_SLACK = 1e-9  # relative: rounding of an input clipped to its bound
MODES = ("sampling", "continuous")

Runs = dict[str, dict[str, Any]]  # "P1/sampling" -> measures of that run


def clearly_more(a: float, b: float) -> bool | None:
    """a > (1 + CLEAR) b, with inf (not converged) the largest value; None if both are inf."""
    if math.isinf(a) and math.isinf(b):
        return None
    return a > (1 + CLEAR) * b


def all_of(values: Iterable[bool | None]) -> bool | None:
    """False if any is False, else None if any is None, else True."""
    values = list(values)
    if any(v is False for v in values):
        return False
    return None if any(v is None for v in values) else True


def _run(runs: Runs, preset: str, mode: str) -> dict[str, Any]:
    return runs[f"{preset}/{mode}"]


def _all_converge(runs: Runs, _) -> tuple[bool | None, dict]:
    out = {"not_converged": [k for k, r in runs.items() if not math.isfinite(r["t_conv"])]}
    return not out["not_converged"], out


def _p1_sampling_faster(runs: Runs, _) -> tuple[bool | None, dict]:
    s, c = _run(runs, "P1", "sampling")["t_conv"], _run(runs, "P1", "continuous")["t_conv"]
    return clearly_more(c, s), {"t_conv_sampling": s, "t_conv_continuous": c}


def _p1_more_curved(runs: Runs, _) -> tuple[bool | None, dict]:
    s, c = _run(runs, "P1", "sampling")["curvature"], _run(runs, "P1", "continuous")["curvature"]
    # compare the bend (length / chord - 1): a straight path has none
    return clearly_more(s - 1, c - 1), {"length_over_chord_sampling": s, "length_over_chord_continuous": c}


def _p1_on_diagonal(runs: Runs, _) -> tuple[bool | None, dict]:
    r = _run(runs, "P1", "continuous")
    return r["off_line"] <= OFF_LINE_TOL, {"off_line_m": r["off_line"], "off_line_raw_m": r["off_line_raw"]}


def _p2_more_chattering(runs: Runs, _) -> tuple[bool | None, dict]:
    out, verdicts = {}, []
    for mode in MODES:
        p1, p2 = _run(runs, "P1", mode)["chattering"], _run(runs, "P2", mode)["chattering"]
        out[f"chattering_P1_{mode}"], out[f"chattering_P2_{mode}"] = p1, p2
        verdicts.append(clearly_more(p2, p1))
    return all_of(verdicts), out


def _p2_slower(runs: Runs, _) -> tuple[bool | None, dict]:
    out, verdicts, rel = {}, [], {}
    for mode in MODES:
        p1, p2 = _run(runs, "P1", mode)["t_conv"], _run(runs, "P2", mode)["t_conv"]
        out[f"t_conv_P1_{mode}"], out[f"t_conv_P2_{mode}"] = p1, p2
        verdicts.append(clearly_more(p2, p1))
        # p2 / p1 - 1 with inf for "not converged": inf where only P1 converges, -1 where only
        # P2 does, nan (undecided) where neither does
        rel[mode] = p2 / p1 - 1 if math.isfinite(p1) or math.isfinite(p2) else math.nan
        out[f"lengthening_{mode}"] = rel[mode]
    rc, rs = rel["continuous"], rel["sampling"]
    undecided = math.isnan(rc) or math.isnan(rs) or (math.isinf(rc) and math.isinf(rs))
    more_so = None if undecided else rc > rs
    return all_of(verdicts + [more_so]), out


def _x1_then_x2(preset: str) -> Callable:
    def rule(runs: Runs, _) -> tuple[bool | None, dict]:
        out, verdicts = {}, []
        for mode in MODES:
            r = _run(runs, preset, mode)
            out[f"t_x1_{mode}"], out[f"t_x2_{mode}"] = r["t_x1"], r["t_x2"]
            verdicts.append(None if math.isinf(r["t_x1"]) and math.isinf(r["t_x2"]) else r["t_x2"] >= X2_OVER_X1 * r["t_x1"])
        return all_of(verdicts), out

    return rule


def _sampling_slower(preset: str) -> Callable:
    def rule(runs: Runs, _) -> tuple[bool | None, dict]:
        s, c = _run(runs, preset, "sampling")["t_conv"], _run(runs, preset, "continuous")["t_conv"]
        return clearly_more(s, c), {"t_conv_sampling": s, "t_conv_continuous": c}

    return rule


def _inputs_within_bounds(runs: Runs, bounds: tuple[float, float]) -> tuple[bool | None, dict]:
    u1 = max(r["max_u1"] for r in runs.values())
    u2 = max(r["max_u2"] for r in runs.values())
    out = {
        "max_u1": u1, "max_u2": u2, "bound_u1": bounds[0], "bound_u2": bounds[1],
        "raw_max_u1": max(r["raw_max_u1"] for r in runs.values()),
        "raw_max_u2": max(r["raw_max_u2"] for r in runs.values()),
    }  # fmt: skip
    return u1 <= bounds[0] * (1 + BOUND_SLACK) and u2 <= bounds[1] * (1 + BOUND_SLACK), out


def _less_zigzag(runs: Runs, _) -> tuple[bool | None, dict]:
    out, verdicts = {}, []
    for mode in MODES:
        v1 = _run(runs, "P1", mode)["zigzag"]
        out[f"zigzag_P1_{mode}"] = v1
        for preset in ("P3", "P4"):
            va = _run(runs, preset, mode)["zigzag"]
            out[f"zigzag_{preset}_{mode}"] = va
            verdicts.append(clearly_more(v1, va))
    return all_of(verdicts), out


# (id, claim, rule); the rule gets the runs and the input bounds (max_linear, max_angular)
OBSERVATIONS: tuple[tuple[str, str, Callable], ...] = (
    (
        "all_converge",
        "every experiment reaches its tolerance in both modes (the published comparisons of convergence times presuppose it)",
        _all_converge,
    ),
    ("P1.sampling_faster", "P1: the sampling loop converges faster than the continuous one", _p1_sampling_faster),
    ("P1.sampling_more_curved", "P1: the sampling path is more curved than the continuous one", _p1_more_curved),
    (
        "P1.continuous_along_diagonal",
        "P1 continuous: straight along the pi/4 line after a third of the distance",
        _p1_on_diagonal,
    ),
    ("P2.more_chattering", "P2 chatters more than P1, in both modes", _p2_more_chattering),
    (
        "P2.slower",
        "P2 converges later than P1 in both modes, more so in continuous mode",
        _p2_slower,
    ),
    ("P3.x1_then_x2", "P3: x1 converges fast, then x2 (sideways) slowly, in both modes", _x1_then_x2("P3")),
    ("P4.x1_then_x2", "P4: x1 converges fast, then x2 (sideways) slowly, in both modes", _x1_then_x2("P4")),
    ("P3.sampling_slower", "P3: the sampling loop is slower than the continuous one", _sampling_slower("P3")),
    ("P4.sampling_slower", "P4: the sampling loop is slower than the continuous one", _sampling_slower("P4")),
    ("inputs_within_bounds", "every applied input stays within |u1| <= 0.22 m/s, |u2| <= 2.84 rad/s", _inputs_within_bounds),
    (
        "less_zigzag_with_valpha",
        "the initial stage zigzags less with V_alpha (P3, P4) than with V_1 (P1), in both modes",
        _less_zigzag,
    ),
)  # fmt: skip


def judge(runs: Runs, bounds: tuple[float, float], plant: str) -> list[dict[str, Any]]:
    """One record per published observation on one plant: {"id": "<observation>@<plant>",
    "claim", "holds" (True / False / None), "measured" (the numbers the rule compared)}.
    ``runs`` maps "P1/sampling", ..., "P4/continuous" to a run's measures (t_conv,
    chattering, max_u1, max_u2 and those of ``studies.paper.run_measures``)."""
    missing = [f"{p}/{m}" for p in ("P1", "P2", "P3", "P4") for m in MODES if f"{p}/{m}" not in runs]
    if missing:
        raise KeyError(f"judge needs every preset in both modes; missing {missing}")
    out = []
    for oid, claim, rule in OBSERVATIONS:
        holds, measured = rule(runs, bounds)
        out.append({"id": f"{oid}@{plant}", "claim": claim, "holds": holds, "measured": measured})
    return out


def verdict(holds: bool | None) -> str:
    """holds as a table cell: yes, no, undecided."""
    return {True: "yes", False: "no", None: "undecided"}[holds]


def observation_id(record: dict[str, Any]) -> str:
    """The observation of a record, without its plant ("P1.sampling_faster@ideal" -> "P1.sampling_faster")."""
    return record["id"].split("@")[0]


def over_seeds(judged: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """The judgements of one plant's seeds (each ``judge``'s list, same order) as one: holds by
    ``all_of`` the seeds, "measured" {"holds": [per seed], "per_seed": [measured per seed]}."""
    if not judged:
        raise ValueError("over_seeds needs at least one seed's judgement")
    out = []
    for records in zip(*judged):
        ids = {r["id"] for r in records}
        if len(ids) != 1:
            raise ValueError(f"the seeds' judgements are not of the same observations: {sorted(ids)}")
        out.append({
            "id": records[0]["id"], "claim": records[0]["claim"], "holds": all_of(r["holds"] for r in records),
            "measured": {"holds": [r["holds"] for r in records], "per_seed": [r["measured"] for r in records]},
        })  # fmt: skip
    return out


def restorers(baseline: list[dict[str, Any]], variants: dict[str, list[dict[str, Any]]]) -> dict[str, list[str]]:
    """For each observation that does not hold on the baseline plant (False or undecided), the
    variant plants on which it holds, in the order given."""
    out = {}
    for i, record in enumerate(baseline):
        if record["holds"] is True:
            continue
        oid = observation_id(record)
        names = []
        for name, records in variants.items():
            if observation_id(records[i]) != oid:
                raise ValueError(f"variant {name!r}: record {i} is {records[i]['id']!r}, expected {oid!r}")
            if records[i]["holds"] is True:
                names.append(name)
        out[oid] = names
    return out

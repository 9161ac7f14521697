"""The table that decides (docs/results.md, "Laws, each tuned"): each law on the default robot in
the field, 4 seeds, from ring32 and from a held-out start set: the gradient-flow law of the shipped
V file, and each peer (Astolfi, Aicardi, the graceful law) at its default gains and as
``lyapopt tune --law NAME`` tuned it (examples/peers/NAME.json) on the objective the shipped file
was tuned on. Not a timing benchmark: closed-loop results.

    python benchmarks/law_table.py [--V examples/tuned.json] [--peers examples/peers] [--tune-budget 0]
                                   [--seeds 4] [--T 60] [--out benchmarks/records/law_table.json]

``--also FILE`` (repeatable; ``examples/families/sos.json`` and ``quadratic.json`` are always among them where they exist)
adds a row of the gradient law with another V file, tuned on the same objective with another V
family (``lyapopt tune --family sos``). Every row runs the shipped file's stop rule. ``--tune-budget S`` > 0 first runs ``lyapopt tune --law NAME --budget-s S`` for each peer and writes
its file into ``--peers``. Every row pools seeds x starts: converged, median and worst t_conv, the
share of runs that rest inside the tolerance, and the median ratio to the rotate-drive-rotate
reference; per seed the converged count. The held-out set is 32 positions uniform in the annulus
0.1 to 1 m around the goal with uniform headings (benchmarks/unseen_starts.py, seed 1).
Prints a table and, as the last line, one JSON object.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PEERS = ("astolfi", "aicardi", "graceful")


def tune_peer(law: str, budget: float, out: str) -> None:
    """``lyapopt tune --law law`` on its defaults, its peer file written to ``out``."""
    command = [sys.executable, "-m", "lyapopt_cli", "tune", "--law", law, "--budget-s", f"{budget:g}", "--out", out, "--force"]
    print("running", " ".join(command[2:]), flush=True)
    subprocess.run(command, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)


def peer_figures(law: str, gains, spec, robot, starts: np.ndarray, seeds, horizon: float) -> list[dict]:
    """Per seed, the summary (``controllers.evaluation.summary``) of a peer from every start on
    ``robot`` with the shipped file's period, tolerances and stop rule."""
    from controllers.evaluation import summary
    from controllers.reference import reference_times
    from controllers.tune import Objective
    from controllers.tune.peers import evaluate_law

    reference = reference_times(starts, robot)["rotate_drive_rotate"]
    out = []
    for seed in seeds:
        objective = Objective(
            starts=starts, horizon=horizon, dt_ctrl=spec.period, tol_position=spec.tol_position,
            tol_heading=spec.tol_heading, robots=(robot,), stop=spec.stop, controller_profile=spec.profile, seed=seed,
        )  # fmt: skip
        ev = evaluate_law(objective, law, type(gains)(*(np.array([g]) for g in gains)), horizon)
        metrics = {k: np.asarray(getattr(ev, k))[0] for k in ("t_conv", "chattering", "max_u1", "max_u2", "t_stop", "final_error", "final_heading")}
        out.append({"seed": seed, "metrics": metrics, "summary": summary(metrics, reference, (spec.tol_position, spec.tol_heading))})
    return out


def pooled(per_seed: list[dict], reference: np.ndarray, tol) -> dict:
    from controllers.evaluation import summary

    joined = {k: np.concatenate([s["metrics"][k] for s in per_seed]) for k in per_seed[0]["metrics"]}
    row = summary(joined, np.tile(reference, len(per_seed)), tol)
    row["runs"] = row.pop("starts")
    row["per_seed_converged"] = [int(s["summary"]["converged"]) for s in per_seed]
    return row


def law_rows(laws: dict, start_sets: dict, vf, spec, robot, seeds, horizon: float) -> list[dict]:
    """One pooled row per law and start set, printed as it is measured; ``laws`` maps a row name
    to None (the V file's own gradient law) or to (law, gains)."""
    from controllers.evaluation import evaluate_file
    from controllers.reference import reference_times

    tol = (spec.tol_position, spec.tol_heading)
    rows = []
    for name, law in laws.items():
        for set_name, starts in start_sets.items():
            reference = reference_times(starts, robot)["rotate_drive_rotate"]
            if law is None or law[0] == "gradient":
                ev = evaluate_file(vf if law is None else law[1], starts, seeds, robot=robot, horizon=horizon)
                per_seed = [{"metrics": r.metrics, "summary": s} for r, s in zip(ev.runs, ev.per_seed())]
            else:
                per_seed = peer_figures(*law, spec, robot, starts, seeds, horizon)
            row = {"law": name, "starts": set_name, **pooled(per_seed, reference, tol)}
            if law is not None and law[0] != "gradient":
                row["gains"] = dict(law[1]._asdict())
            elif law is not None:
                row["V"] = law[1].path
            rows.append(row)
            print(
                f"{name:22s} {set_name:9s} {row['converged']:3d}/{row['runs']} per seed {row['per_seed_converged']}  "
                f"median {row['median_t_conv']:.3f} s  worst {row['worst_t_conv']:.3f} s  "
                f"inside {100 * row['stops_inside']:.1f} %  ratio {row['median_ratio']:.3f}",
                flush=True,
            )
    return rows


def main() -> None:
    import lyapopt

    lyapopt.configure()
    from _output import emit, with_controller  # benchmarks/, the script's folder, is on sys.path
    from unseen_starts import unseen_starts

    from controllers.evaluation import plant_profile
    from controllers.laws import LAWS
    from controllers.spec import file_spec, load_peer
    from controllers.starts import ring32
    from lyapopt import vfile
    from lyapopt.jsonsafe import json_safe
    from lyapopt.stoprule import stop_rule_json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--V", default="examples/tuned.json")
    ap.add_argument(
        "--also", action="append", default=["examples/families/sos.json", "examples/families/quadratic.json"],
        help="another V file of the gradient law (another V family), a row 'gradient, FAMILY V (tuned)' each",
    )  # fmt: skip
    ap.add_argument("--peers", default="examples/peers")
    ap.add_argument("--tune-budget", type=float, default=0.0)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--T", type=float, default=60.0)
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    if args.tune_budget > 0:
        os.makedirs(args.peers, exist_ok=True)
        for law in PEERS:
            tune_peer(law, args.tune_budget, os.path.join(args.peers, f"{law}.json"))
    vf = vfile.load(args.V)
    spec = file_spec(vf)
    robot = plant_profile(vf, field=True)
    seeds = tuple(range(args.seeds))
    tol = (spec.tol_position, spec.tol_heading)
    start_sets = {"ring32": ring32(), "held-out": unseen_starts(32, 1)}
    laws = {"gradient (shipped)": None}
    others = {}
    for path in dict.fromkeys(args.also):  # each once
        if os.path.exists(path):
            other = with_controller(vfile.load(path), stop=stop_rule_json(spec.stop))  # every law: the shipped file's stop rule
            laws[f"gradient, {other.family.name} V (tuned)"] = ("gradient", other)
            others[path] = other.family.name
    for law in PEERS:
        laws[f"{law} (default)"] = (law, LAWS[law].default_gains)
        path = os.path.join(args.peers, f"{law}.json")
        if os.path.exists(path):
            laws[f"{law} (tuned)"] = (law, load_peer(path).gains)
    rows = law_rows(laws, start_sets, vf, spec, robot, seeds, args.T)
    record = {
        "V": args.V, "also": others, "robot": robot.name, "seeds": list(seeds), "horizon": args.T,
        "tol_position": tol[0], "tol_heading": tol[1], "rows": rows,
    }  # fmt: skip
    emit(json_safe(record), args.out)


if __name__ == "__main__":
    main()

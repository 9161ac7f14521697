"""The published experiments 1 to 4 against the model (docs/paper.md). Not a timing benchmark: closed-loop results.

P1..P4 in both modes from the published start, with the published gains, tolerances and stop
rule (stop at once), at the published controller period (0.5 ms), 400 s, on the ideal box and
on the default ``burger`` profile; each published observation judged on both
(``controllers.observations``); then every observation judged again on plants that differ from
these by one physical effect (the driver's truncation, the wheel quantum, the per-wheel clamp,
the wheels' acceleration, the controller period, motion-capture noise), to see which effect
restores the observations the model disagrees with. The runs are noise-free (one run each);
the noisy plant is run with seeds 0..3.

Full mode (the default) also writes one figure per experiment, docs/figures/experimentN.png.
``--quick`` leaves out the figures, the 0.1 ms plants and the noisy plant; the runs it keeps are
the same as in full mode.

    python benchmarks/reproduce_paper.py [--quick] [--out FILE.json] [--figures DIR]

Progress goes to stderr; stdout has a table and, as its last line, one JSON object
{"observations": [{"id", "claim", "holds", "measured"}], "figures": [paths in the repository]}.
``--out`` writes every number (benchmarks/records/reproduce_paper.json is the full run's).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DT = 5e-4  # s, the published controller period ("about 0.5 ms")
FINE_DT = 1e-4  # s
HORIZON = 400.0  # s: P1 and P2 continuous on the box converge at about 270 s
SEEDS = (0, 1, 2, 3)
MOCAP_NOISE = (1e-4, 1e-3)  # m, rad: a motion-capture pose's noise


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def plants(quick: bool) -> dict[str, dict]:
    """The plants judged: name -> {"robot", "dt", "seeds", "what"}; the first two are the
    published comparison, each other one differs from ideal or burger by one effect."""
    from controllers.profiles import BURGER, IDEAL

    q = BURGER.wheel_quantum
    p = {
        "ideal": (IDEAL, DT, "the box |u1| <= 0.22, |u2| <= 2.84, nothing else"),
        "burger": (BURGER, DT, "the default profile: truncation 0.01, wheel clamp 0.2097 m/s, quantum, wheels 1 m/s^2"),
        "burger, no truncation": (BURGER.replace(truncate=0.0), DT, "without the driver's truncation to 0.01"),
        "burger, no wheel quantum": (BURGER.replace(wheel_quantum=0.0), DT, "without the firmware's whole wheel units"),
        "burger, no truncation, no quantum": (
            BURGER.replace(truncate=0.0, wheel_quantum=0.0), DT, "without either dead zone"
        ),
        "burger, no wheel clamp": (BURGER.replace(wheel_limit=None), DT, "without the per-wheel clamp"),
        "burger, instant wheels": (BURGER.replace(wheel_acceleration=None), DT, "burger-instant"),
        **{
            f"burger, wheels {a:g} m/s^2": (BURGER.replace(wheel_acceleration=a), DT, "slower wheels")
            for a in (0.3, 0.4, 0.5, 0.6)
        },
        "ideal + truncation": (IDEAL.replace(truncate=0.01), DT, "the box with the driver's truncation"),
        "ideal + wheel quantum": (IDEAL.replace(wheel_quantum=q), DT, "the box with whole wheel units"),
        "ideal + wheel clamp": (IDEAL.replace(wheel_limit=BURGER.wheel_limit), DT, "the box with the per-wheel clamp"),
        "ideal + wheels 1 m/s^2": (IDEAL.replace(wheel_acceleration=1.0), DT, "the box with burger's wheels"),
    }
    out = {name: {"robot": r.replace(name=name), "dt": dt, "seeds": (0,), "what": what} for name, (r, dt, what) in p.items()}
    if not quick:
        for base, r in (("ideal", IDEAL), ("burger", BURGER)):
            out[f"{base}, 0.1 ms"] = {"robot": r, "dt": FINE_DT, "seeds": (0,), "what": "controller period 0.1 ms"}
        noisy = BURGER.replace(name="burger + mocap noise", pose_noise=MOCAP_NOISE[0], pose_heading_noise=MOCAP_NOISE[1])
        out["burger + mocap noise"] = {
            "robot": noisy, "dt": DT, "seeds": SEEDS, "what": "pose noise 0.1 mm, 0.001 rad (seeds 0..3)",
        }  # fmt: skip
    return out


def flow_of(preset: str) -> dict:
    """The gradient-flow path of the preset's V from its start, x' = -gamma grad V, and its
    error against the closed form exp(-2 gamma P t) x0 (P diagonal for V_alpha)."""
    from controllers.paper import gradient_flow, values_along
    from controllers.presets import get_preset
    from lyapopt.candidates import VALPHA

    p = get_preset(preset)
    params = p.valpha_params()
    t, x = gradient_flow(VALPHA.V, params, p.x0, HORIZON, 4000, gamma=p.gamma)
    diag = np.array([p.alpha, 1 / p.alpha, p.alpha])
    exact = np.asarray(p.x0)[None, :] * np.exp(-2 * p.gamma * diag[None, :] * t[:, None])
    return {
        "t": t, "x": x, "V": values_along(VALPHA.V, params, x),
        "label": "gradient flow x' = -gamma grad V", "max_error": float(np.abs(x - exact).max()),
    }  # fmt: skip


def judged_plant(spec: dict) -> dict:
    """Every run on one plant, measured and judged (noisy plants: once per seed)."""
    from controllers.observations import judge, over_seeds
    from controllers.paper import measures_of, simulate_experiments

    robot = spec["robot"]
    per_seed, keep = [], None
    for seed in spec["seeds"]:
        runs = simulate_experiments(robot, dt_ctrl=spec["dt"], horizon=HORIZON, seed=seed)
        measures = measures_of(runs, horizon=HORIZON)
        per_seed.append({"measures": measures, "observations": judge(measures, (robot.max_linear, robot.max_angular), robot.name)})
        keep = runs if keep is None else keep
    out = {"what": spec["what"], "dt_ctrl": spec["dt"], "seeds": list(spec["seeds"]), "profile": robot.to_json()}
    if len(per_seed) == 1:
        out.update(per_seed[0])
    else:
        out["per_seed"] = [s["measures"] for s in per_seed]
        out["observations"] = over_seeds([s["observations"] for s in per_seed])
    return out, keep


def figure(preset: str, number: int, runs_by_plant: dict, flow: dict, directory: str) -> str:
    from controllers.paper import values_along
    from controllers.plots import plot_experiment
    from controllers.presets import get_preset
    from controllers.profiles import IDEAL
    from lyapopt.candidates import VALPHA

    p = get_preset(preset)
    columns = []
    for plant in ("ideal", "burger"):
        for mode in ("sampling", "continuous"):
            run = runs_by_plant[plant][f"{preset}/{mode}"]
            tr = run["trajectory"]
            columns.append({
                "label": f"{plant}, {mode}", "t": tr["t"], "x": tr["x"], "u": tr["u"],
                "V": values_along(VALPHA.V, p.valpha_params(), tr["x"]), "t_conv": run["metrics"]["t_conv"],
            })  # fmt: skip
    path = os.path.join(directory, f"experiment{number}.png")
    title = (
        f"Experiment {number}: {preset} (V_{p.alpha:g}, k1 = {p.k1:.4g}, k2 = {p.k2:.4g}, gamma = {p.gamma:g}, "
        f"eps = 1 s, tolerance {p.tol_position * 1e3:g} mm), controller period {DT * 1e3:g} ms, stop at once; "
        "dashed: the gradient-flow path (its shape; V along it on the flow's own time)"
    )
    plot_experiment(path, title, columns, flow, IDEAL)
    return os.path.relpath(path, ROOT)


def table(observations: dict[str, list[dict]]) -> str:
    from controllers.observations import verdict

    ideal, burger = observations["ideal"], observations["burger"]
    lines = ["| observation | ideal | burger |", "|---|---|---|"]
    for a, b in zip(ideal, burger):
        lines.append(f"| {a['id'].split('@')[0]} | {verdict(a['holds'])} | {verdict(b['holds'])} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="no figures, no 0.1 ms plants, no noisy plant")
    ap.add_argument("--out", help="write every number to this JSON file")
    ap.add_argument("--figures", default=os.path.join(ROOT, "docs", "figures"), help="where full mode writes the figures")
    args = ap.parse_args()
    import lyapopt

    lyapopt.configure()
    from controllers import observations as obs
    from controllers.observations import restorers
    from controllers.presets import PRESETS
    from lyapopt.jsonsafe import json_safe

    t0 = time.perf_counter()
    doc: dict = {
        "settings": {
            "dt_ctrl": DT, "fine_dt_ctrl": FINE_DT, "horizon": HORIZON, "stop": "immediate (the published rule)",
            "quick": args.quick, "mocap_noise": list(MOCAP_NOISE),
            "presets": {name: p._asdict() for name, p in PRESETS.items()},
            "judgement": {
                "clear": obs.CLEAR, "off_line_tol": obs.OFF_LINE_TOL, "x2_over_x1": obs.X2_OVER_X1,
                "settle_fraction": obs.SETTLE_FRACTION, "initial_stage": obs.INITIAL_STAGE,
            },
        },
        "plants": {},
    }  # fmt: skip
    kept = {}
    for name, spec in plants(args.quick).items():
        t = time.perf_counter()
        doc["plants"][name], runs = judged_plant(spec)
        if name in ("ideal", "burger"):
            kept[name] = runs
        log(f"{name}: {time.perf_counter() - t:.1f} s")
    observations = {name: doc["plants"][name]["observations"] for name in ("ideal", "burger")}
    doc["restored_by"] = {
        base: restorers(doc["plants"][base]["observations"], {
            n: p["observations"] for n, p in doc["plants"].items() if n.startswith(base) and n != base
        })
        for base in ("ideal", "burger")
    }  # fmt: skip
    flows = {}
    for preset in ("P1", "P2", "P3", "P4"):
        flows[preset] = flow_of(preset)
    doc["gradient_flow_error"] = {p: f["max_error"] for p, f in flows.items()}
    figures = []
    if not args.quick:
        os.makedirs(args.figures, exist_ok=True)
        for number, preset in enumerate(("P1", "P2", "P3", "P4"), 1):
            figures.append(figure(preset, number, kept, flows[preset], args.figures))
            log(f"wrote {figures[-1]}")
    doc["figures"] = figures
    doc["seconds"] = round(time.perf_counter() - t0, 1)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(json_safe(doc), fh, indent=1, sort_keys=False)
            fh.write("\n")
        log(f"wrote {args.out}")
    print(table(observations))
    print(f"\n{doc['seconds']} s")
    last = {"observations": observations["ideal"] + observations["burger"], "figures": figures}
    print(json.dumps(json_safe(last)))


if __name__ == "__main__":
    main()

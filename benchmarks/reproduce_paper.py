"""The published experiments 1 to 4 against the model (docs/paper.md). Not a timing benchmark: closed-loop results.

P1..P4 in both modes from the published start, with the published gains, tolerances and stop
rule (stop at once), at the published controller period (0.5 ms), 400 s, each published
observation judged (``studies.observations``) on three plants:

* ``ideal``, the box;
* the former model ``burger-clamp`` (truncation, the per-wheel clamp at 265 units, no motor loop),
  the controller saturating with it; kept in the record under its former name ``burger``, which
  ``studies.docblocks`` and docs/results.md read;
* the Burger as ROS 2 drives it (``burger``: the OpenCR ROS 2 firmware's body constraint, 50 Hz
  motor loop and the servo's refusal) as the published node ran it: the controller saturating
  only to the box (``BOX``), stopping at once, the motor loop at the phases ``PHASES``.

Then every observation is judged again on plants that differ from these by one physical effect:
on the former model as before (the driver's truncation, the wheel quantum, the per-wheel clamp,
the wheels' acceleration, the controller period, motion-capture noise), and on the ROS 2 Burger
at each phase (``ROS2_VARIANTS``): one firmware effect removed at a time, and the further effects
of the published setup (a sampling interval restarted by the node's clock, command latency and
jitter, a marker ahead of the axle), to see which effect explains each change and which brings
the observations back. Also the share of P1's wheel goals the servos refuse.

Full mode (the default) also writes one figure per experiment, docs/figures/experimentN.png.
``--quick`` leaves out the figures, the 0.1 ms plants and the noisy plant, and runs the ROS 2
variants at phase 0 only; the runs it keeps are the same as in full mode.

    python benchmarks/reproduce_paper.py [--quick] [--out FILE.json] [--figures DIR]

Progress goes to stderr; stdout has a table and, as its last line, one JSON object
{"observations": [{"id", "claim", "holds", "measured"}], "figures": [paths in the repository]}.
``--out`` writes every number (benchmarks/records/reproduce_paper.json is the full run's);
``python -m studies.paper --write`` renders its ROS 2 tables into docs/paper.md.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # studies/ sits beside benchmarks/

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DT = 5e-4  # s, the published controller period ("about 0.5 ms")
FINE_DT = 1e-4  # s
HORIZON = 400.0  # s: P1 and P2 continuous on the box converge at about 270 s
SEEDS = (0, 1, 2, 3)
MOCAP_NOISE = (1e-4, 1e-3)  # m, rad: a motion-capture pose's noise
PHASES = (0.0, 0.005, 0.010, 0.015)  # s, the ROS 2 motor loop's offsets from the controller's clock
ROS2 = "ROS 2 burger"


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def plants(quick: bool) -> dict[str, dict]:
    """The plants of the former model: name -> {"robot", "dt", "seeds", "what"}; the first two are
    the former comparison (``burger`` is ``burger-clamp``), each other one differs from ideal or
    burger-clamp by one effect. The controller saturates with the plant's own profile."""
    from controllers.profiles import BURGER_CLAMP, IDEAL

    former = BURGER_CLAMP
    q = former.wheel_quantum
    p = {
        "ideal": (IDEAL, DT, "the box |u1| <= 0.22, |u2| <= 2.84, nothing else"),
        "burger": (former, DT, "the former model burger-clamp: truncation 0.01, wheel clamp 0.2097 m/s, quantum, wheels 1 m/s^2"),
        "burger, no truncation": (former.replace(truncate=0.0), DT, "without the driver's truncation to 0.01"),
        "burger, no wheel quantum": (former.replace(wheel_quantum=0.0), DT, "without the firmware's whole wheel units"),
        "burger, no truncation, no quantum": (
            former.replace(truncate=0.0, wheel_quantum=0.0), DT, "without either dead zone"
        ),
        "burger, no wheel clamp": (former.replace(wheel_limit=None), DT, "without the per-wheel clamp"),
        "burger, instant wheels": (former.replace(wheel_acceleration=None), DT, "burger-clamp with instant wheels"),
        **{
            f"burger, wheels {a:g} m/s^2": (former.replace(wheel_acceleration=a), DT, "slower wheels")
            for a in (0.3, 0.4, 0.5, 0.6)
        },
        "ideal + truncation": (IDEAL.replace(truncate=0.01), DT, "the box with the driver's truncation"),
        "ideal + wheel quantum": (IDEAL.replace(wheel_quantum=q), DT, "the box with whole wheel units"),
        "ideal + wheel clamp": (IDEAL.replace(wheel_limit=former.wheel_limit), DT, "the box with the per-wheel clamp"),
        "ideal + wheels 1 m/s^2": (IDEAL.replace(wheel_acceleration=1.0), DT, "the box with burger's wheels"),
    }
    out = {name: {"robot": r.replace(name=name), "dt": dt, "seeds": (0,), "what": what} for name, (r, dt, what) in p.items()}
    if not quick:
        for base, r in (("ideal", IDEAL), ("burger", former)):
            out[f"{base}, 0.1 ms"] = {"robot": r, "dt": FINE_DT, "seeds": (0,), "what": "controller period 0.1 ms"}
        noisy = former.replace(name="burger + mocap noise", pose_noise=MOCAP_NOISE[0], pose_heading_noise=MOCAP_NOISE[1])
        out["burger + mocap noise"] = {
            "robot": noisy, "dt": DT, "seeds": SEEDS, "what": "pose noise 0.1 mm, 0.001 rad (seeds 0..3)",
        }  # fmt: skip
    return out


def box():
    """The profile the published node saturated with: the box 0.22 m/s, 2.84 rad/s, nothing else."""
    from controllers.profiles import IDEAL

    return IDEAL.replace(name="box")


def ros2_variants(quick: bool) -> dict[str, dict]:
    """The ROS 2 Burger as the published node ran it (the first) and the plants that differ from
    it by one effect: name -> {"robot", "controller" (the profile it saturates with), "options"
    (simulate_experiments' marker, jitter, sampling_restart), "phases", "effect", "what"}. Each is
    run at every phase of ``PHASES`` (``--quick``: the variants at 0 only), those without a motor
    loop (which have no phase) at 0 only: an observation holds on a plant where it holds at every
    phase it runs at."""
    from controllers.profiles import BURGER, BURGER_WHEEL_LIMIT

    b, ctrl = BURGER, box()
    no_refusal = {"servo_limit": None, "wheel_limit": BURGER_WHEEL_LIMIT}  # the board clamps at 265 units instead
    no_body = {"body_max_linear": None, "body_max_angular": None}
    every = PHASES
    some = PHASES[:1] if quick else PHASES
    v = {
        ROS2: (b, ctrl, {}, every, "base", "burger (ROS 2 firmware), the controller saturating to the box only"),
        f"{ROS2}, no refusal": (
            b.replace(**no_refusal), ctrl, {}, some, "firmware",
            "the servo accepts every goal; the board clamps each wheel to 265 units instead",
        ),
        f"{ROS2}, no motor loop": (b.replace(motor_period=0.0, motor_phase=0.0), ctrl, {}, (0.0,), "firmware",
                                   "the goals follow every command (no 50 Hz sample and hold)"),
        f"{ROS2}, no body constraint": (b.replace(**no_body), ctrl, {}, some, "firmware",
                                        "without the firmware's 0.2108 m/s, 2.635 rad/s"),
        f"{ROS2}, no truncation": (b.replace(truncate=0.0), ctrl, {}, some, "firmware", "without the driver's truncation to 0.01"),
        f"{ROS2}, no motor loop, no refusal": (b.replace(motor_period=0.0, **no_refusal), ctrl, {}, (0.0,), "firmware, two",
                                               "two of the three firmware effects removed"),
        f"{ROS2}, no motor loop, no body constraint": (b.replace(motor_period=0.0, **no_body), ctrl, {}, (0.0,),
                                                       "firmware, two", "two of the three firmware effects removed"),
        f"{ROS2}, no refusal, no body constraint": (b.replace(**no_refusal, **no_body), ctrl, {}, some, "firmware, two",
                                                    "two of the three firmware effects removed"),
        f"{ROS2}, no firmware effect": (b.replace(motor_period=0.0, **no_refusal, **no_body), ctrl, {}, (0.0,),
                                        "firmware, all three", "burger-clamp, the controller saturating to the box only"),
        f"{ROS2}, the project's controller": (b, None, {}, some, "controller",
                                              "the controller saturating with the plant's profile (wheel limit, accepted goals)"),
        f"{ROS2}, sampling restart on time": (b, ctrl, {"sampling_restart": 0.0}, some, "published setup",
                                              "a(x) refreshed once t - t_refresh >= eps at an update"),
        f"{ROS2}, sampling restart 0.25 ms late": (b, ctrl, {"sampling_restart": DT / 2}, some, "published setup",
                                                   "... >= eps + 0.25 ms: every 2001 updates, 1.0005 s"),
        f"{ROS2}, sampling restart 10 ms late": (b, ctrl, {"sampling_restart": 0.01}, some, "published setup",
                                                 "... >= eps + 10 ms: about every 1.01 s"),
        **{
            f"{ROS2}, latency {1e3 * lat:g} ms": (b.replace(command_latency=lat), ctrl, {}, some, "published setup",
                                                  "the command reaches the robot that much later")
            for lat in (0.01, 0.02, 0.03)
        },
        f"{ROS2}, latency 20 +- 10 ms": (b.replace(command_latency=0.02), ctrl, {"jitter": 0.01}, some, "published setup",
                                         "each command's delay uniform in [10, 30] ms; the robot acts on the last to arrive"),
        **{
            f"{ROS2}, marker {1e2 * m:g} cm ahead": (b, ctrl, {"marker": m}, some, "published setup",
                                                     "the pose measured that far ahead of the axle (seen, stopped on, judged)")
            for m in (0.03, 0.05)
        },
    }  # fmt: skip
    return {
        name: {"robot": r, "controller": c, "options": o, "phases": ph, "effect": e, "what": w}
        for name, (r, c, o, ph, e, w) in v.items()
    }


def flow_of(preset: str) -> dict:
    """The gradient-flow path of the preset's V from its start, x' = -gamma grad V, and its
    error against the closed form exp(-2 gamma P t) x0 (P diagonal for V_alpha)."""
    from controllers.presets import get_preset
    from lyapopt.candidates import VALPHA
    from studies.paper import gradient_flow, values_along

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
    """Every run on one plant of the former model, measured and judged (noisy plants: once per seed)."""
    from studies.observations import judge, over_seeds
    from studies.paper import measures_of, simulate_experiments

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


def phase_name(name: str, phase: float) -> str:
    return f"{name}, phase {1e3 * phase:g} ms"


def judged_variant(name: str, spec: dict) -> tuple[dict, dict]:
    """A ROS 2 plant at each of its phases, measured and judged; over the phases an observation
    holds where it holds at every one (``over_seeds``), and ``held`` counts the phases at which
    each holds. Returns (the record's entry, the runs at the first phase)."""
    from studies.observations import judge, over_seeds
    from studies.paper import measures_of, simulate_experiments

    per_phase, keep = [], None
    for phase in spec["phases"]:
        robot = spec["robot"].replace(name=phase_name(name, phase), motor_phase=phase)
        t = time.perf_counter()
        runs = simulate_experiments(
            robot, dt_ctrl=DT, horizon=HORIZON, controller_profile=spec["controller"], **spec["options"]
        )
        measures = measures_of(runs, horizon=HORIZON)
        observations = judge(measures, (robot.max_linear, robot.max_angular), name)
        per_phase.append({
            "phase": phase, "plant": robot.name, "profile": robot.to_json(), "measures": measures,
            "observations": observations, "seconds": round(time.perf_counter() - t, 1),
        })  # fmt: skip
        keep = runs if keep is None else keep
        log(f"  {robot.name}: {per_phase[-1]['seconds']} s")
    judged = [p["observations"] for p in per_phase]
    # over the phases, each observation's verdict and its verdict per phase (the measures are per_phase's)
    over = [{"id": r["id"], "holds": r["holds"], "measured": {"holds": r["measured"]["holds"]}} for r in over_seeds(judged)]
    entry = {
        "what": spec["what"], "effect": spec["effect"], "options": spec["options"], "dt_ctrl": DT,
        "controller_profile": None if spec["controller"] is None else spec["controller"].to_json(),
        "phases": list(spec["phases"]), "per_phase": per_phase, "observations": over,
        "held": [sum(r["holds"] is True for r in records) for records in zip(*judged)],
    }  # fmt: skip
    return entry, keep


def refusals(phase: float) -> dict:
    """The share of the wheel goals the servos refuse in P1 (both modes) on the ROS 2 Burger at
    ``phase`` as the published node runs it, up to the stop: the goals the motor loop sends at its
    ticks (every 20 ms), from the commands published then (logged every 5 ms, so that every tick
    of a phase that is a multiple of 5 ms is a logged update), through ``controllers.robot.refuses``."""
    import jax.numpy as jnp

    from controllers.presets import simulate_preset
    from controllers.profiles import BURGER
    from controllers.robot import refuses
    from lyapopt.stoprule import IMMEDIATE

    robot = BURGER.replace(motor_phase=phase)
    log_every = 0.005
    out = {}
    for mode in ("sampling", "continuous"):
        m, tr = simulate_preset(
            "P1", mode=mode, dt_ctrl=DT, horizon=HORIZON, robot=robot, controller_profile=box(), stop=IMMEDIATE,
            block=int(round(log_every / DT)), log=True,
        )  # fmt: skip
        t, u = np.asarray(tr.t[0]), np.asarray(tr.u_published[0])
        per_tick = int(round(robot.motor_period / log_every))
        ticks = (np.round((t + phase) / log_every).astype(int) % per_tick == 0) & (t < float(m.t_stop[0]))
        refused = np.asarray(refuses(jnp.asarray(u[ticks].T), robot))
        out[mode] = {
            "ticks": int(ticks.sum()), "goals": int(refused.size), "refused": int(refused.sum()),
            "share": float(refused.mean()), "share_right": float(refused[0].mean()),
            "share_left": float(refused[1].mean()), "ticks_with_a_refusal": float(refused.any(axis=0).mean()),
            "t_stop": float(m.t_stop[0]),
        }  # fmt: skip
    return out


def changes(record: dict) -> dict:
    """For each observation whose verdict on the ROS 2 Burger (at any phase) differs from the
    former model's: both verdicts, and the ROS 2 variants on which it is the former model's
    verdict again at every phase (the effects that explain the change)."""
    former = record["plants"]["burger"]["observations"]
    variants = record["ros2"]["variants"]
    base = variants[ROS2]
    out = {}
    for i, f in enumerate(former):
        oid = f["id"].split("@")[0]
        verdicts = base["observations"][i]["measured"]["holds"]
        if all(v == f["holds"] for v in verdicts):
            continue
        back = [
            name for name, v in variants.items()
            if name != ROS2 and all(x == f["holds"] for x in v["observations"][i]["measured"]["holds"])
        ]  # fmt: skip
        out[oid] = {"burger-clamp": f["holds"], ROS2: verdicts, "back_with": back}
    return out


def figure(preset: str, number: int, runs_by_plant: dict, flow: dict, directory: str) -> str:
    from controllers.plots import plot_experiment
    from controllers.presets import get_preset
    from controllers.profiles import IDEAL
    from lyapopt.candidates import VALPHA
    from studies.paper import values_along

    p = get_preset(preset)
    columns = []
    for plant, label in (("ideal", "ideal"), ("burger", "burger-clamp"), (ROS2, "ROS 2 burger, phase 0")):
        for mode in ("sampling", "continuous"):
            run = runs_by_plant[plant][f"{preset}/{mode}"]
            tr = run["trajectory"]
            columns.append({
                "label": f"{label}, {mode}", "t": tr["t"], "x": tr["x"], "u": tr["u"],
                "V": values_along(VALPHA.V, p.valpha_params(), tr["x"]), "t_conv": run["metrics"]["t_conv"],
            })  # fmt: skip
    path = os.path.join(directory, f"experiment{number}.png")
    title = (
        f"Experiment {number}: {preset} (V_{p.alpha:g}, k1 = {p.k1:.4g}, k2 = {p.k2:.4g}, gamma = {p.gamma:g}, "
        f"eps = 1 s, tolerance {p.tol_position * 1e3:g} mm), controller period {DT * 1e3:g} ms, stop at once; "
        "dashed: the gradient-flow path (its shape; V along it on the flow's own time)"
    )
    plot_experiment(path, title, columns, flow, IDEAL, dpi=45)
    return os.path.relpath(path, ROOT)


def table(record: dict) -> str:
    from studies.observations import verdict

    ideal, former = record["plants"]["ideal"]["observations"], record["plants"]["burger"]["observations"]
    ros2 = record["ros2"]["variants"][ROS2]
    phases = len(ros2["phases"])
    lines = [f"| observation | ideal | burger-clamp | ROS 2 burger (phases held of {phases}) |", "|---|---|---|---|"]
    for a, b, n in zip(ideal, former, ros2["held"]):
        lines.append(f"| {a['id'].split('@')[0]} | {verdict(a['holds'])} | {verdict(b['holds'])} | {n} |")
    return "\n".join(lines)


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="no figures, no 0.1 ms plants, no noisy plant, ROS 2 variants at phase 0")
    ap.add_argument("--out", help="write every number to this JSON file")
    ap.add_argument("--figures", default=os.path.join(ROOT, "docs", "figures"), help="where full mode writes the figures")
    return ap.parse_args()


def settings_doc(quick: bool) -> dict:
    """The record's "settings": the published setup and the judgement's thresholds."""
    from controllers.presets import PRESETS
    from studies import observations as obs

    return {
        "dt_ctrl": DT, "fine_dt_ctrl": FINE_DT, "horizon": HORIZON, "stop": "immediate (the published rule)",
        "quick": quick, "mocap_noise": list(MOCAP_NOISE), "phases": list(PHASES),
        "presets": {name: p._asdict() for name, p in PRESETS.items()},
        "judgement": {
            "clear": obs.CLEAR, "off_line_tol": obs.OFF_LINE_TOL, "x2_over_x1": obs.X2_OVER_X1,
            "settle_fraction": obs.SETTLE_FRACTION, "initial_stage": obs.INITIAL_STAGE,
        },
    }  # fmt: skip


def run_plants(doc: dict, quick: bool, kept: dict) -> None:
    """Every plant judged into ``doc["plants"]``; the runs of ideal and burger kept for the figures."""
    for name, spec in plants(quick).items():
        t = time.perf_counter()
        doc["plants"][name], runs = judged_plant(spec)
        if name in ("ideal", "burger"):
            kept[name] = runs
        log(f"{name}: {time.perf_counter() - t:.1f} s")


def run_variants(doc: dict, quick: bool, kept: dict) -> dict:
    """Every ROS 2 variant judged; the ROS 2 Burger's phases also rows of ``doc["plants"]``, its
    runs kept for the figures."""
    variants = {}
    for name, spec in ros2_variants(quick).items():
        t = time.perf_counter()
        variants[name], runs = judged_variant(name, spec)
        if name == ROS2:
            kept[ROS2] = runs
            for p in variants[name]["per_phase"]:  # the ROS 2 Burger's phases are rows of the plants table
                doc["plants"][p["plant"]] = {
                    "what": f"{spec['what']}, motor phase {1e3 * p['phase']:g} ms", "dt_ctrl": DT, "seeds": [0],
                    "profile": p["profile"], "controller_profile": variants[name]["controller_profile"],
                    "measures": p["measures"], "observations": p["observations"],
                }  # fmt: skip
        log(f"{name}: {time.perf_counter() - t:.1f} s")
    return variants


def ros2_doc(doc: dict, variants: dict) -> None:
    """``doc["ros2"]``: the variants, the servo's refusals at each phase and what changed."""
    doc["ros2"] = {
        "what": "the Burger as ROS 2 drives it (profile burger) as the published node ran it: the controller "
        "saturating to the box only, commands every 0.5 ms, stop at once; each plant at each motor phase",
        "controller_profile": box().to_json(),
        "phases": list(PHASES),
        "variants": variants,
    }
    t = time.perf_counter()
    doc["ros2"]["refused"] = {f"{1e3 * phase:g} ms": refusals(phase) for phase in PHASES}
    log(f"refusals: {time.perf_counter() - t:.1f} s")
    doc["ros2"]["changes"] = changes(doc)


def restored_by(doc: dict, former_names: list[str], variants: dict) -> dict:
    """Which one-effect plant brings each changed observation back, by base plant."""
    from studies.observations import restorers

    restored = {
        base: restorers(doc["plants"][base]["observations"], {
            n: doc["plants"][n]["observations"] for n in former_names if n.startswith(base) and n != base
        })
        for base in ("ideal", "burger")
    }  # fmt: skip
    restored[ROS2] = restorers(
        variants[ROS2]["observations"], {n: v["observations"] for n, v in variants.items() if n != ROS2}
    )
    return restored


def write_figures(directory: str, kept: dict, flows: dict) -> list[str]:
    """docs/figures/experimentN.png for P1..P4; their paths."""
    figures = []
    os.makedirs(directory, exist_ok=True)
    for number, preset in enumerate(("P1", "P2", "P3", "P4"), 1):
        figures.append(figure(preset, number, kept, flows[preset], directory))
        log(f"wrote {figures[-1]}")
    return figures


def main() -> None:
    args = parse_args()
    import lyapopt

    lyapopt.configure()
    from lyapopt.jsonsafe import json_safe

    t0 = time.perf_counter()
    doc: dict = {"settings": settings_doc(args.quick), "plants": {}}
    kept = {}
    run_plants(doc, args.quick, kept)
    former_names = list(doc["plants"])
    variants = run_variants(doc, args.quick, kept)
    ros2_doc(doc, variants)
    doc["restored_by"] = restored_by(doc, former_names, variants)
    flows = {}
    for preset in ("P1", "P2", "P3", "P4"):
        flows[preset] = flow_of(preset)
    doc["gradient_flow_error"] = {p: f["max_error"] for p, f in flows.items()}
    figures = [] if args.quick else write_figures(args.figures, kept, flows)
    doc["figures"] = figures
    doc["seconds"] = round(time.perf_counter() - t0, 1)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(json_safe(doc), fh, indent=1, sort_keys=False)
            fh.write("\n")
        log(f"wrote {args.out}")
    print(table(doc))
    print(f"\n{doc['seconds']} s")
    ros2 = variants[ROS2]["observations"]
    last = {"observations": doc["plants"]["ideal"]["observations"] + doc["plants"]["burger"]["observations"] + ros2,
            "figures": figures}  # fmt: skip
    print(json.dumps(json_safe(last)))


if __name__ == "__main__":
    main()

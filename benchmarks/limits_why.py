"""Why the shipped file is not faster (docs/results.md, "What holds the shipped law back"): the
shipped V file and gains in the field, 4 seeds, ring32, with one physical limit of the Burger
changed at a time, in the controller's profile and in the plant alike (the controller knows the
robot it drives): the wheel acceleration (2 m/s^2, none), every speed limit (the published box,
the firmware's body constraint, the board's clamp and the servo's limit) times 1.5 and 2, and the
field's sensing (no latency, no noise, poses at the controller's rate). The median and worst
t_conv and the ratio to the rotate-drive-rotate reference of the same robot say which limit
binds; the least saturated fraction of a run says how much of its drive the command was at a
limit. Not a timing benchmark: closed-loop results.

    python benchmarks/limits_why.py [--V examples/tuned.json] [--seeds 4] [--out benchmarks/records/limits_why.json]

Prints a line per row and, as the last line, one JSON object.
"""

from __future__ import annotations

SPEED_FIELDS = ("max_linear", "max_angular", "body_max_linear", "body_max_angular", "wheel_limit", "servo_limit")


def variants(base):
    """(row name, the robot with that change) for each change; the sensing rows keep the field's
    command latency at 0 and its pose rate at the controller's (None: every update)."""

    def faster(k):
        return base.replace(**{f: getattr(base, f) * k for f in SPEED_FIELDS if getattr(base, f) is not None})

    return {
        "shipped (the Burger)": (base, None),
        "wheel acceleration 2 m/s^2": (base.replace(wheel_acceleration=2.0), None),
        "wheels instant": (base.replace(wheel_acceleration=None), None),
        "speed limits x 1.5": (faster(1.5), None),
        "speed limits x 2": (faster(2.0), None),
        "sensing ideal (no latency, noise, pose rate)": (base, "ideal sensing"),
    }


def main() -> None:
    import lyapopt

    lyapopt.configure()
    import numpy as np
    from _output import (  # benchmarks/, the script's folder, is on sys.path
        emit,
        file_study_args,
        with_controller,
    )

    from controllers.evaluation import evaluate_file
    from controllers.reference import reference_times
    from controllers.spec import file_spec
    from controllers.starts import ring32
    from controllers.tune.objective import field_robot
    from lyapopt import vfile
    from lyapopt.jsonsafe import json_safe

    args = file_study_args(__doc__)
    vf = vfile.load(args.V)
    base = file_spec(vf).profile
    starts, seeds, rows = ring32(), tuple(range(args.seeds)), []
    for name, (robot, sensing) in variants(base).items():
        changed = with_controller(vf, robot=robot.to_json(), max_linear=robot.max_linear, max_angular=robot.max_angular)
        plant = robot if sensing else field_robot(robot)
        ev = evaluate_file(changed, starts, seeds, robot=plant)
        t = np.concatenate([r.metrics["t_conv"] for r in ev.runs])
        per_seed = [np.median(r.metrics["t_conv"]) for r in ev.runs]
        reference = np.tile(reference_times(starts, plant)["rotate_drive_rotate"], len(seeds))
        row = {
            "row": name, "converged": int(np.isfinite(t).sum()), "runs": int(t.size),
            "median_t_conv": float(np.median(t)), "median_t_conv_sd": float(np.std(per_seed)),
            "worst_t_conv": float(t.max()), "median_reference": float(np.median(reference)),
            "median_ratio": float(np.median(t / reference)), "wheel_speed_limit": robot.wheel_speed_limit,
            "wheel_acceleration": robot.wheel_acceleration,
            "min_saturated_fraction": float(np.min(np.concatenate([r.metrics["saturated_fraction"] for r in ev.runs]))),
        }  # fmt: skip
        rows.append(row)
        print(
            f"{name:46s} {row['converged']}/{row['runs']} median {row['median_t_conv']:.3f} +- {row['median_t_conv_sd']:.3f} s "
            f"worst {row['worst_t_conv']:.3f} s reference {row['median_reference']:.3f} s ratio {row['median_ratio']:.3f}",
            flush=True,
        )
    emit(json_safe({"V": args.V, "seeds": list(seeds), "starts": "ring32", "rows": rows}), args.out)


if __name__ == "__main__":
    main()

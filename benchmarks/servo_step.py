"""The MuJoCo Burger's wheel step response behind the 50 Hz goals (controllers/physics/,
controllers/servo.py, docs/physics-plant.md, "Which acceleration"): from rest, a command of 0.2 m/s
straight (both wheels) and a wheel-speed step of 0.2 m/s turning in place ((0, 2.5): +-0.2 m/s),
received at a motor-loop tick on the ROS 2 firmware's path (burger: goals of 252 units,
0.1994 m/s). The XL430's control-table PI at 12 V and 11.1 V, at the assumed servo sampling rate
and around it (ROBOTIS does not publish it), and with the assumed rotor inertia halved and doubled;
beside it the project's default kinematic wheels (burger: 1 m/s^2 per wheel). Per case: the time to
10 % and 90 % of the goal, to the goal (or, where the wheels never reach it, the time of their
fastest) and to 0.2 m/s itself, the overshoot, the mean acceleration 0-90 % and the largest over 5 ms, the speed at the
end, and the time constant and the 90 % time the servo's quasi-static model predicts
(``Servo.lag``, ``Servo.jump``); and the motor alone at full PWM, the bound on any loop. Not a
timing benchmark.

    python benchmarks/servo_step.py [--T 2] [--out benchmarks/records/servo_step.json]

Prints a table and, as the last line, one JSON object (also written to --out; the record
benchmarks/records/servo_step.json is docs/physics-plant.md's "Which acceleration";
tests/test_mujoco_plant.py reruns a case of it).
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

COMMANDS = {"straight": (0.2, 0.0), "in place": (0.0, 2.5)}  # both: wheel goals of 0.2 m/s (252 units)
RATES_HZ = (1000.0, 2000.0, 4000.0, 8000.0)  # the servo's sampling rate: not published
TAU_M = (0.005, 0.01, 0.02)  # s, the geared rotor's mechanical time constant: not published
PEAK_WINDOW = 0.005  # s, the window of the largest acceleration


def wheel_speed(wheels: np.ndarray, motion: str) -> np.ndarray:
    """The speed of the step (n,) m/s from the wheels' (n, 2) (right, left): their mean straight,
    half their difference in place (right forward)."""
    return 0.5 * (wheels[:, 0] + wheels[:, 1]) if motion == "straight" else 0.5 * (wheels[:, 0] - wheels[:, 1])


def metrics(t: np.ndarray, speed: np.ndarray, goal: float) -> dict:
    """The step response of ``speed`` (n,) sampled at t (n,) s toward ``goal`` m/s."""

    def first(level):
        hit = np.nonzero(speed >= level)[0]
        return float(t[hit[0]]) if hit.size else None

    t90 = first(0.9 * goal)
    t_goal = first(goal)
    dt = float(t[1] - t[0])
    lag = max(1, int(round(PEAK_WINDOW / dt)))
    final = t > t[-1] - 0.25
    return {
        "t10": first(0.1 * goal),
        "t90": t90,
        "t_goal": t_goal if t_goal is not None else float(t[int(np.argmax(speed))]),
        "reaches_goal": t_goal is not None,
        "t_0p2": first(0.2),  # s to 0.2 m/s itself (the goal is 252 units, 0.1994 m/s; null: never)
        "max_speed": float(speed.max()),
        "overshoot": float(speed.max() / goal - 1.0),
        "mean_accel_0_90": 0.9 * goal / t90 if t90 else None,
        "peak_accel": float(np.max((speed[lag:] - speed[:-lag]) / (lag * dt))),
        "final_speed": float(speed[final].mean()),
    }


def measure(motion: str, voltage: str, rate_hz: float, tau_m: float, duration: float) -> dict:
    """One case on the MuJoCo Burger (burger's firmware path, the tick at t = 0)."""
    from controllers import physics
    from controllers.profiles import BURGER

    servo = dataclasses.replace(physics.SERVOS[voltage], sample_period=1.0 / rate_hz, mechanical_time_constant=tau_m)
    held = physics.hold_command(COMMANDS[motion], duration, firmware=BURGER, servo=servo)
    goal = float(wheel_speed(held.commanded[None], motion)[0])
    row = {
        "name": case_name(motion, voltage, rate_hz, tau_m),
        "motion": motion,
        "voltage": float(voltage),
        "sample_rate_hz": rate_hz,
        "tau_m": tau_m,
        "goal": goal,
        **metrics(held.t, wheel_speed(held.wheels, motion), goal),
        "lag": servo.lag,
        "t90_quasi_static": servo.lag * math.log((1.0 - servo.jump) / 0.1),
    }
    return row


def case_name(motion: str, voltage: str, rate_hz: float, tau_m: float) -> str:
    return f"{motion} {voltage} V {rate_hz / 1000:g} kHz tau_m {tau_m * 1e3:g} ms"


def kinematic(duration: float, dt: float = 1e-3) -> list[dict]:
    """The same steps on the default kinematic profile (burger: 1 m/s^2 per wheel), its wheels'
    speeds from ``controllers.robot.held_motion`` (no latency, the tick at t = 0)."""
    from controllers.profiles import BURGER
    from controllers.robot import held_motion

    t = np.arange(0.0, duration, dt)
    rows = []
    for motion, u in COMMANDS.items():
        v = held_motion(t, np.tile(u, (len(t), 1)), BURGER)  # (v, omega) over [t_k, t_k + dt)
        speed = v[:, 0] if motion == "straight" else v[:, 1] * BURGER.separation / 2
        goal = float(speed[-1])
        rows.append({"name": f"{motion} kinematic burger", "motion": motion, "goal": goal, **metrics(t + dt, speed, goal)})
    return rows


def full_pwm(voltage: str, goal: float) -> dict:
    """The motor alone at 100 % duty from rest (the bound on any loop): the loaded wheel's speed
    v(t) = v_nl (1 - exp(-t b / J)), J the armature and ``physics.wheel_load_inertia``; its initial
    acceleration, the time to 90 % of ``goal`` m/s and the mean acceleration to it."""
    from controllers import physics

    s = physics.SERVOS[voltage]
    inertia = s.armature + physics.wheel_load_inertia()
    tau, v_nl = inertia / s.damping, s.no_load_speed * physics.WHEEL_RADIUS
    t90 = -tau * math.log(1.0 - 0.9 * goal / v_nl)
    return {
        "voltage": float(voltage), "inertia": inertia, "initial_accel": s.stall_torque * physics.WHEEL_RADIUS / inertia,
        "t90": t90, "mean_accel_0_90": 0.9 * goal / t90,
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--T", type=float, default=2.0, help="s of each step response (default 2)")
    ap.add_argument("--out", default="", help="also write the JSON object to this file")
    args = ap.parse_args()
    import lyapopt

    lyapopt.configure()
    from _output import emit  # benchmarks/, the script's folder, is on sys.path

    from controllers.servo import XL430_12V
    from lyapopt.jsonsafe import json_safe

    default_rate, default_tau = 1.0 / XL430_12V.sample_period, XL430_12V.mechanical_time_constant
    cases = [(m, v, r, default_tau) for m in COMMANDS for v in ("12.0", "11.1") for r in RATES_HZ]
    cases += [("straight", v, default_rate, tau) for v in ("12.0", "11.1") for tau in TAU_M if tau != default_tau]
    rows = [measure(*case, args.T) for case in cases]
    rows += kinematic(args.T)
    print(f"{'case':42s} {'t10':>6s} {'t90':>6s} {'t_goal':>6s} {'t_0.2':>6s} {'overshoot':>9s} {'a 0-90':>7s} "
          f"{'a peak':>7s} {'final':>7s} {'t90 q-s':>7s}")  # fmt: skip
    for r in rows:
        def f(x, spec="6.3f"):
            return format(x, spec) if x is not None else "-".rjust(int(spec.split(".")[0]))

        reach = "" if r["reaches_goal"] else "*"
        print(
            f"{r['name']:42s} {f(r['t10'])} {f(r['t90'])} {f(r['t_goal'])}{reach:1s}{f(r['t_0p2'])} "
            f"{100 * r['overshoot']:7.2f} % "
            f"{f(r['mean_accel_0_90'], '7.2f')} {f(r['peak_accel'], '7.2f')} {r['final_speed']:7.4f} "
            f"{f(r.get('t90_quasi_static'), '7.3f')}"
        )
    print("* never reaches the goal: the time of its fastest; accelerations m/s^2, speeds m/s, times s")
    for v in ("12.0", "11.1"):
        b = full_pwm(v, rows[0]["goal"])
        print(f"the motor alone at full PWM, {v} V: from {b['initial_accel']:.1f} m/s^2, 90 % in {b['t90']:.4f} s, "
              f"{b['mean_accel_0_90']:.2f} m/s^2 on average")  # fmt: skip
    emit(
        json_safe({
            "benchmark": "servo_step", "T": args.T, "commands": {k: list(v) for k, v in COMMANDS.items()},
            "firmware": "burger", "default_sample_rate_hz": default_rate, "default_tau_m": default_tau,
            "kinematic_wheel_acceleration": 1.0, "rows": rows,
            "full_pwm": [full_pwm(v, rows[0]["goal"]) for v in ("12.0", "11.1")],
        }),
        args.out,
    )  # fmt: skip


if __name__ == "__main__":
    main()

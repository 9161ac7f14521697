"""Every figure of docs/physics-plant.md held by name: each decimal number of the page's prose is a
field of the record, V file or code setting that the quote around it names, exactly as printed
(tests/records.py: Figure, unnamed_figures). The page has no table rendered from a record: its
step-response table ("Which acceleration") is hand-written and named here row by row from
benchmarks/records/servo_step.json (benchmarks/servo_step.py).

A figure the page computes from the code's settings or the record (a speed in m/s from the servo's
rev/min, a gain in physical units, a mean acceleration per kHz) is in DERIVED: computed here, pure
Python, and it must be on the page as printed. What no record or code holds is in UNBACKED with its
reason: the MuJoCo batch's timing (benchmarks/physics_plant.py writes no committed record), the
model's measured rolling and rocking, and the URDF's and the e-Manual's values that the code has
only as literals of the MJCF text or not at all. A number outside every quote fails the test. The
ring32 runs measured with the former shipped file are history, in docs/changelog.md."""

from __future__ import annotations

from pathlib import Path

from records import FIGURE_NUMBER, Figure, assert_every_figure_named, prose, read_record

from controllers.physics.burger import WHEEL_RADIUS
from controllers.profiles import BURGER_WHEEL_ACCELERATION, SERVO_LIMIT_UNITS
from controllers.servo import PWM_FULL, RPM, VELOCITY_UNIT, XL430_11V1, XL430_12V

ROOT = Path(__file__).resolve().parents[1]
PAGE = "docs/physics-plant.md"
STEP = "benchmarks/records/servo_step.json"  # benchmarks/servo_step.py ("Which acceleration")
BURGER = "controllers.physics.burger"  # the model's settings (the URDF's numbers, the contacts)
SERVOS = "controllers.servo:SERVOS"  # the XL430 at 12.0 and 11.1 V
V12, V11 = '["12.0"]', '["11.1"]'
SIMULATE = "controllers.physics.closed_loop:simulate_physics"  # its defaults: the physics step

_STEP_RECORD = read_record(str(ROOT / STEP))
ROWS = {r["name"]: i for i, r in enumerate(_STEP_RECORD["rows"])}


def row(name: str, key: str) -> str:
    """The field ``key`` of the step-response row ``name`` (servo_step.case_name's name)."""
    return f"rows[{ROWS[name]}].{key}"


def case(motion: str, volts: str, khz: int, tau_ms: int = 10) -> str:
    return f"{motion} {volts} V {khz} kHz tau_m {tau_ms} ms"


def step(name: str, key: str) -> float:
    return _STEP_RECORD["rows"][ROWS[name]][key]


def setting(name: str, quote: str) -> Figure:
    """A module constant of controllers/physics/burger.py."""
    return Figure(quote, f"{BURGER}:{name}", ("",))


def table_row(label: str, khz: int, bold: bool = False) -> Figure:
    """A servo-rate row of the step-response table: straight at 12 V (t90, a 0-90, t_goal,
    overshoot), straight at 11.1 V (t90, a 0-90), the quasi-static t90 (12 V), in place at 12 V
    (t90, a 0-90); the 1 kHz row carries the units."""
    s12, s11, p12 = (
        case("straight", "12.0", khz),
        case("straight", "11.1", khz),
        case("in place", "12.0", khz),
    )
    if khz == 1:
        cells = (
            "{:.3f} s / {:.2f} m/s^2 / {:.3f} s / {:.2f} %",
            "{:.3f} s / {:.2f} m/s^2",
            "{:.3f} s",
            "{:.3f} s / {:.2f} m/s^2",
        )
    else:
        cells = ("{:.3f} / {:.2f} / {:.3f} / {:.2f} %", "{:.3f} / {:.2f}", "{:.3f}", "{:.3f} / {:.2f}")
    first = f"**{cells[0]}**" if bold else cells[0]
    quote = f"| {label} | {first} | {cells[1]} | {cells[2]} | {cells[3]} |"
    fields = (
        row(s12, "t90"),
        row(s12, "mean_accel_0_90"),
        row(s12, "t_goal"),
        row(s12, "overshoot*100"),
        row(s11, "t90"),
        row(s11, "mean_accel_0_90"),
        row(s12, "t90_quasi_static"),
        row(p12, "t90"),
        row(p12, "mean_accel_0_90"),
    )
    return Figure(quote, STEP, fields)


S12_4, S11_4 = case("straight", "12.0", 4), case("straight", "11.1", 4)
KIN_STRAIGHT, KIN_IN_PLACE = "straight kinematic burger", "in place kinematic burger"
PEAK_LOW, PEAK_HIGH = case("straight", "11.1", 4, 20), case("straight", "12.0", 4, 5)  # extremes, checked
# the extremes of the mean acceleration 0-90 % per kHz of the servo's rate, per voltage (checked below)
PER_KHZ = {
    "12.0": (case("straight", "12.0", 1), case("straight", "12.0", 8)),
    "11.1": (case("in place", "11.1", 1), case("straight", "11.1", 8)),
}

FIGURES = [
    # -- the model and its numbers (controllers/physics/burger.py) --
    setting("BASE_MASS", "| base_link | {} kg;"),
    setting("AXLE_ABOVE_BASE_LINK", "the axle centre ({:.3f} m above base_link)"),
    setting("AXLE_ABOVE_BASE_LINK", "{:.3f}), rpy ("),  # the wheel joints' z
    setting("WHEEL_MASS", "axis z; {:.9f} kg;"),
    setting("WHEEL_RADIUS", "cylinder r {:.3f} m, length"),
    setting("WHEEL_WIDTH", "m, length {:.3f} m | hinges"),
    setting("WHEEL_SEPARATION", "hinges on axis +y, {:.3f} m apart"),
    setting("CASTER_MASS", "; {:.3f} kg, "),
    setting("LIDAR_MASS", "; {:.3f} kg, "),
    setting("TOTAL_MASS", "The total mass is {:.4f} kg."),
    setting("TIRE_FRICTION", "tyre and floor sliding friction {}"),
    setting("SETTLE_TIME", "The model first rests {} s on the floor"),
    setting("WHEEL_RADIUS", "at the {:.3f} m wheel"),
    Figure("at every {} ms physics step", SIMULATE, ('__kwdefaults__["timestep"]*1e3',)),
    Figure("a {} ms step, which must divide", SIMULATE, ('__kwdefaults__["timestep"]*1e3',)),
    # -- the servo (controllers/servo.py) --
    Figure("{} V", SERVOS, (f"{V11}.voltage",)),  # every "11.1 V" of the page
    Figure("{} V", SERVOS, (f"{V12}.voltage",)),  # "12.0 V" of the specifications
    Figure("stall torque {} N m at {} V", SERVOS, (f"{V11}.stall_torque", f"{V11}.voltage")),
    Figure("{} N m at {} V (", SERVOS, (f"{V12}.stall_torque", f"{V12}.voltage")),
    Figure("rev/min at {} V and 61 rev/min at {} V;", SERVOS, (f"{V11}.voltage", f"{V12}.voltage")),
    Figure("{} N m that are often quoted belong to {} V", SERVOS, (f"{V11}.stall_torque", f"{V11}.voltage")),
    Figure("({} N m, 61 rev/min,", SERVOS, (f"{V12}.stall_torque",)),
    Figure("at the wheel, {:.1f} units)", SERVOS, (f"{V12}.no_load_units",)),
    Figure("({} N m, 57 rev/min,", SERVOS, (f"{V11}.stall_torque",)),
    Figure("m/s, {:.1f} units)", SERVOS, (f"{V11}.no_load_units",)),
    Figure("({:.5f} rad/s, ", "controllers.servo:VELOCITY_UNIT", ("",)),
    Figure("b = stall torque / no-load speed = {:.4f} N m s/rad (12 V)", SERVOS, (f"{V12}.damping",)),
    Figure("the sampling period T_s = {:.2f} ms (4 kHz", SERVOS, (f"{V12}.sample_period*1e3",)),
    Figure(
        "a K_VP / (1 + a K_VP) = {:.0f} % of it (a = {:.1f} / 885",
        SERVOS,
        (f"{V12}.jump*100", f"{V12}.no_load_units"),
    ),
    Figure("(v (1 - {:.2f}) x {:.0f} ms against", SERVOS, (f"{V12}.jump", f"{V12}.lag*1e3")),
    Figure("about v (1 - {:.2f}) x lag", SERVOS, (f"{V12}.jump",)),
    Figure("265 units ({:.4f} m/s,", "controllers.profiles:BURGER_SERVO_LIMIT", ("",)),
    Figure("under its Velocity Limit ({:.4f} m/s)", "controllers.profiles:BURGER_SERVO_LIMIT", ("",)),
    # -- "Which acceleration" (benchmarks/records/servo_step.json) --
    Figure("Straight ({}, {:.0f})", STEP, ("commands.straight[0]", "commands.straight[1]")),
    Figure("both goals 252 units, {:.4f} m/s", STEP, (row(S12_4, "goal"),)),
    Figure(
        "in place ({:.0f}, {}): +-252 units", STEP, ('commands["in place"][0]', 'commands["in place"][1]')
    ),
    Figure("V: never, the wheels settle at {:.4f} m/s)", STEP, (row(S11_4, "final_speed"),)),
    table_row("servo at 1 kHz", 1),
    table_row("2 kHz", 2),
    table_row("**4 kHz (the model's)**", 4, bold=True),
    table_row("8 kHz", 8),
    Figure(
        "| 4 kHz, tau_m 5 / 20 ms | {:.3f} / {:.2f}, {:.3f} / {:.2f} | {:.3f} / {:.2f}, {:.3f} / {:.2f} | {:.3f} | - |",
        STEP,
        tuple(
            row(case("straight", v, 4, tau), key)
            for v in ("12.0", "11.1")
            for tau in (5, 20)
            for key in ("t90", "mean_accel_0_90")
        )
        + (row(case("straight", "12.0", 4, 5), "t90_quasi_static"),),
    ),
    Figure(
        "(1 m/s^2 per wheel) | {:.3f} / {:.2f} / {:.3f} / {:.0f} | - | - | {:.3f} / {:.2f} |",
        STEP,
        (
            row(KIN_STRAIGHT, "t90"),
            row(KIN_STRAIGHT, "mean_accel_0_90"),
            row(KIN_STRAIGHT, "t_goal"),
            row(KIN_STRAIGHT, "overshoot*100"),
            row(KIN_IN_PLACE, "t90"),
            row(KIN_IN_PLACE, "mean_accel_0_90"),
        ),
    ),
    Figure(
        "over 5 ms is {:.1f} to {:.1f} m/s^2 in every case",
        STEP,
        (row(PEAK_LOW, "peak_accel"), row(PEAK_HIGH, "peak_accel")),
    ),
    Figure("a wheel starts at {:.0f} m/s^2", STEP, ("full_pwm[0].initial_accel",)),
    Figure(
        "90 % of the goal in {:.0f} ms, {:.1f} m/s^2 on average 0-90 % at 12 V ({:.0f} ms and {:.1f} m/s^2 at {} V)",
        STEP,
        (
            "full_pwm[0].t90*1e3",
            "full_pwm[0].mean_accel_0_90",
            "full_pwm[1].t90*1e3",
            "full_pwm[1].mean_accel_0_90",
            "full_pwm[1].voltage",
        ),
    ),
    Figure(
        "above\n  {:.2f} m/s^2 and below the motor's own {:.1f} to {:.1f} m/s^2",
        STEP,
        (
            row(case("straight", "12.0", 1), "mean_accel_0_90"),
            "full_pwm[1].mean_accel_0_90",
            "full_pwm[0].mean_accel_0_90",
        ),
    ),
    Figure("({:.4f} m/s), whatever the loop's rate", STEP, (row(S11_4, "final_speed"),)),
    Figure("(they settle at {:.4f} m/s", STEP, (row(S11_4, "final_speed"),)),
]


def _per_khz(name: str) -> float:
    return step(name, "mean_accel_0_90") / (step(name, "sample_rate_hz") / 1000.0)


# (quote, what it is computed from, its values): figures the page computes from settings or records
DERIVED = [
    (
        "({:.3f} % a unit, 885 = 100 %)",
        "controllers.servo: 100 % / PWM_FULL (the e-Manual's PWM unit)",
        lambda: (100 / PWM_FULL,),
    ),
    (
        "{:.3f} rev/min (",
        "controllers.servo: VELOCITY_UNIT / RPM (the e-Manual's velocity unit)",
        lambda: (VELOCITY_UNIT / RPM,),
    ),
    (
        "which is {:.4f} m/s at the wheel",
        "XL430_12V.no_load_speed x WHEEL_RADIUS",
        lambda: (XL430_12V.no_load_speed * WHEEL_RADIUS,),
    ),
    (
        "m/s, {:.1f} rev/min) sits just under",
        "SERVO_LIMIT_UNITS x VELOCITY_UNIT / RPM (the Velocity Limit)",
        lambda: (SERVO_LIMIT_UNITS * VELOCITY_UNIT / RPM,),
    ),
    (
        "57 rev/min, {:.4f} m/s,",
        "XL430_11V1.no_load_speed x WHEEL_RADIUS",
        lambda: (XL430_11V1.no_load_speed * WHEEL_RADIUS,),
    ),
    (
        "no-load speed ({:.3f} m/s)",
        "XL430_11V1.no_load_speed x WHEEL_RADIUS",
        lambda: (XL430_11V1.no_load_speed * WHEEL_RADIUS,),
    ),
    (
        "K_VP is a damping of {:.3f} N m s/rad",
        "XL430_12V: kvp x torque_per_pwm / VELOCITY_UNIT",
        lambda: (XL430_12V.kvp * XL430_12V.torque_per_pwm / VELOCITY_UNIT,),
    ),
    (
        "an integral gain of {:.5f} N m/rad / T_s (12 V; {:.2f} N m/rad at 4 kHz)",
        "XL430_12V: kvi x torque_per_pwm / VELOCITY_UNIT, and that / sample_period",
        lambda: (
            XL430_12V.kvi * XL430_12V.torque_per_pwm / VELOCITY_UNIT,
            XL430_12V.kvi * XL430_12V.torque_per_pwm / VELOCITY_UNIT / XL430_12V.sample_period,
        ),
    ),
    (
        "below about {:.2f} m/s the servo's lag",
        "the speed below which the lag's coasting v (1 - jump) lag "
        "exceeds the ramp's v^2 / 2a: 2 (1 - jump) lag a (XL430_12V, BURGER_WHEEL_ACCELERATION)",
        lambda: (2 * (1 - XL430_12V.jump) * XL430_12V.lag * BURGER_WHEEL_ACCELERATION,),
    ),
    (
        "{:.2f} m/s at 4 kHz, shorter above",
        "as the one before",
        lambda: (2 * (1 - XL430_12V.jump) * XL430_12V.lag * BURGER_WHEEL_ACCELERATION,),
    ),
    (
        "{:.2f} to {:.2f} m/s^2 per kHz at 12 V, {:.2f} to {:.2f} at {} V",
        f"{STEP}: mean_accel_0_90 / the servo's rate in kHz, the extremes per voltage (PER_KHZ)",
        lambda: (
            tuple(_per_khz(name) for v in ("12.0", "11.1") for name in PER_KHZ[v]) + (XL430_11V1.voltage,)
        ),
    ),
    (
        "settle {:.1f} % under 252 units",
        f"{STEP}: 1 - final_speed / goal, {S11_4}",
        lambda: (100 * (1 - step(S11_4, "final_speed") / step(S11_4, "goal")),),
    ),
    (
        "{:.0f} % to {:.0f} % shorter than this quasi-static one",
        f"{STEP}: 1 - t90 / t90_quasi_static, its extremes over the MuJoCo rows",
        lambda: _shorter(),
    ),
]


def _shorter() -> tuple[float, float]:
    shares = [
        100 * (1 - r["t90"] / r["t90_quasi_static"]) for r in _STEP_RECORD["rows"] if "t90_quasi_static" in r
    ]
    return min(shares), max(shares)


# numbers the page sets itself: an example's input or a definition
STATED = {
    "horizon=60.0": "the example call's horizon (an input)",
    "starts, 60.0, log=True": "the example call's horizon (an input)",
    "rate_hz:=1000.0": "the example launch's parameter (an input)",
    "clock_factor:=2.0": "the example launch's parameter (an input)",
    "(0, 2.84) and (0.3, 0) do not move": "example commands (inputs of tests/test_mujoco_plant.py)",
    "(0.2, 0.2) pivots": "an example command (an input of tests/test_mujoco_plant.py)",
    "(0.1, 1.0)\ndrives its arc": "an example command (an input of tests/test_mujoco_plant.py)",
    "(0.3, 0) is clamped": "an example command (an input of tests/test_mujoco_plant.py)",
    "a 0-90: 0.9 x": "the definition of the mean acceleration 0-90 %",
}

RING32 = "benchmarks/physics_plant.py's ring32 run; the script writes no committed record (no --out kept)"
MODEL = "measured on the MuJoCo model (hold_command), in no record"
URDF = "the URDF's value (ROBOTIS-GIT/turtlebot3 da785b7), a literal of burger_mjcf's MJCF text or not in the code"
EMANUAL = "the ROBOTIS e-Manual's specification, not in the code"
# what no record or code attribute holds: left out of the assertion, with the reason
UNBACKED = {
    # "Measured": the timing of the MuJoCo batch beside the kinematic simulator's (the ring32 runs'
    # t_conv, measured with the former shipped file, are in docs/changelog.md)
    "runs at 1.09 s of wall time per simulated second": RING32 + " (a timing)",
    "over 60 s in 0.06 s, about 200x faster": RING32 + " (a timing)",
    # the model's rolling and rocking
    "(+-0.5 % of the wheel speed)": MODEL,
    "the base runs 0.94 % slower": MODEL,
    "(0.0988 against 0.0997 m/s)": MODEL,
    "it turns 1.0 % slower": MODEL,
    "(0.989 against 0.999 rad/s)": MODEL,
    "about 0.02 rad/s": MODEL,
    "g x 4 mm / 31 mm, about 1.3 m/s^2": "the page's arithmetic on the centre of mass's lever arms, in no record",
    # the URDF's values that the code has only inside the MJCF text
    "0.010 m above the floor": URDF,
    "box 0.140 x 0.140 x 0.143 m at (-0.032, 0, 0.070)": URDF,
    "at (0, +-0.080, ": URDF,
    "rpy (-1.57, 0, 0)": URDF,
    "at (-0.081, 0, -0.004)": URDF,
    "0.001 kg m^2": URDF,
    "box 0.030 x 0.009 x 0.020 m": URDF,
    "of radius 0.005 m at the box's centre": URDF,
    "The box hangs 0.5 mm above the floor": URDF + " (the caster's geometry)",
    "at (-0.032, 0, 0.172)": URDF,
    "cylinder r 0.055 m, length 0.0315 m at (0.015, 0, -0.0065)": URDF,
    "centred 0.032 m behind it": URDF,
    # the e-Manual's figures the model does not use
    "gear ratio 258.5:1": EMANUAL,
    "(1.3 A)": EMANUAL,
    "(1.4 A)": EMANUAL,
}


def _rest() -> str:
    return prose((ROOT / PAGE).read_text(encoding="utf-8"))


def _covered() -> dict[str, str]:
    derived = {quote.format(*values()): why for quote, why, values in DERIVED}
    return STATED | derived | UNBACKED


def test_the_lists_are_not_empty():
    assert len(FIGURES) > 40 and len(DERIVED) > 10


def test_no_quote_types_a_number_itself():
    """A figure's quote holds its numbers as fields: a decimal typed into it would be covered
    without a name."""
    typed = [f.quote for f in FIGURES if FIGURE_NUMBER.search(f.quote.replace("{:.", "{"))]
    typed += [q for q, _, _ in DERIVED if FIGURE_NUMBER.search(q.replace("{:.", "{"))]
    assert typed == []


def test_the_rows_named_are_the_ones_meant():
    """The step record's extremes that the page quotes are its extremes, its voltages are the
    servos'."""
    rows = [r for r in _STEP_RECORD["rows"] if "sample_rate_hz" in r]
    peak = [step(n, "peak_accel") for n in (PEAK_LOW, PEAK_HIGH)]
    assert peak == [min(r["peak_accel"] for r in rows), max(r["peak_accel"] for r in rows)]
    for volts, (low, high) in PER_KHZ.items():
        per = [_per_khz(r["name"]) for r in rows if r["voltage"] == float(volts) and r["tau_m"] == 0.01]
        assert [_per_khz(low), _per_khz(high)] == [min(per), max(per)], volts
    assert [p["voltage"] for p in _STEP_RECORD["full_pwm"]] == [XL430_12V.voltage, XL430_11V1.voltage]
    assert _STEP_RECORD["default_sample_rate_hz"] == 1.0 / XL430_12V.sample_period


def test_every_decimal_of_the_page_is_named():
    rest = _rest()
    assert_every_figure_named(rest, FIGURES, _covered())

"""docs/paper.md: every decimal number of the page's prose held by name, exactly.

Each figure names the field of benchmarks/records/reproduce_paper.json (benchmarks/reproduce_paper.py)
it quotes: a plant's measures (``plants.<plant>.measures.<preset>/<mode>.<measure>``), a ROS 2
plant's at one motor phase (``ros2.variants.<plant>.per_phase[i]``), an observation's measured
values, a plant's profile or the run's settings. The generated tables are left out (``prose``);
tests/test_docblocks.py and tests/test_paper.py check each of them to be its record's rendering.
A decimal number that no figure and no stated definition covers fails the test.
"""

from __future__ import annotations

import re

from records import Figure, assert_every_figure_named, prose

from studies import docblocks, paper

PAGE = "docs/paper.md"
R = "benchmarks/records/reproduce_paper.json"

IDEAL = "plants.ideal.measures."  # the box
BURGER = "plants.burger.measures."  # the former model, burger-clamp, under its former name
PRESET = "settings.presets."
JUDGE = "settings.judgement."
BOUNDS = "plants.ideal.observations[10].measured."  # inputs_within_bounds on the box
LENGTHENING = "observations[5].measured.lengthening_"  # P2.slower: P2's t_conv over P1's, - 1


def plant(name: str) -> str:
    """A plant of the former model's comparison whose name holds no dot."""
    return f"plants.{name}.measures."


def ros2(variant: str = "", phase: int = 0) -> str:
    """The measures of a ROS 2 plant (the ROS 2 burger, or one of its variants) at its i-th phase
    (0, 5, 10, 15 ms)."""
    name = f"ROS 2 burger, {variant}" if variant else "ROS 2 burger"
    return f"ros2.variants.{name}.per_phase[{phase}].measures."


ROS2 = ros2()  # the ROS 2 burger at motor phase 0
ROS2_PROFILE = "ros2.variants.ROS 2 burger.per_phase[0].profile."
FORMER = "plants.burger.profile."  # burger-clamp's profile


def fig(quote: str, *fields: str) -> Figure:
    return Figure(quote, R, fields)


FIGURES: list[Figure] = [
    # ---- the three plants
    fig("the driver's truncation to {:g}, the per-wheel", FORMER + "truncate"),
    fig(
        "clamp at {:.4f} m/s, whole wheel units of {:.5f} m/s, wheels that follow at {:g} m/s^2",
        FORMER + "wheel_limit",
        FORMER + "wheel_quantum",
        FORMER + "wheel_acceleration",
    ),
    fig(
        "v and omega to {:.4f} m/s and {:.3f} rad/s",
        ROS2_PROFILE + "body_max_linear",
        ROS2_PROFILE + "body_max_angular",
    ),
    # ---- The runs
    fig("the published start ({:g}, {:g}, 0)", PRESET + "P1.x0[0]", PRESET + "P1.x0[1]"),
    fig("gamma = {:g}, omega = 2 pi", PRESET + "P1.gamma"),
    fig(
        "tolerances ({:g} mm for P1 and P2, {:g} mm for P3 and\n  P4; {:g} rad)",
        PRESET + "P1.tol_position*1e3",
        PRESET + "P3.tol_position*1e3",
        PRESET + "P1.tol_heading",
    ),
    fig(
        "The published controller period, {:g} ms, in both modes; a horizon of {:g} s",
        "settings.dt_ctrl*1e3",
        "settings.horizon",
    ),
    fig("the slowest, P2 continuous, converges at {:.2f} s", IDEAL + "P2/continuous.t_conv"),
    fig(
        "saturates only to the box, {:g} m/s and {:g} rad/s",
        "ros2.controller_profile.max_linear",
        "ros2.controller_profile.max_angular",
    ),
    fig("command every {:g} ms in both modes", "ros2.variants.ROS 2 burger.dt_ctrl*1e3"),
    fig("ticks at {:g}, {:g}, {:g} and {:g} ms past", *(f"ros2.phases[{i}]*1e3" for i in range(4))),
    fig("{:g} mm and {:g} rad) is run with seeds", "settings.mocap_noise[0]*1e3", "settings.mocap_noise[1]"),
    fig("without the figures, the {:g} ms", "settings.fine_dt_ctrl*1e3"),
    # ---- How each observation is judged
    fig("by more than {:g} % of B", JUDGE + "clear*100"),
    fig("goal on; within {:g} m.", JUDGE + "off_line_tol"),
    fig("stays within {:g} % of its start", JUDGE + "settle_fraction*100"),
    fig("at least {:g} times as late as x1", JUDGE + "x2_over_x1"),
    fig("in the first {:g} s (ten oscillation periods)", JUDGE + "initial_stage"),
    fig("runs against {:g} m/s and {:g} rad/s.", BOUNDS + "bound_u1", BOUNDS + "bound_u2"),
    # ---- the box and the former model: what the law asked for (the former model's, the larger)
    fig(
        "the law asks for up to {:.3f} m/s and {:.3f} rad/s",
        "plants.burger.observations[10].measured.raw_max_u1",
        "plants.burger.observations[10].measured.raw_max_u2",
    ),
    # ---- the ROS 2 Burger (its phases 0, 5, 10, 15 ms are per_phase[0..3])
    fig(
        "at {:.2f} s and {:.2f} s). P1 and P2 continuous end",
        BURGER + "P3/continuous.t_conv",
        BURGER + "P4/continuous.t_conv",
    ),
    # the ends of the ranges over the phases 0, 10 and 15 ms (P1 at 0 ms, P2 at 15 ms)
    fig(
        "end {:.0f} to {:.0f} mm from the goal at three",
        ROS2 + "P1/continuous.final_error*1e3",
        ros2(phase=3) + "P2/continuous.final_error*1e3",
    ),
    fig(
        "and {:.0f} mm and {:.2f} m at {:g} ms, where they keep moving",
        ros2(phase=1) + "P1/continuous.final_error*1e3",
        ros2(phase=1) + "P2/continuous.final_error",
        "ros2.phases[1]*1e3",
    ),
    # the ranges over the four phases: P3 from 10 ms to 5 ms, P4 from 5 ms to 0 ms
    fig(
        "{:.0f} to {:.0f} mm (P3) and {:.0f} to {:.0f} mm (P4) from it",
        ros2(phase=2) + "P3/continuous.final_error*1e3",
        ros2(phase=1) + "P3/continuous.final_error*1e3",
        ros2(phase=1) + "P4/continuous.final_error*1e3",
        ROS2 + "P4/continuous.final_error*1e3",
    ),
    # P4 sampling over the phases (earliest at 0 ms, latest at 15 ms) against the former model's
    fig(
        "P4's later ({:.2f} s to {:.2f} s against {:.2f} s)",
        ROS2 + "P4/sampling.t_conv",
        ros2(phase=3) + "P4/sampling.t_conv",
        BURGER + "P4/sampling.t_conv",
    ),
    fig(
        "at {:g} ms x2 settles only at {:.2f} s and x1 never",
        "ros2.phases[1]*1e3",
        ros2(phase=1) + "P4/continuous.t_x2",
    ),
    fig(
        "continuous converge ({:.2f} s, {:.2f} s)",
        ros2("no motor loop, no refusal") + "P3/continuous.t_conv",
        ros2("no motor loop, no refusal") + "P4/continuous.t_conv",
    ),
    fig(
        "(it ends {:.0f} mm out), P3 continuous still does ({:.2f} s)",
        ros2("no motor loop, no body constraint") + "P4/continuous.final_error*1e3",
        ros2("no motor loop, no body constraint") + "P3/continuous.t_conv",
    ),
    fig("holds each command for {:g} ms", ROS2_PROFILE + "motor_period*1e3"),
    # with the motor loop: P1 sampling over the phases, earliest at 10 ms, latest at 15 ms
    fig(
        "sampling {:.2f} s without the motor loop, {:.2f} s to {:.2f} s with it",
        ros2("no motor loop") + "P1/sampling.t_conv",
        ros2(phase=2) + "P1/sampling.t_conv",
        ros2(phase=3) + "P1/sampling.t_conv",
    ),
    fig("the firmware's {:.4f} m/s) reaches beyond", ROS2_PROFILE + "body_max_linear"),
    fig("units ({:.4f} m/s per\nwheel)", ROS2_PROFILE + "servo_limit"),
    fig("({:.1f} % at phase 0)", "ros2.refused.0 ms.sampling.share*100"),
    # P1 continuous over the phases: least at 5 ms, most at 0 ms
    fig(
        "In continuous mode\n{:.1f} % to {:.1f} % are.",
        "ros2.refused.5 ms.continuous.share*100",
        "ros2.refused.0 ms.continuous.share*100",
    ),
    fig(
        "({:.2f} s), one phase of P3's without the truncation ({:.2f} s)",
        ros2("no motor loop") + "P3/continuous.t_conv",
        ros2("no truncation", 2) + "P3/continuous.t_conv",
    ),
    fig("project's controller ({:.2f} s)", ros2("the project's controller", 3) + "P4/continuous.t_conv"),
    # ---- Further effects of the published setup
    fig(
        "{:g} ms and eps = 1 s, it refreshes every 2000 updates",
        "ros2.variants.ROS 2 burger, sampling restart on time.dt_ctrl*1e3",
    ),
    # every 2001 updates against eps = 2000 updates: the refresh drifts one update, dt_ctrl, a period
    fig("drifts\n  {:g} ms a period against the oscillation", "settings.dt_ctrl*1e3"),
    fig(
        "({:.2f} s to {:.2f} s, and at one phase no convergence)",
        ros2("sampling restart 10 ms late", 0) + "P2/sampling.t_conv",
        ros2("sampling restart 10 ms late", 1) + "P2/sampling.t_conv",
    ),
    # ---- Figures
    fig("P1 (V_{:g}, k1 = {:g}, k2 = {:g})", PRESET + "P1.alpha", PRESET + "P1.k1", PRESET + "P1.k2"),
    fig("P3 (V_{:g})", PRESET + "P3.alpha"),
    fig("P4 (V_{:g})", PRESET + "P4.alpha"),
    fig("stops for good about {:.0f} cm short", BURGER + "P1/continuous.final_error*100"),
    fig("at phase 0 too, {:.0f} mm short", ROS2 + "P1/continuous.final_error*1e3"),
    # ---- Where the model disagrees: all_converge
    fig(
        "{:.1f} mm (P1) and {:.1f} mm (P2) from the goal",
        BURGER + "P1/continuous.final_error*1e3",
        BURGER + "P2/continuous.final_error*1e3",
    ),
    fig("truncation to steps of\n{:g} m/s.", FORMER + "truncate"),
    fig(
        "the robot still stops, {:.1f} mm out",
        plant("burger, no truncation") + "P1/continuous.final_error*1e3",
    ),
    fig("(the same dead zone, {:.5f} m/s per wheel)", FORMER + "wheel_quantum"),
    fig(
        "without the wheel units alone, {:.1f} mm out",
        plant("burger, no wheel quantum") + "P1/continuous.final_error*1e3",
    ),
    fig(
        "continuous converge ({:.2f} s and {:.2f} s; P4 continuous then does not\nstop within {:g} s)",
        plant("burger, no truncation, no quantum") + "P1/continuous.t_conv",
        plant("burger, no truncation, no quantum") + "P2/continuous.t_conv",
        "settings.horizon",
    ),
    fig("A {:g} ms controller period changes nothing", 'plants["burger, 0.1 ms"].dt_ctrl*1e3'),
    fig(
        "({:g} m/s^2: {:.2f} s and\n{:.2f} s;",
        'plants["burger, wheels 0.4 m/s^2"].profile.wheel_acceleration',
        'plants["burger, wheels 0.4 m/s^2"].measures.P1/continuous.t_conv',
        'plants["burger, wheels 0.4 m/s^2"].measures.P2/continuous.t_conv',
    ),
    fig(
        "{:g} m/s^2: {:.2f} s and {:.2f} s), but",
        'plants["burger, wheels 0.5 m/s^2"].profile.wheel_acceleration',
        'plants["burger, wheels 0.5 m/s^2"].measures.P1/continuous.t_conv',
        'plants["burger, wheels 0.5 m/s^2"].measures.P2/continuous.t_conv',
    ),
    fig(
        "at {:g} m/s^2 P1 continuous\nends {:.1f} mm out",
        'plants["burger, wheels 0.3 m/s^2"].profile.wheel_acceleration',
        'plants["burger, wheels 0.3 m/s^2"].measures.P1/continuous.final_error*1e3',
    ),
    fig(
        "at {:g} m/s^2 {:.1f} mm out",
        'plants["burger, wheels 0.6 m/s^2"].profile.wheel_acceleration',
        'plants["burger, wheels 0.6 m/s^2"].measures.P1/continuous.final_error*1e3',
    ),
    fig("(no {:g} truncation", FORMER + "truncate"),
    # ---- P1.continuous_along_diagonal
    fig("an L, {:.1f} mm from the line", IDEAL + "P1/continuous.off_line*1e3"),
    fig(
        "wheels that follow at {:g} m/s^2 and nothing else",
        "plants.ideal + wheels 1 m/s^2.profile.wheel_acceleration",
    ),
    fig(
        "{:.1f} mm of the line, and the observation holds",
        plant("ideal + wheels 1 m/s^2") + "P1/continuous.off_line*1e3",
    ),
    fig(
        "the path stays {:.1f} mm from the line; the truncation ({:.1f} mm without it)",
        BURGER + "P1/continuous.off_line*1e3",
        plant("burger, no truncation") + "P1/continuous.off_line*1e3",
    ),
    fig(
        "per-wheel clamp ({:.1f} mm without it)",
        plant("burger, no wheel clamp") + "P1/continuous.off_line*1e3",
    ),
    fig(
        "instant wheels put it back to\n{:.1f} mm.",
        plant("burger, instant wheels") + "P1/continuous.off_line*1e3",
    ),
    fig(
        "A {:g} ms period does not move it ({:.1f} mm)",
        'plants["burger, 0.1 ms"].dt_ctrl*1e3',
        'plants["burger, 0.1 ms"].measures.P1/continuous.off_line*1e3',
    ),
    # ---- P1.sampling_more_curved
    fig(
        "length over chord {:.3f} sampling\nagainst {:.3f} continuous;",
        IDEAL + "P1/sampling.curvature",
        IDEAL + "P1/continuous.curvature",
    ),
    fig(
        "{:.3f} against {:.3f}). The one exception",
        BURGER + "P1/sampling.curvature",
        BURGER + "P1/continuous.curvature",
    ),
    fig(
        "{:g} m/s^2 ({:.3f} against {:.3f}), is a plant",
        'plants["burger, wheels 0.3 m/s^2"].profile.wheel_acceleration',
        'plants["burger, wheels 0.3 m/s^2"].measures.P1/sampling.curvature',
        'plants["burger, wheels 0.3 m/s^2"].measures.P1/continuous.curvature',
    ),
    # ---- P2.slower
    fig(
        "P2 takes {:.1f} % longer in\nsampling mode and {:.1f} % in continuous mode, below the {:g} %",
        "plants.ideal." + LENGTHENING + "sampling*100",
        "plants.ideal." + LENGTHENING + "continuous*100",
        JUDGE + "clear*100",
    ),
    fig(
        "{:g} ms it is {:.1f} % and {:.1f} %",
        'plants["ideal, 0.1 ms"].dt_ctrl*1e3',
        'plants["ideal, 0.1 ms"].' + LENGTHENING + "sampling*100",
        'plants["ideal, 0.1 ms"].' + LENGTHENING + "continuous*100",
    ),
    fig(
        "(box with wheels at {:g} m/s^2: {:+.1f} %\ncontinuous, {:+.1f} % sampling)",
        "plants.ideal + wheels 1 m/s^2.profile.wheel_acceleration",
        "plants.ideal + wheels 1 m/s^2." + LENGTHENING + "continuous*100",
        "plants.ideal + wheels 1 m/s^2." + LENGTHENING + "sampling*100",
    ),
    fig(
        "without its dead zones ({:+.1f} % continuous, {:+.1f} %\nsampling)",
        "plants.burger, no truncation, no quantum." + LENGTHENING + "continuous*100",
        "plants.burger, no truncation, no quantum." + LENGTHENING + "sampling*100",
    ),
    fig("(k1 = 1/sqrt(2) against {:g})", PRESET + "P1.k1"),
    fig(
        "({:g} m/s^2: {:+.1f} % sampling, {:+.1f} % continuous",
        'plants["burger, wheels 0.5 m/s^2"].profile.wheel_acceleration',
        'plants["burger, wheels 0.5 m/s^2"].' + LENGTHENING + "sampling*100",
        'plants["burger, wheels 0.5 m/s^2"].' + LENGTHENING + "continuous*100",
    ),
    # ---- P3.x1_then_x2
    fig(
        "Sampling P3 settles x1 at {:.2f} s\nand x2 at {:.2f} s on the box",
        IDEAL + "P3/sampling.t_x1",
        IDEAL + "P3/sampling.t_x2",
    ),
    fig("brings x2 in first ({:.2f} s)", IDEAL + "P3/continuous.t_x2"),
    fig("out until {:.2f} s", IDEAL + "P3/continuous.t_x1"),
    fig(
        "{:.2f} s against {:.2f} s). Only slower wheels",
        BURGER + "P3/continuous.t_x1",
        BURGER + "P3/continuous.t_x2",
    ),
    fig(
        "({:g} m/s^2: x1 {:.2f} s, x2 {:.2f} s continuous)",
        'plants["burger, wheels 0.5 m/s^2"].profile.wheel_acceleration',
        'plants["burger, wheels 0.5 m/s^2"].measures.P3/continuous.t_x1',
        'plants["burger, wheels 0.5 m/s^2"].measures.P3/continuous.t_x2',
    ),
    # ---- P3.sampling_slower, P4.sampling_slower (sampling against continuous unless the page says)
    fig("same time ({:.2f} s and {:.2f} s)", IDEAL + "P4/sampling.t_conv", IDEAL + "P4/continuous.t_conv"),
    fig(
        "the driver's truncation ({:.2f} s against {:.2f} s)",
        plant("ideal + truncation") + "P4/sampling.t_conv",
        plant("ideal + truncation") + "P4/continuous.t_conv",
    ),
    fig(
        "wheels' acceleration ({:.2f} s against {:.2f} s) on the box",
        plant("ideal + wheels 1 m/s^2") + "P4/sampling.t_conv",
        plant("ideal + wheels 1 m/s^2") + "P4/continuous.t_conv",
    ),
    # on burger-clamp: continuous against sampling
    fig(
        "(P3 {:.2f} s against {:.2f} s, P4\n{:.2f} s against {:.2f} s)",
        BURGER + "P3/continuous.t_conv",
        BURGER + "P3/sampling.t_conv",
        BURGER + "P4/continuous.t_conv",
        BURGER + "P4/sampling.t_conv",
    ),
    fig(
        "(without it {:.2f} s\nagainst {:.2f} s)",
        plant("burger, no wheel clamp") + "P4/continuous.t_conv",
        plant("burger, no wheel clamp") + "P4/sampling.t_conv",
    ),
    fig(
        "slower wheels for P3 ({:g} m/s^2: {:.2f} s against {:.2f} s)",
        'plants["burger, wheels 0.5 m/s^2"].profile.wheel_acceleration',
        'plants["burger, wheels 0.5 m/s^2"].measures.P3/continuous.t_conv',
        'plants["burger, wheels 0.5 m/s^2"].measures.P3/sampling.t_conv',
    ),
    # ---- less_zigzag_with_valpha
    fig(
        "first {:g} s continuous P1 zigzags {:.1f} mm, P3 {:.1f} mm, P4 {:.1f} mm on the box",
        JUDGE + "initial_stage",
        *(IDEAL + f"{p}/continuous.zigzag*1e3" for p in ("P1", "P3", "P4")),
    ),
    fig(
        "(sampling: {:.1f},\n{:.1f}, {:.1f} mm, as published)",
        *(IDEAL + f"{p}/sampling.zigzag*1e3" for p in ("P1", "P3", "P4")),
    ),
    fig("in the first {:g} s it strays", JUDGE + "initial_stage"),
    fig(
        "{:.3f}, {:.3f} and {:.3f} rad from its period mean in continuous mode",
        *(IDEAL + f"{p}/continuous.heading_swing" for p in ("P1", "P3", "P4")),
    ),
    fig(
        "(sampling: {:.3f}, {:.3f},\n{:.3f} rad)",
        *(IDEAL + f"{p}/sampling.heading_swing" for p in ("P1", "P3", "P4")),
    ),
    fig("large for alpha = {:g} and {:g}", PRESET + "P3.alpha", PRESET + "P4.alpha"),
    fig(
        "box with wheels at {:g} m/s^2, {:.1f} / {:.1f} / {:.1f} mm",
        "plants.ideal + wheels 1 m/s^2.profile.wheel_acceleration",
        *(plant("ideal + wheels 1 m/s^2") + f"{p}/continuous.zigzag*1e3" for p in ("P1", "P3", "P4")),
    ),
    fig(
        "(heading {:.3f}, {:.3f}, {:.3f} rad)",
        *(plant("ideal + wheels 1 m/s^2") + f"{p}/continuous.heading_swing" for p in ("P1", "P3", "P4")),
    ),
    fig(
        "{:.1f} / {:.1f} / {:.1f} mm. The observation holds",
        *(BURGER + f"{p}/continuous.zigzag*1e3" for p in ("P1", "P3", "P4")),
    ),
    # ---- Reproduce
    fig("The full run took {:.1f} s", "seconds"),
]

# numbers the page sets itself, no record holds: each with its reason
STATED = {
    # the drift a_1 = 2 gamma |x1| (V_1) falls below the 0.01 m/s step for |x1| < 0.01 / (2 * 0.05)
    "within 0.1 m of the goal": "derived in the sentence: the truncation step over 2 gamma",
}
# figures that no record or code holds, kept out of the assertion by their quote, each with why:
# none (every figure of the page is a field of the record)
UNBACKED: dict[str, str] = {}


def _page() -> str:
    with open(f"{docblocks.ROOT}/{PAGE}", encoding="utf-8") as fh:
        return fh.read()


def test_every_decimal_number_of_docs_paper_is_a_named_figure():
    rest = prose(_page())  # without the generated blocks (each checked whole elsewhere) and the code
    assert_every_figure_named(rest, FIGURES, STATED | UNBACKED)


def test_each_generated_block_of_docs_paper_is_one_a_test_renders_from_the_record():
    """prose() drops every generated block; each of the page's is one that tests/test_docblocks.py
    (docblocks.BLOCKS) or tests/test_paper.py (studies.paper.BLOCKS) checks to be exactly its
    record's rendering."""
    on_page = set(re.findall(r"<!-- ([\w:-]+):begin -->", _page()))
    checked = {n for n, (p, _) in docblocks.BLOCKS.items() if p == PAGE} | set(paper.BLOCKS)
    assert on_page and on_page <= checked, sorted(on_page - checked)

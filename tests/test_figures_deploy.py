"""Every figure of docs/deploy.md, docs/architecture.md, docs/tutorial.md and docs/vfile.md held by
name: each decimal number of a page's prose is a field of the record, V file or code setting that
the quote around it names, exactly as printed (tests/records.py: Figure, unnamed_figures).

docs/deploy.md's paragraph on the dry run of the shipped file is rendered from its record
(benchmarks/records/dry_run.json; tests/test_docs.py checks it too): it is checked whole here and
taken out first. A figure the test computes from the code (a flag's default, which is no attribute)
or from the page's own example is in DERIVED / STATED; what no record or code holds (a test's
literal bound, a timing measured once) is in UNBACKED with its reason. A number outside every quote
fails the test."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from records import Figure, assert_every_figure_named, prose, unnamed_figures

ROOT = Path(__file__).resolve().parents[1]

DRY_RUN = "benchmarks/records/dry_run.json"  # benchmarks/dry_run.py: the dry run's compare.json
TUNED = "examples/tuned.json"  # the shipped V file
QUADRATIC = "examples/tuned_quadratic.json"  # the shipped file without a stop rule
BURGER = "controllers.profiles:BURGER"  # the default robot profile, the Burger as ROS 2 drives it
FITTED_PLANT = "test_compare:FITTED_PLANT"  # the robot of tests/test_compare.py's other-robot trial
DEFAULTS = "lyapopt.defaults"
COMPILE = "benchmarks/records/compile.json"  # benchmarks/compile.py: both CPU emitters in one run
STOP_DEFAULTS = "lyapopt.stoprule:StopRule"  # the stop rule's defaults (NamedTuple._field_defaults)


def _read(page: str) -> str:
    return (ROOT / page).read_text()


# -- docs/deploy.md ----------------------------------------------------------------------------

DEPLOY = [
    # In one process (tests/test_compare.py pins it)
    Figure("the paths part by up to {:.1f} mm", "test_compare:OFF_PHASE_DEVIATION_MM", ("",)),
    # Safety
    Figure("the shipped file's {:g} s", TUNED, ("controller.stop.settle",)),
    # Running a peer
    Figure("under the driver's {:g} m/s truncation", BURGER, ("truncate",)),
    # The simulated robot (the box's truncation is the driver's: lyapopt_tb3.sim uses its value)
    Figure("the bare box with the\ndriver's {:g} truncation", BURGER, ("truncate",)),
    Figure("a whole number of {:g} ms physics steps", "lyapopt_tb3.robot_model:PHYSICS_TIMESTEP", ("*1e3",)),
    # Parameters
    Figure("else the Burger's {:g} m/s\nand {:g} rad/s", BURGER, ("max_linear", "max_angular")),
    # What the node refuses to drive: the file without a stop rule
    Figure("outside the {:g} rad heading tolerance", QUADRATIC, ("controller.tol_heading",)),
    # Dry run by hand
    Figure(
        "the pose estimate with\ngain {:g}, the amplitude softened by {:g}, profile {}",
        TUNED,
        ("controller.estimator_gain", "controller.softening", "controller.robot.name"),
    ),
    # Comparing with the simulator
    Figure(
        "Burger with {:g} ms\nlatency, wheels clamped at {:g} m/s and speed scales {:g} / {:g}",
        FITTED_PLANT,
        ("command_latency*1e3", "wheel_limit", "linear_scale", "angular_scale"),
    ),
    Figure(
        "Above {:g} the recording is not this law's", "controllers.field.comparison:LAW_CHECK_LIMIT", ("",)
    ),
    Figure("Measured: {:.4f} on the dry run's trial", DRY_RUN, ("law_check.rms",)),
]


def _dry_run_default(flag: str) -> str:
    """The default of ``lyapopt dry-run``'s flag, from its parser (an argparse default, no attribute)."""
    from lyapopt_cli import _dryrun

    parser = argparse.ArgumentParser()
    _dryrun.add_parser(parser.add_subparsers())
    return getattr(parser.parse_args(["dry-run", "V.json"]), flag)


VERSION = "a version of Ubuntu or Python, not a figure"
DEPLOY_STATED = {
    "Ubuntu 24.04": VERSION,
    "Ubuntu 22.04": VERSION,
    "lyapopt needs Python 3.11": VERSION,
    "Python 3.11 virtual environment": VERSION,
}

TEST_COMPARE = (
    "a literal of tests/test_compare.py (an assertion's bound or the test's input), no module-level name"
)
TEST_ROS = "a literal bound of tests/test_deploy_ros.py's closed loop over ROS, no module-level name"
DEPLOY_UNBACKED = {
    "One step of 1 ms costs about 0.1 ms of CPU": "a timing of the MuJoCo plant measured once, no record",
    "under 0.02 on the P3 trial of the tests": TEST_COMPARE,
    "a 0.6 m/s teleop bag": TEST_COMPARE,
    "poses begin 0.6 s into P3's trial starts 1.00 s in": TEST_COMPARE,
    "t_conv to 2.5 s of": TEST_ROS,
    "saturated fraction\nto 0.1 of the simulator's": TEST_ROS,
}


def _deploy_rest() -> str:
    """docs/deploy.md's prose without the dry run's paragraph, which is checked whole."""
    from studies import headline

    text = _read("docs/deploy.md")
    rendered = headline.render_dry_run()
    assert rendered in text, "docs/deploy.md's dry run paragraph is not its record's rendering"
    return prose(text.replace(rendered, ""))


def _deploy_covered() -> dict[str, str]:
    derived = {f"(default {_dry_run_default('x0')})": "lyapopt dry-run's --x0 default, read from its parser"}
    return DEPLOY_STATED | derived | DEPLOY_UNBACKED


def test_every_figure_of_docs_deploy_is_named():
    assert_every_figure_named(_deploy_rest(), DEPLOY, _deploy_covered())


# -- docs/architecture.md ----------------------------------------------------------------------

ARCHITECTURE = [
    Figure("motor torque at {:g} V", "controllers.servo:XL430_12V", ("voltage",)),
    Figure("and {:g} V)", "controllers.servo:XL430_11V1", ("voltage",)),
    Figure("(time scaling, heading margin {:g},", f"{DEFAULTS}:TUNE_HEADING_MARGIN", ("",)),
    Figure("estimator gain {:g},", f"{DEFAULTS}:TUNE_ESTIMATOR_GAIN", ("",)),
    Figure("softening {:g}) and the bounds", f"{DEFAULTS}:TUNE_SOFTENING", ("",)),
    Figure("the bounds on kappa(V) ({:g};", f"{DEFAULTS}:KAPPA_MAX", ("",)),
    Figure("tune's lateral family {:g})", f"{DEFAULTS}:TUNE_KAPPA_MAX", ("lateral",)),
    # Process configuration: XLA's loop emitters against its fusion emitters, one run of each
    Figure(
        "compiled in {:.2f} s against {:.2f} s", COMPILE,
        ("settings.loop.closed_loop.compile_s", "settings.fusion.closed_loop.compile_s"),
    ),  # fmt: skip
    Figure(
        "part {:.2f} s against {:.2f} s, and ran in {:.3f} s against {:.3f} s", COMPILE,
        tuple(f"settings.{e}.closed_loop.{f}" for f in ("xla_compile_s", "run_s") for e in ("loop", "fusion")),
    ),  # fmt: skip
    Figure(
        "compiled in {:.2f} s against {:.2f} s and ran in {:.2f} ms\nagainst {:.2f} ms", COMPILE,
        ("settings.loop.j_x.compile_s", "settings.fusion.j_x.compile_s", "settings.loop.j_x.run_s*1e3",
         "settings.fusion.j_x.run_s*1e3"),
    ),  # fmt: skip
    Figure("that flag ({}.{}:", "lyapopt._config:LOOP_EMITTERS_JAXLIB", ("[0][0]", "[0][1]")),
]
ARCHITECTURE_STATED = {
    "(ROS 2 Jazzy, Python 3.11)": VERSION,
}


def test_every_figure_of_docs_architecture_is_named():
    rest = prose(_read("docs/architecture.md"))
    assert_every_figure_named(rest, ARCHITECTURE, ARCHITECTURE_STATED)


# -- docs/tutorial.md --------------------------------------------------------------------------


def test_every_figure_of_docs_tutorial_is_named():
    """The one decimal of the tutorial's prose is its own example's tolerance (step 5's block)."""
    text = _read("docs/tutorial.md")
    (tol,) = re.findall(r"driftless\.Loop\(.*\btol=(\d+\.\d+)\)", text)
    stated = {f"converged means |x| <= {tol} for good": "the tolerance step 5's own example sets (tol=)"}
    assert unnamed_figures(prose(text), [], stated) == []  # no figure: the page's own 0.05 only


# -- docs/vfile.md -----------------------------------------------------------------------------

VFILE = [
    Figure(
        "each absent key its default ({:g}, {:g}, {:g}, {:g}, {:g}, {:g})",
        STOP_DEFAULTS,
        tuple(
            f"_field_defaults.{k}"
            for k in ("deceleration", "margin", "heading_margin", "latency", "floor", "settle")
        ),
    ),
]


def test_every_figure_of_docs_vfile_is_named():
    assert_every_figure_named(prose(_read("docs/vfile.md")), VFILE)


# -- the lists ---------------------------------------------------------------------------------


def test_the_lists_are_not_empty():
    assert len(DEPLOY) >= 10 and len(ARCHITECTURE) >= 7 and VFILE

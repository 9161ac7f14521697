"""The controller as one value (controllers.spec.ControllerSpec): one reader and one writer of a V
file's controller section (docs/vfile.md), equal to what the V file's readers gave before."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from controllers.controller import GradientLaw, Mode, Saturation
from controllers.laws import GradientGains
from controllers.profiles import BURGER, IDEAL, from_json
from controllers.spec import ControllerSpec
from lyapopt import vfile
from lyapopt.stoprule import IMMEDIATE, StopRule

ROOT = Path(__file__).resolve().parents[1]
V_FILES = sorted(
    p
    for p in [*ROOT.glob("examples/*.json"), *ROOT.glob("benchmarks/records/**/*.json")]
    if '"lyapopt.V/1"' in p.read_text()[:20000] and '"controller"' in p.read_text()
)
GOOD = dict(
    law="gradient", gamma=0.05, k1=0.5, k2=8.0, omega=6.28, mode="sampling", period=5e-4, max_linear=0.22,
    max_angular=2.84, tol_position=0.005, tol_heading=0.05,
)  # fmt: skip


def test_there_are_shipped_v_files_with_a_controller_section():
    assert len(V_FILES) >= 7 and ROOT / "examples" / "tuned.json" in V_FILES


@pytest.mark.parametrize("path", V_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_shipped_section_reads_as_the_v_file_read_it_and_writes_back(path):
    """The spec of each shipped section writes what the V file's own validation kept, the robot
    profile by value with every field the present format has (older files lack some, at their
    defaults); read again it is the same spec."""
    raw = json.loads(path.read_text())["controller"]
    spec = ControllerSpec.from_json(raw)
    old = vfile.parse_controller(raw)
    new = spec.to_json()
    assert {k: v for k, v in new.items() if k != "robot"} == {k: v for k, v in old.items() if k != "robot"}
    if "robot" in old:
        assert from_json(new["robot"]) == from_json(old["robot"])
    assert ControllerSpec.from_json(new) == spec
    assert spec.profile.max_linear == raw["max_linear"] and spec.profile.max_angular == raw["max_angular"]


def test_the_fields_of_the_shipped_file():
    spec = ControllerSpec.from_json(json.loads((ROOT / "examples" / "tuned.json").read_text())["controller"])
    assert (spec.mode, spec.saturation, spec.period) == (Mode.CONTINUOUS, Saturation.TIME_SCALE, 0.002)
    assert (spec.heading_margin, spec.estimator_gain, spec.robot.name) == (0.5, 1.0, "burger")
    assert spec.gains.k1 * spec.gains.k2 == pytest.approx(4.0, abs=1e-9)


def test_a_section_without_profile_or_stop_rule():
    """No robot: the Burger with the section's box; no stop: the published immediate rule."""
    spec = ControllerSpec.from_json(dict(GOOD, max_linear=0.2))
    assert spec.robot is None and spec.profile == BURGER.replace(max_linear=0.2)
    assert spec.stop == IMMEDIATE and spec.heading_margin == math.inf and spec.estimator_gain is None
    assert spec.to_json()["stop"] == "immediate"
    assert ControllerSpec.from_json({**GOOD, "stop": {}}).stop == StopRule()


@pytest.mark.parametrize(
    "change,message",
    [
        ({"k2": 7.0}, "k1' * 'controller.k2' must equal 4"),
        ({"mode": "fast"}, "'controller.mode' must be 'sampling' or 'continuous'"),
        ({"period": 0.0}, "'controller.period' must be a finite number > 0"),
        ({"period": 2.0}, "'controller.period' must be in (0, 1] s"),
        ({"gamma": float("nan")}, "'controller.gamma' must be a finite number"),
        ({"gamma": True}, "'controller.gamma' has the wrong type"),
        ({"law": "pid"}, "'controller.law' must be 'gradient'"),
        ({"extra": 1}, "unknown keys ['extra']"),
        ({"saturation": "scale"}, "'controller.saturation' must be 'clip', or 'time_scale'"),
        ({"saturation": "time_scale"}, "'time_scale' with mode 'continuous'"),
        ({"estimator_gain": 0.5}, "'controller.estimator_gain' needs mode 'continuous'"),
        ({"estimator_gain": 2.0, "mode": "continuous"}, "'controller.estimator_gain' must be a number in (0, 1]"),
        ({"heading_margin": -1.0}, "'controller.heading_margin' must be a number in [0, inf) rad"),
        ({"softening": -1.0}, "'controller.softening' must be a finite number >= 0"),
        ({"robot": {"schema": "x"}}, "'controller.robot' must be a robot profile object"),
        ({"robot": BURGER.replace(max_linear=0.3).to_json()}, "'controller.max_linear' (0.22) must equal 'controller.robot.max_linear'"),
        ({"stop": {"margin": -1}}, "controller.stop"),
    ],
)
def test_every_bad_field_is_named_as_the_v_file_named_it(change, message):
    doc = {**GOOD, **change}
    with pytest.raises(vfile.VFileError) as new:
        ControllerSpec.from_json(doc)
    assert message in str(new.value)
    with pytest.raises(vfile.VFileError) as old:
        vfile.parse_controller(doc)
    assert str(new.value) == str(old.value)


def test_of_checks_what_it_makes_and_writes_what_scoring_wrote():
    """``of`` (tune, score, optimize-V) writes the section the former writer wrote, the profile by
    value; a gains pair off k1 k2 = 4 is refused by name."""
    gains = GradientGains(np.float64(0.05), 0.5, 8.0, 6.28, 0.0)
    spec = ControllerSpec.of(gains, mode="sampling", period=5e-4, robot=IDEAL, tol_position=0.005, tol_heading=0.05)
    old = vfile.controller_section(
        gamma=0.05, k1=0.5, k2=8.0, omega=6.28, mode="sampling", period=5e-4, max_linear=IDEAL.max_linear,
        max_angular=IDEAL.max_angular, tol_position=0.005, tol_heading=0.05, robot=IDEAL.to_json(),
    )  # fmt: skip
    assert spec.to_json() == old and list(spec.to_json()) == [*vfile.CONTROLLER_KEYS, "robot", "stop"]
    with pytest.raises(vfile.VFileError, match="must equal 4"):
        ControllerSpec.of(gains._replace(k2=7.0), mode="sampling", period=5e-4, robot=IDEAL, tol_position=0.005,
                          tol_heading=0.05)  # fmt: skip


def test_the_controller_and_law_params_of_a_spec_are_those_of_the_section():
    """spec.controller(V) is the Controller that controller_settings + controller_of made from the
    same section; law_params repeats V's parameters over a batch."""
    from controllers.settings import controller_of, controller_settings
    from lyapopt.candidates import VALPHA

    raw = json.loads((ROOT / "examples" / "tuned.json").read_text())["controller"]
    spec = ControllerSpec.from_json(raw)
    assert spec.controller(VALPHA.V) == controller_of(controller_settings(raw, IDEAL, 5.0), VALPHA.V)
    assert isinstance(spec.controller(None).law, GradientLaw)
    params = spec.law_params({"alpha": np.array(2.0)}, batch=3)
    assert params.v_params["alpha"].shape == (3,) and params.gains == spec.gains


def test_the_spec_of_settings_is_the_section_the_former_writer_wrote():
    """tune's and score's V files: the section of a Settings (its controller's profile, else the
    plant's, by value) equals what vfile.controller_section wrote from the same fields."""
    from controllers.settings import Settings

    gains = GradientGains(0.2, 2.0, 2.0, 2 * math.pi / 2.1, 0.01)
    for settings in (
        Settings(robot=IDEAL, dt_ctrl=0.002, tol_position=0.01),
        Settings(robot=IDEAL, controller_profile=BURGER, mode="continuous", saturation="time_scale",
                 estimator_gain=1.0, heading_margin=0.5, dt_ctrl=0.002, stop=StopRule(margin=0.002)),
    ):  # fmt: skip
        robot = settings.controller_profile or settings.robot
        old = vfile.controller_section(
            gamma=0.2, k1=2.0, k2=2.0, omega=gains.omega, mode=settings.mode.value, period=0.002,
            max_linear=robot.max_linear, max_angular=robot.max_angular, tol_position=settings.tol_position,
            tol_heading=settings.tol_heading, robot=robot.to_json(), saturation=settings.saturation.value,
            heading_margin=settings.heading_margin, estimator_gain=settings.estimator_gain, softening=0.01,
            stop=settings.stop,
        )  # fmt: skip
        from controllers.spec import spec_of_settings

        assert spec_of_settings(gains, settings).to_json() == old

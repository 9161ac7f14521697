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
from lyapopt.stoprule import IMMEDIATE, StopRule, stop_rule_from_json, stop_rule_json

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
    """The spec of each shipped section writes what the V file's own validation kept: the fields
    as written, the stop rule in full ("immediate" where the section has none), the robot profile
    by value with every field the present format has (older files lack some, at their defaults);
    read again it is the same spec."""
    raw = json.loads(path.read_text())["controller"]
    spec = ControllerSpec.from_json(raw)
    new = spec.to_json()
    kept = {k: v for k, v in raw.items() if k not in ("robot", "stop")}
    rule = stop_rule_from_json(raw["stop"], raw["tol_position"], raw["tol_heading"], "stop") if "stop" in raw else IMMEDIATE
    assert {k: v for k, v in new.items() if k != "robot"} == {**kept, "stop": stop_rule_json(rule)}
    assert ("robot" in new) == ("robot" in raw)
    if "robot" in raw:
        assert from_json(new["robot"]) == from_json(raw["robot"])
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
        ({"k2": 7.0}, "fields 'controller.k1' * 'controller.k2' must equal 4 (docs/math.md section 2), got 0.5 * 7 = 3.5"),
        ({"mode": "fast"}, "field 'controller.mode' must be 'sampling' or 'continuous', got 'fast'"),
        ({"period": 0.0}, "field 'controller.period' must be a finite number > 0, got 0.0"),
        ({"period": 2.0}, "field 'controller.period' must be in (0, 1] s, got 2.0"),
        ({"gamma": float("nan")}, "field 'controller.gamma' must be a finite number > 0, got nan"),
        ({"gamma": True}, "field 'controller.gamma' has the wrong type: bool"),
        ({"law": "pid"}, "field 'controller.law' must be one of gradient, astolfi, aicardi, graceful, got 'pid'"),
        ({"extra": 1}, "field 'controller' has unknown keys ['extra']; allowed: law, gamma, k1, k2, omega, mode, "
                       "period, max_linear, max_angular, tol_position, tol_heading, robot, saturation, heading_margin, "
                       "estimator_gain, softening, stop"),
        ({"saturation": "scale"}, "field 'controller.saturation' must be 'clip', or 'time_scale' with mode 'continuous', got 'scale'"),
        ({"saturation": "time_scale"}, "field 'controller.saturation' must be 'clip', or 'time_scale' with mode 'continuous', got 'time_scale'"),
        ({"estimator_gain": 0.5}, "field 'controller.estimator_gain' needs mode 'continuous', got mode 'sampling'"),
        ({"estimator_gain": 2.0, "mode": "continuous"},
         "field 'controller.estimator_gain' must be a number in (0, 1] (1: trust every pose; absent: no estimator), got 2.0"),
        ({"heading_margin": -1.0},
         "field 'controller.heading_margin' must be a number in [0, inf) rad (absent: the heading unwound), got -1.0"),
        ({"softening": -1.0}, "field 'controller.softening' must be a finite number >= 0 (0: the published amplitude), got -1.0"),
        ({"robot": {"schema": "x"}}, "field 'controller.robot' must be a robot profile object (schema 'lyapopt.robot/1')"),
        ({"robot": BURGER.replace(max_linear=0.3).to_json()}, "field 'controller.max_linear' (0.22) must equal 'controller.robot.max_linear' (0.3)"),
        ({"stop": {"margin": -1}}, "field 'controller.stop.margin' must be a number in [0, 0.005] m, got -1"),
    ],
)  # fmt: skip
def test_every_bad_field_is_named_as_the_v_file_named_it(change, message):
    """Each message is, word for word, the one the V file's former reader gave."""
    doc = {**GOOD, **change}
    with pytest.raises(vfile.VFileError) as new:
        ControllerSpec.from_json(doc)
    assert str(new.value) == message


def test_of_checks_what_it_makes_and_writes_what_scoring_wrote():
    """``of`` (tune, score, optimize-V) writes the section the former writer wrote, the profile by
    value; a gains pair off k1 k2 = 4 is refused by name."""
    gains = GradientGains(np.float64(0.05), 0.5, 8.0, 6.28, 0.0)
    spec = ControllerSpec.of(gains, mode="sampling", period=5e-4, robot=IDEAL, tol_position=0.005, tol_heading=0.05)
    old = {
        "law": "gradient", "gamma": 0.05, "k1": 0.5, "k2": 8.0, "omega": 6.28, "mode": "sampling", "period": 5e-4,
        "max_linear": 0.22, "max_angular": 2.84, "tol_position": 0.005, "tol_heading": 0.05, "robot": IDEAL.to_json(),
        "stop": {"deceleration": 1.0, "margin": 0.0025, "heading_margin": 0.01, "latency": 0.01, "floor": 0.02},
    }  # fmt: skip
    assert spec.to_json() == old and list(spec.to_json()) == list(old)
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
    plant's, by value) equals what the former writer (vfile.controller_section) wrote from the
    same fields, key for key and in its order."""
    from controllers.settings import Settings
    from controllers.spec import spec_of_settings

    gains = GradientGains(0.2, 2.0, 2.0, 2 * math.pi / 2.1, 0.01)
    head = dict(law="gradient", gamma=0.2, k1=2.0, k2=2.0, omega=2 * math.pi / 2.1)
    stop = {"deceleration": 1.0, "margin": 0.0025, "heading_margin": 0.01, "latency": 0.01, "floor": 0.02}
    for settings, old in (
        (Settings(robot=IDEAL, dt_ctrl=0.002, tol_position=0.01),
         {**head, "mode": "sampling", "period": 0.002, "max_linear": 0.22, "max_angular": 2.84, "tol_position": 0.01,
          "tol_heading": 0.05, "robot": IDEAL.to_json(), "softening": 0.01, "stop": stop}),
        (Settings(robot=IDEAL, controller_profile=BURGER, mode="continuous", saturation="time_scale",
                  estimator_gain=1.0, heading_margin=0.5, dt_ctrl=0.002, stop=StopRule(margin=0.002)),
         {**head, "mode": "continuous", "period": 0.002, "max_linear": 0.22, "max_angular": 2.84,
          "tol_position": 0.005, "tol_heading": 0.05, "robot": BURGER.to_json(), "saturation": "time_scale",
          "heading_margin": 0.5, "estimator_gain": 1.0, "softening": 0.01, "stop": {**stop, "margin": 0.002}}),
    ):  # fmt: skip
        new = spec_of_settings(gains, settings).to_json()
        assert new == old and list(new) == list(old)


def test_a_v_of_another_system_is_refused_by_the_robots_closed_loop(tmp_path):
    """A V file of brockett3 (optimize-V --system) given to the unicycle's closed loop (simulate
    --V, the node's spec) is refused in one line naming the file and pointing to --system, not fed
    to a 3-state law."""
    from lyapopt_tb3.params import ParameterError, resolve

    from controllers.spec import check_unicycle
    from lyapopt_cli import main

    out = tmp_path / "b3.json"
    assert main(["optimize-V", "--system", "brockett3", "--family", "diag", "--steps", "5", "--out", str(out)]) == 0
    vf = vfile.load(str(out))
    with pytest.raises(vfile.VFileError, match="system 'brockett3'.*--system brockett3"):
        check_unicycle(vf, "x")
    assert main(["simulate", "--V", str(out), "--T", "1"]) == 2
    with pytest.raises(ParameterError, match=r"parameter 'spec': .*system 'brockett3'"):
        resolve({"spec": str(out), "preset": "P1"}, environ={}, preset_named=True)

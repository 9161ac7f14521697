"""The V file: every field validated, each error names its field."""

import copy
import json

import numpy as np
import pytest

from lyapopt import vfile
from lyapopt.candidates import QUADRATIC
from lyapopt.problem import Problem
from lyapopt.quadrature import GaussLegendre

PARAMS = {"l1": 1.0, "l2": 0.25, "l3": 0.0625, "r1": 0.1, "r2": -0.3, "r3": 0.2}


@pytest.fixture()
def doc():
    return vfile.build_document(
        QUADRATIC,
        PARAMS,
        Problem(rule=GaussLegendre(16)),
        0.05,
        1e-6,
        {"kappa_max": 16.0, "kappa": 16.0, "satisfied": True},
        {"lyapopt_version": "0.1.0", "date": "2026-12-13T00:00:00+00:00", "seed": 0, "command": "test"},
    )


def test_matrix_is_the_quadratic_form(doc):
    P = np.array(doc["matrix"])
    np.testing.assert_allclose(sorted(np.linalg.eigvalsh(P)), [0.0625, 0.25, 1.0], rtol=1e-12)
    parsed = vfile.parse(doc)
    assert parsed.family is QUADRATIC and parsed.problem.rule == GaussLegendre(16)


def mutate(doc, path, value):
    d = copy.deepcopy(doc)
    target = d
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return d


@pytest.mark.parametrize(
    "path,value,message",
    [
        (("schema",), "lyapopt.V/9", "field 'schema' is 'lyapopt.V/9'"),
        (("family",), KeyError, "field 'family' is missing"),
        (("family",), "cubic", "field 'family': unknown family 'cubic'"),
        (("params", "l2"), -1.0, "l2 = -1 is not allowed"),
        (("params", "r1"), KeyError, "missing parameter 'r1'"),
        (("system",), "boat", "field 'system': unknown system 'boat'"),
        (("domain",), [[-1, 1], [-1, 1]], "field 'domain' must be 3 pairs"),
        (("domain", 1), [1, -1], "axis 2 is empty or inverted"),
        (("U",), {"kind": "box", "bounds": [1.0]}, "U: U box: need 2 bounds"),
        (("U", "kind"), "disc", "U.kind"),
        (("q",), 0, "field 'q' must be a finite number > 0"),
        (("q",), "two", "field 'q' has the wrong type"),
        (("rule",), "gauss:2", "field 'rule'"),
        (("J",), float("nan"), "field 'J' must be a finite number"),
        (("J_err",), -1.0, "field 'J_err' must be a finite number >= 0"),
        (("constraint", "kappa"), KeyError, "field 'constraint.kappa' is missing"),
        (("constraint", "satisfied"), False, "violates its regularity constraint"),
        (("provenance", "date"), KeyError, "field 'provenance.date' is missing"),
        (("matrix",), [[1, 0, 0], [0, -1, 0], [0, 0, 1]], "symmetric positive definite"),
    ],
)
def test_every_bad_field_is_named(doc, path, value, message, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(mutate(doc, path, value)))
    with pytest.raises(vfile.VFileError, match=None) as info:
        vfile.load(str(bad))
    assert message in str(info.value) and str(bad) in str(info.value)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(vfile.VFileError, match="cannot read"):
        vfile.load(str(tmp_path / "missing.json"))
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(vfile.VFileError, match="not valid JSON"):
        vfile.load(str(broken))


def test_a_controller_section_without_a_stop_rule_stops_at_once(doc, tmp_path):
    """A section written before the stop rule existed (no ``stop``) runs the published immediate
    rule it was tuned under; ``"stop": {}`` is the default rule; every command writes it out
    (ControllerSpec.of, what tune, score and optimize-V write; ControllerSpec.from_json reads it)."""
    from controllers.laws import GradientGains
    from controllers.profiles import BURGER
    from controllers.spec import ControllerSpec, file_spec
    from lyapopt.stoprule import IMMEDIATE, StopRule, stop_rule_json

    section = ControllerSpec.of(
        GradientGains(1.0, 1.0, 4.0, 3.0), mode="continuous", period=0.002, robot=BURGER,
        tol_position=0.005, tol_heading=0.05,
    ).to_json()  # fmt: skip
    assert (section["max_linear"], section["max_angular"]) == (0.22, 2.84)
    assert section["stop"] == stop_rule_json(StopRule())  # written out: the default rule
    old = {k: v for k, v in section.items() if k != "stop"}
    assert ControllerSpec.from_json(old).stop == IMMEDIATE
    assert ControllerSpec.from_json(old).to_json()["stop"] == "immediate"
    assert ControllerSpec.from_json({**old, "stop": {}}).stop == StopRule()
    written = ControllerSpec.from_json({**old, "stop": {}}).to_json()["stop"]
    assert written == {k: v for k, v in StopRule()._asdict().items() if k != "settle"}  # settle 0: not written
    path = tmp_path / "old.json"
    vfile.write(str(path), {**doc, "controller": old})
    assert file_spec(vfile.load(str(path))).stop == IMMEDIATE
    assert "stop" not in vfile.load(str(path)).raw["controller"]  # the file as it is

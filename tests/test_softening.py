"""The softened oscillation amplitude (controllers.laws.oscillation_amplitudes, docs/math.md
section 2, "Softened amplitude"): known answers, the laws it obeys for every a_12, and the node
running it as the simulator does (parity 1e-12)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import BURGER, GradientGains, Settings, simulate
from controllers.laws import oscillation_amplitudes
from controllers.spec import ControllerSpec
from lyapopt.errors import InputError
from lyapopt.oscillation import check_softening

ROOT = Path(__file__).resolve().parents[1]


def _amp(a12: float, delta: float, omega: float = 10.0, k1: float = 0.5) -> np.ndarray:
    g = GradientGains(1.0, k1, 4.0 / k1, omega, delta)
    return np.asarray(oscillation_amplitudes(jnp.array([0.0, 0.0, a12]), g))


def test_known_answers():
    # delta = 0: the published k sqrt(omega |a_12|), sign(a_12) on the first input
    np.testing.assert_allclose(_amp(0.4, 0.0), [0.5 * 2.0, 8.0 * 2.0], rtol=1e-15)
    np.testing.assert_allclose(_amp(-0.4, 0.0), [-1.0, 16.0], rtol=1e-15)
    # delta = 0.01, a_12 = 0.4: sqrt(10) (sqrt(0.41) - 0.1)
    root = math.sqrt(10.0) * (math.sqrt(0.41) - 0.1)
    np.testing.assert_allclose(_amp(0.4, 0.01), [0.5 * root, 8.0 * root], rtol=1e-14)
    np.testing.assert_array_equal(_amp(0.0, 0.01), [0.0, 0.0])


@settings(max_examples=200, deadline=None)
@given(st.floats(1e-9, 1e3), st.floats(1e-6, 1.0))
def test_softened_amplitude_is_below_the_published_one_and_linear_near_zero(a12, delta):
    """0 < A_delta < A_0 for every a_12 != 0; A_delta / A_0 -> 1 for |a_12| >> delta, and
    A_delta ~ sqrt(omega) |a_12| / (2 sqrt(delta)) for |a_12| << delta (noise is not amplified)."""
    soft, plain = _amp(a12, delta)[1], _amp(a12, 0.0)[1]
    assert 0 < soft < plain
    linear = 8.0 * math.sqrt(10.0) * a12 / (2 * math.sqrt(delta))
    assert soft <= linear * (1 + 1e-12)
    if a12 < 1e-3 * delta:
        assert soft == pytest.approx(linear, rel=2e-3)
    if a12 > 1e4 * delta:
        assert soft == pytest.approx(plain, rel=2e-2)


def test_bad_softening_names_itself():
    for bad in (-0.1, math.inf, math.nan, True, "0.1"):
        with pytest.raises(InputError, match="softening must be a finite number >= 0"):
            check_softening(bad)


def test_the_node_runs_the_softened_law():
    """The tuned law of examples/tuned.json with softening 0.05 (time scaling, burger), from
    (0.5, 0.5, pi/2): the node's raw commands equal the simulator's to 1e-12 of the largest."""
    from lyapopt_tb3.law import LawState, make_update
    from test_deploy_law import node_law

    from lyapopt.candidates import get_family

    doc = json.loads((ROOT / "examples" / "tuned.json").read_text())
    c, family = doc["controller"], get_family(doc["family"])
    params = family.validate(doc["params"])
    gains = ControllerSpec.from_json({**c, "softening": 0.05}).gains
    s = Settings(
        mode="continuous", dt_ctrl=0.002, horizon=4.0, robot=BURGER, saturation="time_scale",
        heading_margin=0.5, block=1, log=True,
    )  # fmt: skip
    _, tr = simulate(
        s, np.array([[0.5, 0.5, math.pi / 2]]), V=family.V,
        v_params={k: np.asarray(v)[None] for k, v in params.items()}, gains=gains,
    )  # fmt: skip
    t, x, u_raw, _ = (np.asarray(a)[0] for a in tr[:4])
    update, state, out = (
        make_update(node_law(family.V, params, gains, "continuous", BURGER, 0.005, 0.05, "time_scale", 0.5)),
        LawState(),
        [],
    )
    for k in range(len(t)):
        state, up = update(state, x[k], float(t[k]))
        out.append(up.u_raw)
    assert np.max(np.abs(np.array(out) - u_raw)) <= 1e-12 * np.max(np.abs(u_raw))
    plain = ControllerSpec.from_json({**c, "softening": 0.0}).gains
    assert not np.allclose(np.asarray(oscillation_amplitudes(jnp.array([0, 0, 0.05]), gains)),
                           np.asarray(oscillation_amplitudes(jnp.array([0, 0, 0.05]), plain)))  # fmt: skip


def test_one_estimator_gain_check_names_the_field_and_the_range():
    """lyapopt.oscillation.check_estimator_gain serves the simulator, the V file and the CLI."""
    from lyapopt.oscillation import check_estimator_gain
    from lyapopt.vfile import VFileError

    for ok in (1, 0.5, 1e-9):
        assert check_estimator_gain(ok) == float(ok)
    for bad in (0, -0.1, 1.0000001, True, "1", float("nan"), None):
        with pytest.raises(VFileError, match=r"^field 'g' must be a number in \(0, 1\] \(1: trust every pose; x\)"):
            check_estimator_gain(bad, "field 'g'", VFileError, off="; x")

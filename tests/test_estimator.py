"""The pose estimate (controllers.estimator, docs/math.md section 2, "The pose estimate"): known
answers for the correction and the prediction, and in the simulator: exact where the robot is its
model, the latency's cost removed, bad settings refused."""

from __future__ import annotations

import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from controllers import IDEAL, Settings, simulate
from controllers.estimator import ahead, check_gain, corrected, latency_updates, predicted_pose
from controllers.profiles import BURGER_CLAMP
from controllers.spec import file_spec
from lyapopt import vfile
from lyapopt.errors import InputError
from lyapopt.stoprule import IMMEDIATE

# the former burger-instant (no motor loop, no refusal): these numbers were made on it
BURGER_INSTANT = BURGER_CLAMP.replace(name="burger-instant", wheel_acceleration=None)


def test_the_correction_moves_the_share_of_the_difference_and_keeps_the_heading_branch():
    est = jnp.array([0.1, 0.2, 3.1])
    z = jnp.array([0.3, 0.0, -3.1])  # 0.083 rad ahead of the estimate, across pi
    np.testing.assert_allclose(corrected(est, z, 1.0), [0.3, 0.0, 2 * math.pi - 3.1], atol=1e-15)
    np.testing.assert_allclose(corrected(est, z, 0.5), [0.2, 0.1, math.pi], atol=1e-15)
    far = jnp.array([0.0, 0.0, 4 * math.pi + 0.5])  # an estimate that unwound two turns
    assert float(corrected(far, jnp.array([0.0, 0.0, 0.3]), 1.0)[2]) == pytest.approx(4 * math.pi + 0.3)


def test_prediction_known_answers():
    """Pure rotation, pure translation and reverse; on the burger, through its firmware path."""
    h, x = 0.002, jnp.array([0.0, 0.0, 0.0])
    np.testing.assert_allclose(ahead(x, [jnp.array([0.0, 1.0])] * 5, IDEAL, h), [0.0, 0.0, 0.01], atol=1e-15)
    np.testing.assert_allclose(ahead(x, [jnp.array([0.1, 0.0])] * 5, IDEAL, h), [0.001, 0.0, 0.0], atol=1e-15)
    back = predicted_pose(jnp.array([0.0, 0.0, math.pi / 2]), jnp.array([-0.2, 0.0]), IDEAL, 0.01)
    np.testing.assert_allclose(back, [0.0, -0.002, math.pi / 2], atol=1e-15)
    # burger: 1 rad/s is +-0.08 m/s per wheel, 101 whole wheel units of 0.000791 m/s
    q = BURGER_INSTANT.wheel_quantum
    turned = ahead(x, [jnp.array([0.0, 1.0])] * 5, BURGER_INSTANT, h)
    np.testing.assert_allclose(turned, [0.0, 0.0, 5 * h * math.trunc(0.08 / q) * q / 0.08], atol=1e-15)
    # 0.3 m/s is clamped at the wheel: the burger moves at the wheel limit (whole units), not 0.3
    fast = predicted_pose(x, jnp.array([0.3, 0.0]), BURGER_INSTANT, 1.0)
    assert float(fast[0]) == pytest.approx(math.trunc(BURGER_INSTANT.wheel_limit / q) * q, abs=1e-12)
    assert ahead(x, [], BURGER_INSTANT, h) is x


def test_latency_in_periods_and_gain_range():
    assert latency_updates(0.01, 0.002) == 5 and latency_updates(0.0, 0.002) == 0
    assert latency_updates(0.003, 0.002) == 2  # half up
    assert check_gain(None) is None and check_gain(1) == 1.0
    for bad in (0.0, 1.01, -0.5, True, "1"):
        with pytest.raises(InputError, match=r"estimator_gain must be a number in \(0, 1\] \(1: trust every pose; None: no estimator\)"):
            check_gain(bad)


ROOT = Path(__file__).resolve().parents[1]


def _tuned_like(**kw):
    """Settings of the tuned law of examples/tuned.json (continuous, time scaling), overridden; the
    published stop rule (stop at once, at any update), so that the stop update shows the estimate
    alone (the default rule decides at fresh poses only: tests/test_stopping.py)."""
    base = dict(
        mode="continuous", dt_ctrl=0.002, horizon=15.0, saturation="time_scale", block=5, heading_margin=0.5,
        stop=IMMEDIATE,
    )  # fmt: skip
    return Settings(**{**base, **kw}), vfile.load(str(ROOT / "examples" / "tuned.json"))


def _run(settings, vf, x0, seed=0):
    n, c = len(x0), file_spec(vf)
    return simulate(
        settings, np.asarray(x0), V=vf.family.V,
        v_params={k: np.repeat(np.asarray(v)[None], n, axis=0) for k, v in vf.params.items()},
        gains=c.gains, seed=seed,
    )[0]  # fmt: skip


@pytest.mark.parametrize("gain", [0.05, 0.5, 1.0])
def test_where_the_robot_is_its_model_the_estimate_changes_nothing(gain):
    """Poses at every update, no latency, no noise, a robot without unpredicted effects: the
    estimate is the pose, so every metric equals the run without the estimator."""
    x0 = [[-0.5, -0.5, 0.0], [0.3, 0.6, 2.5]]
    base, p = _tuned_like(robot=BURGER_INSTANT)
    off = _run(base, p, x0)
    on = _run(Settings(**{**base.__dict__, "estimator_gain": gain}), p, x0)
    np.testing.assert_allclose(np.asarray(on.t_stop), np.asarray(off.t_stop), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(on.path_length), np.asarray(off.path_length), rtol=1e-9)


@pytest.mark.parametrize("robot", [IDEAL, BURGER_INSTANT], ids=lambda r: r.name)
def test_with_exact_prediction_latency_only_delays_the_run(robot):
    """40 ms of command latency on a robot that is its model: the command the law computes at
    update k from the predicted pose x_(k+n) acts from update k + n, so the run is the latency-free
    run delayed by n updates, and the controller stops at the same update (t_stop, the time the
    controller stops, equal to 1e-9 s; the stop reaches the wheels 40 ms later). Without the
    estimator the law acts on a 40 ms old pose and the run changes."""
    x0 = [[-0.5, -0.5, 0.0], [0.5, 0.0, math.pi / 2], [0.0, 0.6, math.pi]]
    fast, vf = _tuned_like(robot=robot)
    late = robot.replace(command_latency=0.04)
    t0 = np.asarray(_run(fast, vf, x0).t_stop)
    t_late = np.asarray(_run(_tuned_like(robot=late)[0], vf, x0).t_stop)
    estimated = _run(_tuned_like(robot=late, estimator_gain=1.0)[0], vf, x0)
    assert np.all(np.isfinite(t0))
    np.testing.assert_allclose(np.asarray(estimated.t_stop), t0, rtol=0, atol=1e-9)
    assert np.max(np.abs(t_late - t0)) > 0.03


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(estimator_gain=0.0), r"estimator_gain must be a number in \(0, 1\] \(1: trust every pose; None: no estimator\)"),
        (dict(estimator_gain=2.0), r"estimator_gain must be a number in \(0, 1\] \(1: trust every pose; None: no estimator\)"),
        (
            dict(estimator_gain=0.5, mode="sampling", saturation="clip"),
            "needs the gradient controller in continuous",
        ),
    ],
)
def test_bad_estimator_settings_name_the_field(kw, message):
    with pytest.raises(InputError, match=message):
        _tuned_like(**kw)


def test_the_estimator_predicts_with_its_model_not_with_the_robot():
    """The node knows its robot only through the V file's profile (Settings.controller_profile): a
    model without the robot's 40 ms of latency predicts nothing across it, and the run is not the
    delayed latency-free run any more; a model with it (or none: the robot itself) restores it."""
    x0 = [[-0.5, -0.5, 0.0], [0.5, 0.0, math.pi / 2], [0.0, 0.6, math.pi]]
    fast, vf = _tuned_like(robot=IDEAL)
    late = IDEAL.replace(command_latency=0.04)
    t0 = np.asarray(_run(fast, vf, x0).t_stop)
    told = _run(_tuned_like(robot=late, estimator_gain=1.0, controller_profile=late)[0], vf, x0)
    blind = _run(_tuned_like(robot=late, estimator_gain=1.0, controller_profile=IDEAL)[0], vf, x0)
    np.testing.assert_allclose(np.asarray(told.t_stop), t0, rtol=0, atol=1e-9)
    assert np.max(np.abs(np.asarray(blind.t_stop) - t0)) > 0.03
    with pytest.raises(InputError, match="controller_profile must be a RobotProfile"):
        _tuned_like(estimator_gain=1.0, controller_profile="burger")


@pytest.mark.parametrize(
    "late",
    [
        BURGER_INSTANT.replace(pose_latency=0.02),
        BURGER_INSTANT.replace(pose_latency=0.02, command_latency=0.01, pose_rate_hz=20.0),
    ],
    ids=["pose 20 ms", "pose 20 ms, command 10 ms, 20 Hz"],
)
def test_with_exact_prediction_pose_latency_costs_nothing(late):
    """A pose that measures the robot 20 ms back corrects the estimate of 20 ms back, which is
    then carried through the commands that have acted since: on a robot that is its model the law
    sees the robot as it is, and the controller stops at the update of the run without any latency
    (1e-9 s). A model without the pose latency corrects the present estimate with the old pose,
    and the run changes."""
    x0 = [[-0.5, -0.5, 0.0], [0.5, 0.0, math.pi / 2], [0.0, 0.6, math.pi]]
    fast, vf = _tuned_like(robot=BURGER_INSTANT)
    t0 = np.asarray(_run(fast, vf, x0).t_stop)
    told = _run(_tuned_like(robot=late, estimator_gain=1.0, controller_profile=late)[0], vf, x0)
    blind_model = late.replace(pose_latency=0.0)
    blind = _run(_tuned_like(robot=late, estimator_gain=1.0, controller_profile=blind_model)[0], vf, x0)
    assert np.all(np.isfinite(t0))
    np.testing.assert_allclose(np.asarray(told.t_stop), t0, rtol=0, atol=1e-9)
    assert np.max(np.abs(np.asarray(blind.t_stop) - t0)) > 0.01

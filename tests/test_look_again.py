"""The stop rule's look again at rest (docs/math.md section 2, "Stopping", the settle time S):
S s after the braking ramp ends, the mean of the fresh poses of the next S s decides whether the
law drives again (outside the tolerance) or the controller stays stopped for good."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from controllers.controller import init, update
from controllers.evaluation import evaluate_file, plant_profile
from controllers.spec import ControllerSpec, file_spec
from controllers.starts import ring32
from lyapopt import vfile
from lyapopt.errors import InputError
from lyapopt.stoprule import StopRule, check_stop_rule, stop_rule_from_json, stop_rule_json

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = vfile.load(str(ROOT / "examples" / "tuned.json"))
SETTLE = 0.5


def _controller(settle: float, profile=None):
    """The shipped file's controller, its estimator off (the law sees the pose given), with the
    settle time ``settle`` (and the profile ``profile``, else the file's)."""
    section = file_spec(SHIPPED).to_json()
    section = {k: v for k, v in section.items() if k != "estimator_gain"} | {"stop": {**section["stop"], "settle": settle}}
    if profile is not None:
        section["robot"] = profile.to_json()
    spec = ControllerSpec.from_json(section)
    params = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64)[None], spec.law_params(SHIPPED.params))
    return spec.controller(SHIPPED.family.V), params  # a batch of one, as the node has it


def _rest_then(poses_after: list[tuple[float, np.ndarray]], settle: float = SETTLE):
    """The controller stopped at t = 0 at the goal, still (it stops and its ramp ends at once),
    then fed ``(t, pose)`` fresh poses: the states after each."""
    ctrl, params = _controller(settle)
    state = init(ctrl, jnp.zeros((3, 1)))
    state, out = update(ctrl, params, state, jnp.zeros((3, 1)), 0.0, jnp.asarray(True))
    assert bool(out.stopped[0]) and np.all(np.asarray(out.u) == 0), "stopped at the goal, at rest"
    states = []
    for t, pose in poses_after:
        state, out = update(ctrl, params, state, jnp.asarray(pose, jnp.float64)[:, None], t, jnp.asarray(True))
        states.append((state, out))
    return states


def _heading(h: float) -> np.ndarray:
    return np.array([0.0, 0.0, h])


def test_a_mean_heading_outside_the_tolerance_drives_again_at_the_first_pose_2s_after_rest():
    """Poses at 20 Hz with heading 0.06 rad (tol 0.05): collected from S s after the ramp's end,
    the decision at the first fresh pose at 2 S s: the law drives again there (a non-zero command,
    done cleared), not before."""
    times = np.arange(1, 21) * 0.05  # 0.05 .. 1.0 s
    states = _rest_then([(t, _heading(0.06)) for t in times])
    for t, (state, out) in zip(times, states):
        if t < 2 * SETTLE - 1e-9:
            assert bool(state.done[0]) and not bool(state.final[0]), t
            assert np.all(np.asarray(out.u) == 0), t
        else:
            assert not bool(state.done[0]) and not bool(state.final[0]), t
            assert np.any(np.asarray(out.u) != 0), "the law's command again"
            assert not bool(out.stopped[0]), "no stop at the update that drives again"
            break


@pytest.mark.parametrize("inside, outside, drives", [(0.045, 0.055, False), (0.046, 0.056, True)])
def test_the_mean_not_one_pose_decides(inside, outside, drives):
    """Poses alternating between two headings across the tolerance: the mean of those from S to
    2 S s decides (0.050 in, 0.051 out), whatever the last pose is; poses before S s do not count
    (they are 0.3 rad off)."""
    times = np.arange(1, 21) * 0.05
    poses = [(t, _heading(0.3 if t < SETTLE - 1e-9 else (inside if k % 2 else outside))) for k, t in enumerate(times)]
    state, _ = _rest_then(poses)[-1]
    taken = [p[2] for t, p in poses if SETTLE - 1e-9 <= t <= 2 * SETTLE + 1e-9]
    assert (np.mean(taken) > 0.05) == drives
    assert bool(state.done[0]) == (not drives)
    assert bool(state.final[0]) == (not drives)


def test_stopped_for_good_stays_stopped_whatever_the_poses_after():
    """Once the mean was inside, the controller holds zero for good: poses 0.3 rad and 4 cm off
    later change nothing."""
    times = np.arange(1, 41) * 0.05
    poses = [(t, _heading(0.01) if t <= 2 * SETTLE + 1e-9 else np.array([0.04, 0.0, 0.3])) for t in times]
    for state, out in _rest_then(poses)[20:]:
        assert bool(state.done[0]) and bool(state.final[0])
        assert np.all(np.asarray(out.u) == 0)


def test_without_a_settle_time_the_stop_is_for_good_at_once():
    state, _ = _rest_then([(2.0, _heading(0.3))], settle=0.0)[-1]
    assert bool(state.done[0]) and bool(state.final[0])


def test_the_settle_time_is_checked_and_round_trips():
    assert stop_rule_json(stop_rule_from_json({"settle": 0.5}, 0.005, 0.05, "stop")) == StopRule(settle=0.5)._asdict()
    with pytest.raises(InputError, match=r"stop\.settle must be a number in \[0, 5\] s, got -0\.1"):
        check_stop_rule(StopRule(settle=-0.1), 0.005, 0.05)
    with pytest.raises(InputError, match="settle must be 0"):
        check_stop_rule(StopRule(None, 0.0, 0.0, 0.0, 0.0, 0.5), 0.005, 0.05)


def test_an_untold_wheel_lag_rests_outside_without_the_look_again_and_inside_with_it():
    """The shipped file (settle 0.5 s) in the field under a 0.1 s first-order wheel lag it is not
    told of, from the first 8 ring32 starts (seed 0): with settle 0 four rest outside the heading
    tolerance; with the look again all 8 converge, and the four that rested inside before are
    unchanged to the bit (benchmarks/records/lag_stop.json holds the 128 runs of ring32 x 4 seeds)."""
    starts = ring32()[:8]
    t_conv, heading = {}, {}
    for settle in (0.0, SETTLE):
        c = SHIPPED.raw["controller"]
        vf = vfile.parse(dict(SHIPPED.raw, controller=dict(c, stop={**c["stop"], "settle": settle})))
        robot = plant_profile(vf, field=True).replace(wheel_time_constant=0.1)
        run = evaluate_file(vf, starts, (0,), robot=robot).runs[0]
        t_conv[settle], heading[settle] = run.metrics["t_conv"], np.abs(run.metrics["final_heading"])
    out = ~np.isfinite(t_conv[0.0])
    assert out.sum() == 4 and np.all(heading[0.0][out] > 0.05)
    assert np.all(np.isfinite(t_conv[SETTLE])) and np.all(heading[SETTLE] <= 0.05)
    assert np.array_equal(t_conv[SETTLE][~out], t_conv[0.0][~out])


def test_the_node_law_looks_again_as_the_controller_does():
    """The node's compiled update (lyapopt_tb3.law) of the shipped file: stopped at the goal, then
    at rest 0.06 rad off, it reports done until 2 S s and drives again there; at rest 0.01 rad off
    it reports stopped for good."""
    pytest.importorskip("lyapopt_tb3")
    from lyapopt_tb3.law import LawState, make_update
    from lyapopt_tb3.params import resolve

    config = resolve({"spec": str(ROOT / "examples" / "tuned.json"), "estimator_gain": 0.0}, environ={})
    for heading, again in ((0.06, True), (0.01, False)):
        step = make_update(config.law)
        state, up = step(LawState(), (0.0, 0.0, 0.0), 0.0)
        assert up.reached and state.done and not state.final
        for t in np.arange(1, 21) * 0.05:
            state, up = step(state, (0.0, 0.0, heading), float(t))
            if t < 2 * SETTLE - 1e-9:
                assert state.done and not state.final and up.u == (0.0, 0.0)
        assert state.done != again and state.final != again
        assert (up.u != (0.0, 0.0)) == again


def test_the_lag_record_holds_every_start_for_the_shipped_rule():
    """benchmarks/records/lag_stop.json (docs/robot-profile.md, "Heading at rest under a lag"):
    the shipped file's rule, settle 0.5 s, converges 128 of 128 at every lag, and at no lag its
    runs are those without the look (median and worst equal)."""
    import json

    record = json.loads((ROOT / "benchmarks" / "records" / "lag_stop.json").read_text())
    rows = {(r["rule"], r["lag"]): r for r in record["rows"]}
    assert rows[("file's rule", 0.0)]["stop"] == stop_rule_json(file_spec(SHIPPED).stop)
    for lag in (0.0, 0.05, 0.1):
        assert rows[("file's rule", lag)]["converged"] == rows[("file's rule", lag)]["runs"] == 128
    for key in ("median_t_conv", "worst_t_conv"):
        assert rows[("file's rule", 0.0)][key] == rows[("no look again (settle 0)", 0.0)][key]
    assert rows[("no look again (settle 0)", 0.1)]["converged"] == 71


def test_a_trials_t_stop_is_its_latest_stop_as_the_simulators():
    """The node's trial metrics (controllers.field.trial): a run that stops, drives again and
    stops again has t_stop at the second stop, as the simulator's t_stop is the latest."""
    from controllers.field import trial

    acc = trial.Accumulator()
    for t, status in ((0.0, "run"), (1.0, "reached"), (2.0, "reached"), (3.0, "run"), (4.0, "stale"), (5.0, "reached"), (6.0, "reached")):
        acc = trial.accumulate(acc, t, (0.0, 0.0), (0.0, 0.0), status)
    assert acc.t_stop == 5.0
    first = trial.accumulate(trial.accumulate(trial.Accumulator(), 0.0, (0.1, 0.0), (0.1, 0.0), "run"), 1.0, (0.0, 0.0), (0.0, 0.0), "reached")
    assert first.t_stop == 1.0


def test_with_a_wheel_lag_the_rest_begins_when_the_command_is_zero():
    """A controller told its wheels lag (the profile's wheel_time_constant, as identify fits it)
    believes speeds that only decay toward zero: its rest begins once the braking ramp's command
    is zero, so the look again happens there too."""
    lagging = file_spec(SHIPPED).profile.replace(name="burger+lag", wheel_time_constant=0.1)
    ctrl, params = _controller(SETTLE, lagging)
    state = init(ctrl, jnp.zeros((3, 1)))._replace(done=jnp.array([True]), wheels=jnp.full((2, 1), 1e-9))
    state, out = update(ctrl, params, state, jnp.zeros((3, 1)), 1.0, jnp.asarray(True))
    assert np.all(np.asarray(out.u) == 0) and np.all(np.asarray(state.wheels) != 0)
    assert float(state.rest_t[0]) == 1.0

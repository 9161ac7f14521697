"""Where ``lyapopt compare`` starts re-simulating a recording: the node's first command, or a whole
number of oscillation periods later where the recorded poses begin late (docs/deploy.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.field.comparison import trial_start
from lyapopt.errors import InputError


def _config(**controller):
    """A trial's parameters (controllers.field.comparison.trial_spec reads them) at 100 Hz: P1's
    controller, eps = 1 s, with ``controller``'s fields over it."""
    from controllers.presets import get_preset

    section = get_preset("P1").spec(0.01).to_json()
    return {"controller": {**section, "omega": 2 * math.pi, **controller}, "rate_hz": 100.0}


SAMPLING = _config()
MS = 1_000_000


def _commands(seconds=5.0, jitter_ms=0.0, leading_zeros=3, seed=0):
    """Command stamps (ns) every 10 ms from 2 s on, a few zero commands first (the node idles)."""
    n = int(seconds * 100)
    t = 2_000 * MS + np.arange(n) * 10 * MS
    t = t + np.round(np.random.default_rng(seed).uniform(-jitter_ms, jitter_ms, n) * MS).astype(np.int64)
    u = np.ones((n, 2))
    u[:leading_zeros] = 0.0
    return t.astype(np.int64), u


def test_a_recording_with_poses_from_the_start_starts_at_the_first_non_zero_command():
    t, u = _commands()
    assert trial_start(t, u, 1_000 * MS, SAMPLING, "bag") == t[3]


@pytest.mark.parametrize("late_ms, periods", [(1, 1), (350, 1), (1_030, 2), (2_030, 3)])
def test_poses_that_begin_late_move_the_start_by_whole_periods(late_ms, periods):
    t, u = _commands(jitter_ms=2.0)
    first = t[3]
    start = trial_start(t, u, int(first + late_ms * MS), SAMPLING, "bag")
    assert start == t[3 + 100 * periods]  # 100 updates of 10 ms to a period of 1 s
    assert start >= first + late_ms * MS


def test_under_time_scaling_late_poses_are_refused_by_name():
    t, u = _commands()
    config = _config(mode="continuous", saturation="time_scale")
    assert trial_start(t, u, 0, config, "bag") == t[3]  # poses from the start: no phase to find
    with pytest.raises(InputError, match=r"bag: the poses begin 0\.500 s after the first command.*time scaling"):
        trial_start(t, u, int(t[3] + 500 * MS), config, "bag")


def test_poses_after_the_last_whole_period_and_no_commands_are_refused():
    t, u = _commands(seconds=1.5)
    with pytest.raises(InputError, match=r"no command a whole number of oscillation periods \(1 s\)"):
        trial_start(t, u, int(t[3] + 1_200 * MS), SAMPLING, "bag")
    with pytest.raises(InputError, match="no non-zero command"):
        trial_start(t, np.zeros_like(u), 0, SAMPLING, "bag")


@pytest.mark.parametrize("preset, spec", [("P1", ""), ("P3", ""), ("P2", "examples/tuned.json"), ("P1", "examples/tuned_quadratic.json")])
def test_a_recording_is_read_with_the_parameters_the_node_resolves(preset, spec):
    """compare reads a rosbag2 recording (which carries no parameters) with the controller a node
    given only the preset, the V file, the rate and the goal runs: every key compare reads equals
    the node's own resolution of them."""
    from pathlib import Path

    from lyapopt_tb3.params import resolve

    from controllers.field.comparison import recorded_config

    spec = str(Path(__file__).parents[1] / spec) if spec else ""
    ours = recorded_config(preset, spec, rate_hz=250.0, goal=(1.0, -0.5, 0.3), marker_offset=0.02)
    node = resolve(
        {"preset": preset, "spec": spec, "rate_hz": 250.0, "goal": [1.0, -0.5, 0.3], "marker_offset": 0.02}, environ={}
    ).to_json()
    assert set(ours) <= set(node)
    assert {k: node[k] for k in ours} == ours
    # without a rate: the V file's period, else the node's default
    assert recorded_config(preset, spec)["rate_hz"] == resolve({"preset": preset, "spec": spec}, environ={}).rate_hz


def test_bad_recording_parameters_are_refused_by_name():
    from controllers.field.comparison import recorded_config

    for kwargs, message in (
        ({"rate_hz": 0.0}, r"rate_hz must be in \[1, 10000\] Hz"),
        ({"goal": (0.0, math.nan, 0.0)}, "goal must be 3 finite numbers"),
        ({"marker_offset": 2.0}, r"marker_offset must be in \[-1, 1\] m"),
    ):
        with pytest.raises(InputError, match=message):
            recorded_config("P1", **kwargs)
    with pytest.raises(ValueError, match="P9"):
        recorded_config("P9")

"""Where ``lyapopt compare`` starts re-simulating a recording: the node's first command, or a whole
number of oscillation periods later where the recorded poses begin late (docs/deploy.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lyapopt.cli._common import CLIError
from lyapopt.cli._compare import trial_start

SAMPLING = {"mode": "sampling", "omega": 2 * math.pi, "rate_hz": 100.0}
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
    config = {**SAMPLING, "mode": "continuous", "saturation": "time_scale"}
    assert trial_start(t, u, 0, config, "bag") == t[3]  # poses from the start: no phase to find
    with pytest.raises(CLIError, match=r"bag: the poses begin 0\.500 s after the first command.*time scaling"):
        trial_start(t, u, int(t[3] + 500 * MS), config, "bag")


def test_poses_after_the_last_whole_period_and_no_commands_are_refused():
    t, u = _commands(seconds=1.5)
    with pytest.raises(CLIError, match=r"no command a whole number of oscillation periods \(1 s\)"):
        trial_start(t, u, int(t[3] + 1_200 * MS), SAMPLING, "bag")
    with pytest.raises(CLIError, match="no non-zero command"):
        trial_start(t, np.zeros_like(u), 0, SAMPLING, "bag")

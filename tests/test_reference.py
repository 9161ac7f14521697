"""controllers.reference: rotate-drive-rotate times, the lower bound and the ratio summary."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from controllers.profiles import BURGER, BURGER_INSTANT, BURGER_WHEEL_LIMIT, GAZEBO, IDEAL
from controllers.reference import (
    accelerations,
    lower_bound,
    nominal_limits,
    phase_time,
    ratio_summary,
    reference_times,
    rotate_drive_rotate,
)
from controllers.starts import ring32

W_BURGER = 2 * BURGER_WHEEL_LIMIT / 0.16  # 2.62 rad/s


def test_limits():
    v, w = nominal_limits(BURGER)
    assert v == pytest.approx(0.2097, abs=1e-4) and w == pytest.approx(2.62, abs=1e-2)
    assert nominal_limits(IDEAL) == (0.22, 2.84)
    v2, w2 = nominal_limits(IDEAL.replace(linear_scale=0.5, angular_scale=2.0))
    assert (v2, w2) == (0.11, 5.68)


@pytest.mark.parametrize("profile", [BURGER_INSTANT, IDEAL], ids=["burger-instant", "ideal"])
def test_pure_rotation(profile):
    _, w = nominal_limits(profile)
    r = reference_times(np.array([[0.0, 0.0, math.pi / 2]]), profile)
    assert r["rotate_drive_rotate"][0] == pytest.approx((math.pi / 2) / w, rel=1e-12)
    assert r["lower_bound"][0] == pytest.approx((math.pi / 2) / w, rel=1e-12)


def test_pure_translation_and_reverse():
    v, w = nominal_limits(IDEAL)
    # at (-0.5, 0) facing +x: the goal is straight ahead, heading already 0
    fwd = rotate_drive_rotate(np.array([[-0.5, 0.0, 0.0]]), v, w)
    assert fwd["time"][0] == pytest.approx(0.5 / v, rel=1e-12) and not fwd["reverse"][0]
    # at (+0.5, 0) facing +x: the goal is straight behind: reverse, no rotation
    rev = rotate_drive_rotate(np.array([[0.5, 0.0, 0.0]]), v, w)
    assert rev["time"][0] == pytest.approx(0.5 / v, rel=1e-12) and rev["reverse"][0]
    assert rev["rotation"][0] == pytest.approx(0.0, abs=1e-12)


def test_sideways_start_by_hand():
    # (0, 0.5, 0): the goal is at bearing -90 deg; forward: turn 90, drive, turn 90 back;
    # reverse: the same rotation the other way; either way pi / omega + 0.5 / v
    v, w = nominal_limits(BURGER)
    t = rotate_drive_rotate(np.array([[0.0, 0.5, 0.0]]), v, w)["time"][0]
    assert t == pytest.approx(math.pi / W_BURGER + 0.5 / v, rel=1e-9)
    # the bound knows only D and |theta| = 0: D / W
    assert lower_bound(np.array([[0.0, 0.5, 0.0]]), BURGER)[0] == pytest.approx(0.5 / BURGER_WHEEL_LIMIT)


@pytest.mark.parametrize(
    "profile, median, worst",
    [(BURGER, 4.60, 5.20), (BURGER_INSTANT, 3.97, 4.57), (IDEAL, 3.77, 4.32)],
    ids=["burger", "burger-instant", "ideal"],
)
def test_ring32_figures(profile, median, worst):
    t = reference_times(ring32(), profile)["rotate_drive_rotate"]
    assert np.median(t) == pytest.approx(median, abs=0.01)
    assert np.max(t) == pytest.approx(worst, abs=0.01)


def test_phase_time_is_the_trapezoid_or_the_triangle():
    # 1 m at 0.2 m/s, 1 m/s^2 both ways: 0.2 s up (0.02 m), 0.96 m at speed (4.8 s), 0.2 s down
    assert phase_time(1.0, 0.2, 1.0, 1.0) == pytest.approx(5.2, rel=1e-12)
    # 0.01 m is short of the top speed: a triangle, 2 sqrt(0.01 / 1)
    assert phase_time(0.01, 0.2, 1.0, 1.0) == pytest.approx(0.2, rel=1e-12)
    # braking at once (the Gazebo limiter): the speed-up alone, 0.2 / 2 s more than at once
    assert phase_time(1.0, 0.2, 1.0, math.inf) == pytest.approx(5.1, rel=1e-12)
    assert phase_time(1.0, 0.2) == 5.0 and phase_time(0.0, 0.2, 1.0, 1.0) == 0.0
    # continuous at the switch between the two
    edge = 0.2**2 / 1.0
    assert phase_time(edge * (1 - 1e-12), 0.2, 1.0, 1.0) == pytest.approx(phase_time(edge, 0.2, 1.0, 1.0), rel=1e-9)


def test_accelerations_of_the_profiles():
    assert accelerations(BURGER) == {"linear_up": 1.0, "linear_down": 1.0, "angular": 2.0 / 0.16}
    assert accelerations(GAZEBO) == {"linear_up": 1.0, "linear_down": math.inf, "angular": math.inf}
    assert set(accelerations(BURGER_INSTANT).values()) == {math.inf}
    # a turn in place of pi / 2 under burger: 2.62 rad/s reached in 0.21 s at 12.5 rad/s^2
    _, w = nominal_limits(BURGER)
    t = reference_times(np.array([[0.0, 0.0, math.pi / 2]]), BURGER)["rotate_drive_rotate"][0]
    assert t == pytest.approx((math.pi / 2) / w + w / 12.5, rel=1e-12)


def test_firmware_limits_slower_for_burger():
    r = reference_times(ring32(), BURGER, firmware=True)
    assert float(r["v_max"]) == pytest.approx(252 / 1263.632956882, rel=1e-9)  # 0.20 m/s cast to units
    assert np.all(r["rotate_drive_rotate"] > reference_times(ring32(), BURGER)["rotate_drive_rotate"])


def test_ratio_summary_inf_and_zero():
    ref = np.array([2.0, 4.0, 0.0, 1.0])
    s = ratio_summary(np.array([4.0, 4.0, 0.0, np.inf]), ref)
    np.testing.assert_array_equal(s["per_start"], [2.0, 1.0, 1.0, np.inf])
    assert s["worst_ratio"] == np.inf and s["median_ratio"] == 1.5
    d = ratio_summary(np.array([3.0]), {"rotate_drive_rotate": np.array([1.5])})
    assert d["median_ratio"] == 2.0


_coord = st.floats(-2.0, 2.0, allow_nan=False)
_heading = st.floats(-4 * math.pi, 4 * math.pi, allow_nan=False)
_profiles = st.sampled_from(
    [
        BURGER,
        IDEAL,
        BURGER.replace(wheel_limit=0.5),  # box inside the diamond
        IDEAL.replace(linear_scale=0.8, angular_scale=1.3, dead_zone=0.01, wheel_quantum=0.001),
    ]
)


@given(st.lists(st.tuples(_coord, _coord, _heading), min_size=1, max_size=8), _profiles, st.booleans())
def test_lower_bound_below_rotate_drive_rotate(rows, profile, firmware):
    starts = np.array(rows, dtype=float)
    r = reference_times(starts, profile, firmware=firmware)
    assert np.all(r["lower_bound"] <= r["rotate_drive_rotate"] * (1 + 1e-12) + 1e-15)
    assert np.all(r["lower_bound"] >= 0)

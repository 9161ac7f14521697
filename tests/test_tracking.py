"""studies/tracking.py: the tracking metrics of the J_X study against closed forms."""

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.stats import spearmanr

from studies import tracking


def quad_V(params, x):
    return x @ (params["P"] @ x)


P = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, -0.2], [0.0, -0.2, 0.5]])
X0 = np.array([[0.5, -0.4, 0.3], [-0.7, 0.1, -0.2]])
GAMMA = np.array([0.05, 0.2])
DT, K = 0.01, 400


@pytest.fixture(scope="module")
def flow():
    params = {"P": np.repeat(P[None], 2, axis=0)}
    return params, tracking.gradient_flow_path(quad_V, params, X0, GAMMA, DT, K)


def test_flow_of_a_quadratic_is_expm(flow):
    """x' = -gamma 2 P x: phi(t) = expm(-2 gamma P t) x0, to RK4's accuracy."""
    _, phi = flow
    assert phi.shape == (2, K, 3)
    for r in range(2):
        for k in (0, 1, 137, K - 1):
            exact = expm(-2 * GAMMA[r] * P * k * DT) @ X0[r]
            np.testing.assert_allclose(phi[r, k], exact, atol=1e-11)


def test_flow_tracks_itself(flow):
    """A path that is the flow has distance 0 in every metric, and excursion 0."""
    params, phi = flow
    v = tracking.values_along(quad_V, params, phi)
    v0 = v[:, 0]
    np.testing.assert_allclose(v0, [X0[r] @ P @ X0[r] for r in range(2)])
    assert np.all(np.diff(v, axis=1) < 0)  # V decreases along its flow
    np.testing.assert_array_equal(tracking.rms_distance(phi, phi), 0.0)
    for p in (0.5, 0.9):
        np.testing.assert_array_equal(tracking.progress_distance(phi, phi, v, v, v0, p), 0.0)
    np.testing.assert_array_equal(tracking.excursion(phi[:, :100], phi), 0.0)


def test_known_offset(flow):
    """A path shifted by a constant vector c: rms distance |c| at matched time; the excursion of a
    positional shift perpendicular to a straight flow is |c|."""
    _, phi = flow
    c = np.array([0.03, -0.04, 0.12])
    np.testing.assert_allclose(tracking.rms_distance(phi + c, phi), np.linalg.norm(c), rtol=1e-12)
    # a straight flow along x1, the closed loop 2 cm beside it
    line = np.zeros((1, 50, 3))
    line[0, :, 0] = np.linspace(1.0, 0.0, 50)
    beside = line + np.array([0.0, 0.02, 0.0])
    np.testing.assert_allclose(tracking.excursion(beside, line), 0.02, rtol=1e-12)


def test_progress_distance_matches_progress_not_time(flow):
    """The closed loop is the flow at half the speed: at matched time it lags, at matched progress
    it is on the flow (to the flow's sampling)."""
    params, phi = flow
    slow = np.repeat(phi[:, : K // 2], 2, axis=1)  # x(t_k) = phi(t_{k // 2}): half the speed
    v = tracking.values_along(quad_V, params, phi)
    vs = tracking.values_along(quad_V, params, slow)
    assert np.all(tracking.rms_distance(slow, phi) > 1e-3)
    p = 0.1
    assert np.all(vs.min(axis=1) < (1 - p) * v[:, 0])  # both reach the level
    d = tracking.progress_distance(slow, phi, vs, v, v[:, 0], p)
    np.testing.assert_array_equal(d, 0.0)
    # a level the closed loop never reaches: its sample of least V stands in
    d = tracking.progress_distance(slow, phi, vs, v, v[:, 0], 0.999)  # 99.9 % of V: beyond both
    r = np.arange(2)
    np.testing.assert_allclose(d, np.linalg.norm(slow[r, np.argmin(vs, axis=1)] - phi[:, -1], axis=-1))


def test_path_ratio():
    t = np.linspace(0, 1, 101)
    straight = np.stack([t, 2 * t, 0 * t], axis=-1)[None]
    np.testing.assert_allclose(tracking.path_ratio(straight), 1.0, rtol=1e-12)
    # half a circle of radius 1: length pi, chord 2
    a = np.linspace(0, np.pi, 20001)
    half = np.stack([np.cos(a), np.sin(a), 0 * a], axis=-1)[None]
    np.testing.assert_allclose(tracking.path_ratio(half), np.pi / 2, rtol=1e-8)
    # a closed loop back to the start: the chord floor keeps it finite
    assert np.isfinite(tracking.path_ratio(np.concatenate([half, half[:, ::-1]], axis=1)))[0]


def test_reversals():
    u = np.array([[0.1, 0.2, -0.1, -0.05, 0.0005, -0.2, 0.3], [0.1, 0.1, 0.0, 0.1, 0.0, 0.2, 0.1]])
    # row 0: + + - - (skip) - +: two sign changes; row 1: none (zeros skipped)
    np.testing.assert_array_equal(tracking.reversals(u), [2, 0])
    # a sampled cosine of 3 periods: 6 sign changes
    t = np.arange(0, 3, 0.01) + 0.005
    np.testing.assert_array_equal(tracking.reversals(np.cos(2 * np.pi * t)[None]), [6])


def test_censored_ranking():
    """Converged runs by t_conv, then non-converged by their distance at the horizon, not tied."""
    t = np.array([12.0, np.inf, 3.0, np.inf, 59.0])
    d = np.array([0.0, 0.3, 0.0, 0.01, 0.0])
    s = tracking.censored_score(t, d, 60.0)
    np.testing.assert_array_equal(np.argsort(s), [2, 0, 4, 3, 1])
    np.testing.assert_allclose(s, [12.0, 60.3, 3.0, 60.01, 59.0])
    with pytest.raises(ValueError):
        tracking.censored_score([61.0], [0.0], 60.0)


def test_lower_median():
    a = np.array([[4.0, 1.0, 3.0, 2.0], [5.0, 7.0, 6.0, 8.0]])
    np.testing.assert_array_equal(tracking.lower_median(a), [2.0, 6.0])
    np.testing.assert_array_equal(tracking.lower_median(np.array([3.0, 1.0, 2.0])), 2.0)


def test_spearman():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=30), rng.normal(size=30)
    b[:5] = b[0]  # ties
    assert tracking.spearman(a, b) == pytest.approx(spearmanr(a, b).statistic, abs=1e-12)
    assert tracking.spearman([1, 2, 3], [3, 2, 1]) == pytest.approx(-1.0)
    assert tracking.spearman([1, 2, 3], [5, 5, 5]) is None


def test_bootstrap_ci():
    """Seeded (same seed, same interval); it contains rho for noisy data and collapses to 1 for a
    monotone relation; its width shrinks with n."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=60)
    b = a + rng.normal(size=60)
    lo, hi = tracking.bootstrap_ci(a, b, resamples=1000, seed=1)
    assert (lo, hi) == tracking.bootstrap_ci(a, b, resamples=1000, seed=1)
    assert lo < tracking.spearman(a, b) < hi
    assert 0 < lo < hi < 1
    assert tracking.bootstrap_ci(a, np.exp(a), resamples=200) == pytest.approx((1.0, 1.0))
    big = rng.normal(size=600)
    lo2, hi2 = tracking.bootstrap_ci(big, big + rng.normal(size=600), resamples=1000)
    assert hi2 - lo2 < hi - lo
    assert tracking.bootstrap_ci([1.0, 1.0, 1.0], [1.0, 2.0, 3.0], resamples=50) is None

"""The gradient tuner's surrogate (controllers/tune/gradient.py, docs/tune.md): its gradient
through the JAX simulator against central finite differences, its decoding against the search
space's, and a few descent steps."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from controllers.profiles import BURGER
from controllers.tune import Objective, Space, field_robot
from controllers.tune.gradient import (
    GradientOptions,
    decode_jax,
    gradient_tune,
    smooth_profile,
    surrogate_fn,
    value_and_gradient,
)

# the first start on the x1 axis facing the goal: a_12 = 0 exactly there, where sqrt's slope is
# infinite, and the gradient must stay finite
STARTS = np.array([[0.5, 0.0, 0.0], [-0.4, 0.2, -2.0]])


def _objective(horizon=1.0):
    return Objective(
        starts=STARTS, horizon=horizon, robots=(BURGER, field_robot()), saturation="time_scale", heading_margin=0.5
    )


def test_the_smooth_profile_drops_only_the_piecewise_constant_parts():
    s = smooth_profile(BURGER)
    assert (s.truncate, s.wheel_quantum) == (0.0, 0.0)
    assert (s.wheel_limit, s.max_linear, s.max_angular, s.separation) == (
        BURGER.wheel_limit, BURGER.max_linear, BURGER.max_angular, BURGER.separation,
    )  # fmt: skip


def test_decode_jax_is_the_space_decode_before_eps_is_rounded():
    space = Space(dt_ctrl=0.002, block=5)
    z = space.encode(gamma=3.0, k1=0.7, eps=0.5, eigenvalues=(1.0, 0.5, 0.25), rotation=(0.3, -0.2, 0.1))
    v, g = decode_jax(space, jnp.asarray(z))
    ref = space.decode(z[None], "continuous")
    for k, a in ref.v_params.items():
        assert float(v[k]) == pytest.approx(float(a[0]), rel=1e-12), k
    assert (float(g.gamma), float(g.k1), float(g.k2)) == pytest.approx((3.0, 0.7, 4 / 0.7), rel=1e-12)
    assert float(g.omega) == pytest.approx(2 * math.pi / 0.5, rel=1e-12)  # 0.5 s is on the 2 ms grid


def test_the_surrogate_gradient_equals_central_finite_differences():
    """Burger made smooth, both robots of the default objective (the field one with its 10 ms
    latency, 20 Hz poses and fixed noise), time scaling, heading margin, one start on the goal
    axis: the unit-box gradient's derivative along three directions of random signs in every
    coordinate (an error in any one coordinate moves all three) to 1e-5 relative (central
    differences, step 1e-6); and at a second point the gradient is finite (no NaN from the start
    on the goal axis)."""
    space = Space(dt_ctrl=0.002, block=5)
    f = surrogate_fn(space, _objective())
    value_and_grad = jax.jit(value_and_gradient(f))  # the tuner's step
    z = space.encode(gamma=2.0, k1=0.6, eps=0.4, eigenvalues=(1.0, 0.6, 0.3), rotation=(0.2, 0.1, -0.3))
    u = jnp.asarray(space.to_unit(z))
    value, grad = value_and_grad(u)
    assert np.isfinite(float(value)) and 0.0 < float(value) < 1.0
    h = 1e-6
    directions = np.random.default_rng(0).choice([-1.0, 1.0], size=(3, space.dim))

    def fj(point):  # the surrogate's value, from the same program (no second compile)
        return value_and_grad(point)[0]

    fd = np.array([(fj(u + h * d) - fj(u - h * d)) / (2 * h) for d in directions])
    np.testing.assert_allclose(directions @ np.asarray(grad), fd, rtol=1e-5, atol=1e-9 * np.abs(fd).max())
    assert np.abs(fd).max() > 1e-3, "the surrogate must depend on the parameters"
    _, g = value_and_grad(jnp.asarray(space.to_unit(space.encode(gamma=1.0, k1=0.5, eps=1.0))))
    assert np.all(np.isfinite(np.asarray(g)))


def test_a_few_descent_steps_lower_the_surrogate_and_report_the_true_objective():
    space = Space(dt_ctrl=0.002, block=5)
    # the finite-difference test's objective: its value-and-gradient program, loaded from the suite's compile cache
    r = gradient_tune(space, _objective(), GradientOptions(budget_s=1e9, max_steps=6, check_every=3, learning_rate=0.05))
    s = [row["surrogate"] for row in r.history]
    assert r.steps == 6 and s[-1] < s[0]
    checked = [row["objective"] for row in r.history if not math.isnan(row["objective"])]
    assert len(checked) == 2 and r.value <= min(checked) and np.isfinite(r.value)
    assert r.configs.gamma.shape == (1,) and r.z.shape == (space.dim,)

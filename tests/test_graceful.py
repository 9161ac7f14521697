"""The graceful law (docs/math.md section 6) against a line-by-line NumPy transcription of
nav2_graceful_controller (smooth_control_law.cpp, ego_polar_coords.hpp, rotateToTarget of
graceful_controller.cpp), which works in the robot's own frame: the goal is carried into it,
the robot sits at the origin."""

import math

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.laws import LAWS, NAV2_GRACEFUL_DEFAULTS, GracefulGains, graceful_control

jax.config.update("jax_enable_x64", True)


def normalize_angle(a):
    return math.atan2(math.sin(a), math.cos(a))


def nav2_twist(x, g):
    """(v, w) of nav2 toward the goal pose (0, 0, 0) from the robot's pose x, in its frame (None
    where an angle sits on its cut at +-pi)."""
    x1, x2, x3 = x
    # the goal in the robot's frame
    dx, dy = -x1, -x2
    tx = math.cos(x3) * dx + math.sin(x3) * dy
    ty = -math.sin(x3) * dx + math.cos(x3) * dy
    t_yaw = -x3
    r = math.hypot(tx, ty)
    if r < g["rotate_radius"]:  # should_rotate_to_goal: rotateToTarget(angle_to_goal)
        w = g["rotate_gain"] * normalize_angle(t_yaw) * g["w_max"]
        return 0.0, math.copysign(1.0, w) * max(abs(w), g["w_min_rotate"])
    line_of_sight = math.atan2(-ty, tx)
    phi = normalize_angle(t_yaw + line_of_sight)
    delta = normalize_angle(0.0 + line_of_sight)
    if math.pi - max(abs(phi), abs(delta)) < 1e-9:
        return None  # on the cut of an angle (the goal right behind): either branch is right
    prop = g["k_delta"] * (delta - math.atan(-g["k_phi"] * phi))
    feedback = (1.0 + g["k_phi"] / (1.0 + (g["k_phi"] * phi) ** 2)) * math.sin(delta)
    curvature = -1.0 / r * (prop + feedback)
    v = g["v_max"] / (1.0 + g["beta"] * abs(curvature) ** g["lam"])
    v = min(g["v_max"] * (r / g["slowdown_radius"]), v)
    v = min(max(v, g["v_min"]), g["v_max"])
    w = curvature * v
    w_bound = min(max(w, -g["w_max"]), g["w_max"])
    v = w_bound / curvature if curvature != 0.0 else v
    return v, w_bound


_law = jax.jit(graceful_control)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-2.0, 2.0),
    st.floats(-2.0, 2.0),
    st.floats(-math.pi, math.pi),
    st.sampled_from([NAV2_GRACEFUL_DEFAULTS, {**NAV2_GRACEFUL_DEFAULTS, "rotate_radius": 0.3, "k_phi": 0.7, "lam": 1.3}]),
)
def test_the_graceful_law_is_nav2s_in_the_goal_frame(x1, x2, x3, gains):
    x = (x1, x2, x3)
    if abs(math.hypot(x1, x2) - gains["rotate_radius"]) < 1e-9:
        return  # on the boundary of the final rotation, either side is right
    expected = nav2_twist(x, gains)
    if expected is None:
        return
    got = np.asarray(_law(jnp.array(x), GracefulGains(**gains)))
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)


def test_the_graceful_law_turns_toward_the_goal_and_rotates_in_place_near_it():
    g = GracefulGains(**NAV2_GRACEFUL_DEFAULTS)
    v, w = np.asarray(_law(jnp.array([-1.0, 0.0, 0.0]), g))
    assert (v, w) == (0.5 / 1.5, 0.0)  # straight at the goal: slowed by r / slowdown_radius
    v, w = np.asarray(_law(jnp.array([0.0, -1.0, 0.0]), g))
    assert v > 0 and w > 0  # the goal on its left
    v, w = np.asarray(_law(jnp.array([0.001, 0.0, 0.5]), g))
    assert v == 0.0 and w == -0.25  # inside rotate_radius: 0.5 x (-0.5 rad) x 1 rad/s
    assert LAWS["graceful"].default_gains == g

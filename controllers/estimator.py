"""The controller's pose estimate (docs/math.md section 2, "The pose estimate"): what the law sees
when the pose arrives late, seldom or noisy. The simulator and the robot node both call these.

At every controller update k (period h) with estimator gain g in (0, 1]:

    x_now   = z                                  at the first update
            = x_est + g (z - x_est)              when a fresh pose z arrived (heading difference
                                                 taken modulo whole turns)
            = x_est                              otherwise
    x_law   = x_now carried ahead through the n commands still on their way to the robot
              (n = round(command_latency / h)), oldest first: the pose when the new command arrives
    x_est'  = x_now moved by the command that acts on the robot during this update

With a pose latency of m = round(pose.latency / h) updates, a fresh pose z measures the robot at
update k - m: x_now = x_then + g (z - x_then), x_then the x_now of update k - m, carried through the
commands that acted at updates k - m, ..., k - 1 (the simulator and the node each keep that past).

Each move is the exact unicycle step of the motion the controller's profile gives a published
command (:func:`controllers.robot.applied`: truncation, wheel clamp and quantum, dead zone,
scales), so a robot that behaves as its profile says is tracked exactly between poses; the wheels'
acceleration limit is not predicted, and the latency is the profile's, not the robot's. g = 1
trusts every pose; g < 1 averages pose noise over about (2 - g) / g poses.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import jax

from lyapopt.oscillation import check_estimator_gain

from .laws import nearest_turn
from .profiles import RobotProfile
from .robot import applied, unicycle_step


def check_gain(gain: float | None, name: str = "estimator_gain") -> float | None:
    """None (no estimator) or a number in (0, 1] (:func:`lyapopt.oscillation.check_estimator_gain`)."""
    return None if gain is None else check_estimator_gain(gain, name, off="; None: no estimator")


def latency_updates(seconds: float, period: float) -> int:
    """A latency in whole controller periods, rounded half up (the simulator's delay line and the
    estimator count the same)."""
    return int(math.floor(seconds / period + 0.5 + 1e-9))


def predicted_pose(x: jax.Array, u_published: jax.Array, profile: RobotProfile, h: float) -> jax.Array:
    """The pose after time h under a published command as the profile's steady motion gives it;
    x (3,) or (3, B), u (2,) or (2, B)."""
    return unicycle_step(x, applied(u_published, profile), h)


def corrected(estimate: jax.Array, measured: jax.Array, gain: float) -> jax.Array:
    """estimate + gain (measured - estimate), the heading difference modulo whole turns, so that
    the estimate's heading runs on continuously whatever branch the pose's heading is on."""
    innovation = measured - estimate
    innovation = innovation.at[2].set(nearest_turn(innovation[2]))
    return estimate + gain * innovation


def ahead(x: jax.Array, in_flight: Sequence[jax.Array], profile: RobotProfile, h: float) -> jax.Array:
    """x moved by each command still on its way to the robot (oldest first), one period each."""
    for u in in_flight:
        x = predicted_pose(x, u, profile, h)
    return x

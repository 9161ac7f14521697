"""The robot model: exact unicycle integration under zero-order hold (docs/math.md section 2) and
the path from the published command to the wheels' motion that a robot profile describes
(:mod:`controllers.profiles`, docs/robot-profile.md). The simulator, ``identify``, ``compare``
and the robot node all apply a profile with these functions."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from lyapopt.oscillation import limit_excess
from lyapopt.oscillation import wheel_speed as wheel_speed

from .profiles import RobotProfile


def _trunc(x: jax.Array) -> jax.Array:
    """jnp.trunc with the gradient of the identity (straight through): the same values (trunc(x) - x
    is exact in float64 for |x| < 2**52), so that ``identify`` can differentiate a replay through
    the driver's truncation and the wheel quantum; nothing else differentiates through the robot."""
    return x + jax.lax.stop_gradient(jnp.trunc(x) - x)


def unicycle_step(x: jax.Array, u: jax.Array, h: jax.Array) -> jax.Array:
    """Exact solution after time h with u constant (docs/math.md section 2); straight line as u_2 -> 0.

    Uses sin(x3 + w h) - sin x3 = 2 cos(x3 + w h / 2) sin(w h / 2), so that u_2 = 0 needs no
    special case: u_1 h sinc(w h / 2) is the chord length.
    """
    half = 0.5 * u[1] * h
    chord = u[0] * h * jnp.sinc(half / jnp.pi)
    mid = x[2] + half
    return jnp.stack([x[0] + chord * jnp.cos(mid), x[1] + chord * jnp.sin(mid), x[2] + 2.0 * half])


def small_angle_cos_sin(phi: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(cos phi, sin phi / phi) by their Taylor series through phi^6; for |phi| <= 0.01 the
    truncation error is below phi^8 / 8! < 3e-21, under float64 rounding."""
    p2 = phi * phi
    cos = 1.0 - p2 * (0.5 - p2 * (1.0 / 24 - p2 / 720))
    sinc = 1.0 - p2 * (1.0 / 6 - p2 * (1.0 / 120 - p2 / 5040))
    return cos, sinc


def unicycle_step_carried(
    x: jax.Array, cs: jax.Array, u: jax.Array, h: float, series: bool = True
) -> tuple[jax.Array, jax.Array]:
    """:func:`unicycle_step` with (cos x3, sin x3) carried as state and rotated by the step angle,
    so that no trigonometric function is evaluated (``series``: |u_2| h / 2 <= 0.01 guaranteed by
    the caller). x, cs and u may carry a trailing batch axis. Returns (x, cs) after time h."""
    half = 0.5 * u[1] * h
    if series:
        c_half, sinc_half = small_angle_cos_sin(half)
    else:
        c_half, sinc_half = jnp.cos(half), jnp.sinc(half / jnp.pi)
    s_half = half * sinc_half
    chord = u[0] * h * sinc_half
    c_mid = cs[0] * c_half - cs[1] * s_half  # cos(x3 + half)
    s_mid = cs[1] * c_half + cs[0] * s_half
    x_new = jnp.stack([x[0] + chord * c_mid, x[1] + chord * s_mid, x[2] + 2.0 * half])
    cs_new = jnp.stack([c_mid * c_half - s_mid * s_half, s_mid * c_half + c_mid * s_half])
    return x_new, cs_new


def max_turn_rate(profile: RobotProfile) -> float:
    """A bound on the true |u_2| after the whole profile (a dead zone may stop one wheel, which
    lets the other turn the robot at up to wheel speed / (d/2))."""
    wheel = profile.max_linear + 0.5 * profile.separation * profile.max_angular
    if profile.wheel_speed_limit is not None:
        wheel = min(wheel, profile.wheel_speed_limit)
    return profile.angular_scale * max(profile.max_angular, 2.0 * wheel / profile.separation)


def to_wheels(u: jax.Array, separation: float) -> tuple[jax.Array, jax.Array]:
    """(right, left) wheel speeds v + omega d / 2, v - omega d / 2 of u = (v, omega) (m/s)."""
    half = 0.5 * separation
    return u[0] + half * u[1], u[0] - half * u[1]


def from_wheels(right: jax.Array, left: jax.Array, separation: float) -> jax.Array:
    """u = ((right + left) / 2, (right - left) / d)."""
    return jnp.stack([0.5 * (right + left), (right - left) / separation])


def command_box(profile: RobotProfile) -> tuple:
    """(max |u_1|, max |u_2|) the controller publishes within: the profile's box, tightened by the
    board's body constraint where it has one."""
    box_v, box_w = profile.max_linear, profile.max_angular
    if profile.body_max_linear is not None:
        box_v = min(box_v, profile.body_max_linear)
    if profile.body_max_angular is not None:
        box_w = min(box_w, profile.body_max_angular)
    return box_v, box_w


def published(u: jax.Array, profile: RobotProfile) -> jax.Array:
    """The command the controller publishes: u clipped to the box |u_1| <= max_linear,
    |u_2| <= max_angular (and the board's body constraint), then each wheel clipped to the
    profile's wheel speed limit (the tighter of the board's clamp and the servo's limit) as the
    firmware would clip it (docs/robot.md, "The firmware path"), so that the robot never clips or
    refuses a command the controller did not expect; where the servo refuses and the driver
    truncates, the command is the driver's lattice point whose goals the servo accepts
    (:func:`accepted_command`). A command outside the wheel diamond changes direction as well as
    size. u has shape (2,) or (2, B)."""
    box_v, box_w = command_box(profile)
    u = jnp.stack([jnp.clip(u[0], -box_v, box_v), jnp.clip(u[1], -box_w, box_w)])
    lim = profile.wheel_speed_limit
    if lim is None:
        return u
    right, left = to_wheels(u, profile.separation)
    clipped = from_wheels(jnp.clip(right, -lim, lim), jnp.clip(left, -lim, lim), profile.separation)
    # a command inside the diamond is published as it is, not through a rounding round trip
    u = jnp.where((jnp.abs(right) > lim) | (jnp.abs(left) > lim), clipped, u)
    if profile.servo_limit is not None and _present(profile.truncate):
        u = accepted_command(u, profile)
    return u


def refuses(u: jax.Array, profile: RobotProfile) -> jax.Array:
    """Whether the servo refuses a wheel goal of the published command u (2,) + batch: (right,
    left) booleans (all False without a servo limit)."""
    goals = wheel_commands(u, profile)
    if profile.servo_limit is None:
        return jnp.zeros_like(goals, dtype=bool)
    return beyond_servo_limit(goals, profile)


def beyond_servo_limit(goals: jax.Array, profile: RobotProfile) -> jax.Array:
    """Whether each wheel goal (m/s) is beyond the servo's Velocity Limit, which it refuses (a goal
    of whole units at the limit itself, rounded in m/s, is not)."""
    return jnp.abs(goals) > profile.servo_limit * (1.0 + 1e-9)


def accepted_command(u: jax.Array, profile: RobotProfile) -> jax.Array:
    """The published command for u (inside the wheel diamond of the servo's limit) whose goals the
    servo accepts after the driver's truncation: the driver's lattice point trunc(u / step), where
    truncating the smaller of v and omega d / 2 would push a wheel past the limit with the larger
    one's magnitude reduced by the whole steps that bring it back (at most one wheel can be over:
    truncation only shrinks a wheel whose two terms share its sign), published a millionth of a
    step beyond the lattice point so that the driver's int32(u / step) gives that point exactly.
    Tested exhaustively over the driver's lattice (tests/test_firmware.py)."""
    step, half, lim = profile.truncate, 0.5 * profile.separation, profile.servo_limit
    n = jnp.trunc(u * (1.0 / step))
    v, w = n[0] * step, n[1] * step
    for side in (1.0, -1.0):  # the right wheel, then the left
        wheel = v + side * half * w
        excess = jnp.abs(wheel) - lim
        sign = jnp.sign(wheel)
        by_v = jnp.sign(v) == sign  # the wheel's larger term, which shares its sign
        k_v = jnp.ceil(excess / step - 1e-9)
        k_w = jnp.ceil(excess / (half * step) - 1e-9)
        over = excess > 0
        n = jnp.stack(
            [
                jnp.where(over & by_v, n[0] - sign * k_v, n[0]),
                jnp.where(over & ~by_v, n[1] - side * sign * k_w, n[1]),
            ]
        )
        v, w = n[0] * step, n[1] * step
    return (n + 1e-6 * jnp.sign(n)) * step


def time_scale(u: jax.Array, profile: RobotProfile) -> jax.Array:
    """s >= 1, the factor by which u exceeds the profile's limits (:func:`lyapopt.oscillation.limit_excess`
    with the profile's box, wheel limit and separation; docs/math.md section 2, "Saturation")."""
    return limit_excess(u, profile.max_linear, profile.max_angular, profile.wheel_speed_limit, profile.separation)


def truncate_command(u: jax.Array, step: float = 0.01) -> jax.Array:
    """int32(u / step) * step: the TurtleBot3 driver's truncation toward zero (docs/robot.md);
    multiplied by 1 / step as the driver does (int32(v * 100) for step 0.01)."""
    return _trunc(u * (1.0 / step)) * step


def wheel_commands(u: jax.Array, profile: RobotProfile) -> jax.Array:
    """The wheel goals (right, left) the board sends for a published command u (m/s), shape
    (2,) + batch: the driver's truncation, the board's body constraint of v and omega, the
    per-wheel clamp to wheel_limit, the cast to whole wheel_quantum units (toward zero), and the
    dead zone (docs/robot.md, "The firmware path"). The servo's refusal is :func:`servo_goals`."""
    if _present(profile.truncate):
        u = truncate_command(u, profile.truncate)
    if profile.body_max_linear is not None or profile.body_max_angular is not None:
        bv = jnp.inf if profile.body_max_linear is None else profile.body_max_linear
        bw = jnp.inf if profile.body_max_angular is None else profile.body_max_angular
        u = jnp.stack([jnp.clip(u[0], -bv, bv), jnp.clip(u[1], -bw, bw)])
    right, left = to_wheels(u, profile.separation)
    wheels = jnp.stack([right, left])
    lim, q = profile.wheel_limit, profile.wheel_quantum
    if _present(q):
        units = wheels * (1.0 / q)
        if lim is not None:
            units = jnp.clip(units, -lim / q, lim / q)
        wheels = _trunc(units) * q
    elif lim is not None:
        wheels = jnp.clip(wheels, -lim, lim)
    if _present(profile.dead_zone):
        wheels = jnp.where(jnp.abs(wheels) < profile.dead_zone, 0.0, wheels)
    return wheels


def servo_goals(target: jax.Array, goals: jax.Array, profile: RobotProfile) -> jax.Array:
    """The goals (right, left) each servo holds after the board sends ``target``: a goal beyond the
    servo's Velocity Limit is not applied (the Data Limit Error) and that wheel keeps ``goals``,
    its previous one (docs/robot.md, "The firmware path"); each wheel on its own."""
    if profile.servo_limit is None:
        return target
    return jnp.where(beyond_servo_limit(target, profile), goals, target)


def motor_tick(t, h, phase, profile: RobotProfile, xp=jnp):
    """Whether the board's motor loop sends new goals during the update [t, t + h): its ticks fall
    at j motor_period - phase (phase in [0, motor_period), the loop's offset from the controller's
    clock, which the controller does not know), and a tick takes the command acting then; True at
    every update without a motor loop. ``xp``: the array module (NumPy for the MuJoCo plant's
    physics steps, which take no JAX dispatch)."""
    period = profile.motor_period
    if is_zero(period):
        return True
    guard = 1e-9  # a tick at t exactly belongs to this update, not the last
    return xp.ceil((t + h + phase) / period - guard) > xp.ceil((t + phase) / period - guard)


def rest_wheels(batch: tuple[int, ...] = (), dtype=jnp.float64) -> jax.Array:
    """The wheel state of a robot at rest: speeds (right, left) and the servos' goals, (4,) + batch."""
    return jnp.zeros((4,) + batch, dtype)


def is_zero(value) -> bool:
    """value == 0 for a Python number; False for a traced value (``identify`` fits it, and the
    simulator traces a plant's numbers: a field at 0 stays a Python number, ``controllers.plant``)."""
    return isinstance(value, (int, float)) and value == 0.0


def _present(value) -> bool:
    """Whether a field that means "none" at 0 (truncation, motor loop, quantum, dead zone; never
    negative) is there: a traced value always is."""
    return not is_zero(value)


def holds_goals(profile: RobotProfile) -> bool:
    """Whether the robot's wheel goals depend on earlier commands (a motor loop or a servo that
    refuses), so that a simulation must carry them."""
    return _present(profile.motor_period) or profile.servo_limit is not None


def has_dynamics(profile: RobotProfile) -> bool:
    """Whether the wheels take time to reach their commands (any field of :func:`follow`)."""
    limits = (
        profile.wheel_acceleration, profile.linear_acceleration, profile.linear_deceleration, profile.angular_acceleration
    )  # fmt: skip
    return any(a is not None for a in limits) or not is_zero(profile.wheel_time_constant)


def rate_limited(now: jax.Array, target: jax.Array, fall, rise, h: float) -> jax.Array:
    """now moved toward target by at most rise * h up and fall * h down (None: unlimited): every
    acceleration limit of the model (the wheels' dynamics, the stop rule's believed wheels)."""
    lo = -jnp.inf if fall is None else -fall * h
    hi = jnp.inf if rise is None else rise * h
    return now + jnp.clip(target - now, lo, hi)


def follow(wheels: jax.Array, target: jax.Array, profile: RobotProfile, h: float) -> jax.Array:
    """The wheel speeds (right, left) one period h after ``wheels``, following their targets
    through the profile's dynamics (docs/robot-profile.md, "Wheel dynamics"):

    1. the wheel lag: each wheel's speed w heads for its target w* as the exact first-order
       response with tau = wheel_time_constant over a held target, w* + (w - w*) exp(-h / tau);
    2. the body's speed limiter caps that change, as Gazebo's DiffDrive applies it to the command
       (gz-math SpeedLimiter): v rises by at most linear_acceleration h and falls by at most
       linear_deceleration h (signed v: with only a rise limit, braking from forward motion is
       immediate and so is speeding up backwards), omega changes by at most angular_acceleration h;
    3. each wheel changes by at most wheel_acceleration h (Gazebo classic's max_wheel_acceleration).
    The limits act on the change the lag asks for, so that with both dw/dt = clip((w* - w) / tau,
    -a, a) whatever h. Without any of them the wheels are at their targets."""
    if not is_zero(profile.wheel_time_constant):
        target = target + (wheels - target) * jnp.exp(-h / profile.wheel_time_constant)
    body = (profile.linear_acceleration, profile.linear_deceleration, profile.angular_acceleration)
    if any(a is not None for a in body):
        d = profile.separation
        now, goal = from_wheels(wheels[0], wheels[1], d), from_wheels(target[0], target[1], d)
        v = rate_limited(now[0], goal[0], profile.linear_deceleration, profile.linear_acceleration, h)
        a = profile.angular_acceleration
        omega = rate_limited(now[1], goal[1], a, a, h)
        target = jnp.stack(to_wheels(jnp.stack([v, omega]), d))
    if profile.wheel_acceleration is not None:
        target = rate_limited(wheels, target, profile.wheel_acceleration, profile.wheel_acceleration, h)
    return target


def follow_integral(
    wheels: jax.Array, target: jax.Array, profile: RobotProfile, h: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """:func:`follow` over h with a held target, and the integral of the wheel speeds over h (m):
    exact in continuous time for instant wheels and for the per-wheel acceleration (a wheel ramps
    at wheel_acceleration until it reaches its target, then rests there); with the body's speed
    limiter or the wheel lag, the speeds at the end times h (:func:`follow`'s convention). h may be
    0 (nothing changes but instant wheels, which are at their target). ``identify``'s replay
    integrates the recorded commands piece by piece with it, so that its poses are continuous in
    the command latency although the ramps are not smooth."""
    body = (profile.linear_acceleration, profile.linear_deceleration, profile.angular_acceleration)
    if any(a is not None for a in body) or not is_zero(profile.wheel_time_constant):
        end = follow(wheels, target, profile, h)
        return end, end * h
    a = profile.wheel_acceleration
    if a is None:
        return target, target * h
    gap = target - wheels
    reach = a * h
    end = wheels + jnp.clip(gap, -reach, reach)
    # reached after |gap| / a: the ramp's mean (wheels + target) / 2 until then, the target after
    integral = jnp.where(
        jnp.abs(gap) <= reach, target * h - gap * jnp.abs(gap) / (2.0 * a), wheels * h + jnp.sign(gap) * (0.5 * a * h * h)
    )
    return end, integral


def motion(wheels: jax.Array, profile: RobotProfile) -> jax.Array:
    """The robot's true (v, omega) from its wheel speeds (right, left), with the profile's scales."""
    return scaled(from_wheels(wheels[0], wheels[1], profile.separation), profile)


def works_per_wheel(profile: RobotProfile) -> bool:
    """Whether the profile acts on each wheel (clamp, quantum, dead zone, acceleration); if not,
    the motion is the truncated command itself, without a round trip through wheel speeds."""
    return (
        profile.wheel_limit is not None
        or _present(profile.wheel_quantum)
        or _present(profile.dead_zone)
        or profile.body_max_linear is not None
        or profile.body_max_angular is not None
        or holds_goals(profile)
        or has_dynamics(profile)
    )


def _is_one(value) -> bool:
    """value == 1 for a Python number; False for a traced value (``identify`` fits the scales)."""
    return isinstance(value, (int, float)) and value == 1.0


def scaled(u: jax.Array, profile: RobotProfile) -> jax.Array:
    """(linear_scale u_1, angular_scale u_2)."""
    if _is_one(profile.linear_scale) and _is_one(profile.angular_scale):
        return u
    return jnp.stack([profile.linear_scale * u[0], profile.angular_scale * u[1]])


def drive(u: jax.Array, state: jax.Array, profile: RobotProfile, h: float, tick=True) -> tuple[jax.Array, jax.Array]:
    """One controller period h of the robot: the published command u that has reached it and the
    wheel state (:func:`rest_wheels`: speeds and goals) it had -> (its true (v, omega) over the
    period, its wheel state). ``tick``: whether the motor loop sends new goals in this period
    (:func:`motor_tick`); the goals it sends pass the servo's refusal (:func:`servo_goals`).
    The one place where a profile's firmware path is applied (simulator, identify, the simulated
    robot); shapes (2,) or (2, B) for u, (4,) or (4, B) for the state."""
    if not works_per_wheel(profile):
        return applied(u, profile), state
    wheels, goals = state[:2], state[2:]
    new = wheel_commands(u, profile)
    if holds_goals(profile):
        new = servo_goals(new, goals, profile)
        if tick is not True:
            new = jnp.where(tick, new, goals)
    wheels = follow(wheels, new, profile, h)
    return motion(wheels, profile), jnp.concatenate([wheels, new.astype(wheels.dtype)])


def held_motion(t, u_published, profile: RobotProfile, phase: float = 0.0):
    """The true (v, omega) (N, 2) of commands u_published (N, 2) published at times t (N,) s, each
    held until the next (the last for the median interval), through :func:`drive` from wheels at
    rest, no latency, the motor loop's ticks at ``phase``: the motion a logged trial's metrics
    integrate, as the simulator's do (its metrics use drive's motion over each period;
    :func:`applied` alone would have the wheels at every command at once)."""
    import numpy as np

    t, u = np.asarray(t, float), np.asarray(u_published, float)
    if not works_per_wheel(profile) or len(t) == 0:
        return np.asarray(applied(jnp.asarray(u.T), profile)).T
    gaps = np.diff(t)
    h = np.append(gaps, np.median(gaps) if len(gaps) else 0.0)
    start = t - t[0]  # each command acts over [t_k, t_k + h_k)

    def one(state, inp):
        uk, hk, tk = inp
        v, state = drive(uk, state, profile, hk, motor_tick(tk, hk, phase, profile))
        return state, v

    _, v = jax.lax.scan(one, rest_wheels(), (jnp.asarray(u), jnp.asarray(h), jnp.asarray(start)))
    return np.asarray(v)


def applied(u_published: jax.Array, profile: RobotProfile) -> jax.Array:
    """The true (v, omega) of a published command held long enough for the wheels to follow it
    (no latency, no acceleration limit); without per-wheel effects, the truncated command scaled."""
    if not works_per_wheel(profile):
        u = truncate_command(u_published, profile.truncate) if _present(profile.truncate) else u_published
        return scaled(u, profile)
    return motion(wheel_commands(u_published, profile), profile)

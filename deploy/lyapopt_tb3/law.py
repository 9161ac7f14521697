"""The control law as the robot runs it: ``controllers.controller.update``, the simulator's own
update (docs/math.md section 2), jitted once for one run (a batch of one) with the node's
``Controller`` and its parameters. Nothing of the law is written here: this module turns the
node's floats into the update's arrays and back, and refuses a non-finite command.

The controller's state stays on the device between updates; a call sends the pose, the time and
whether the pose is fresh, and brings back one vector (a, u_raw, u, V(x), stopped, done, the
motion the profile predicts for u, the pose the law used).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from controllers.controller import Controller, ControllerState, LawParams, init, update
from controllers.controller import resumed as controller_resumed
from controllers.robot import applied
from lyapopt import require_x64


class Law(NamedTuple):
    """What the node runs: the controller (checked when it was made) and its parameters, V's
    (arrays) and the gains (floats), for one run."""

    controller: Controller
    params: LawParams


class LawState(NamedTuple):
    """The controller's state (None before the first update), whether it has stopped, and the
    bracket coefficients of the last update (for the trial log)."""

    ctrl: ControllerState | None = None
    done: bool = False
    a: tuple[float, float, float] = (0.0, 0.0, 0.0)


class Update(NamedTuple):
    """One controller update: a (3,), the raw and the saturated (published) command (2,) (m/s,
    rad/s), V(x), whether the controller stopped at this update, the motion the controller's
    profile predicts for the published command, and the pose the law used."""

    a: tuple[float, float, float]
    u_raw: tuple[float, float]
    u: tuple[float, float]
    V: float
    reached: bool
    u_applied: tuple[float, float]
    x_law: tuple[float, float, float]


def _one_run(params: LawParams) -> LawParams:
    """The parameters as a batch of one (float64)."""
    return jax.device_put(jax.tree.map(lambda a: jnp.asarray(a, jnp.float64)[None], params))


def resumed(law: Law, state: LawState, x) -> LawState:
    """The state after the robot was held at zero (stale poses): ``controllers.controller.resumed``."""
    if state.ctrl is None:
        return state
    pose = jnp.asarray(np.asarray(x, np.float64))[:, None]
    return state._replace(ctrl=controller_resumed(law.controller, state.ctrl, pose))


def make_update(law: Law) -> Callable[[LawState, Any, float, bool], tuple[LawState, Update]]:
    """``update(state, x, t, fresh=True) -> (state, Update)``; compiled once, here, so that the
    first control tick is as fast as the others. Raises FloatingPointError rather than return a
    NaN command."""
    require_x64("the robot node's control law")
    ctrl = law.controller
    params = _one_run(law.params)
    V = ctrl.law.V if ctrl.law.oscillates else None

    def core(prm, state, pose, t, fresh):
        state, out = update(ctrl, prm, state, pose[:, None], t, fresh)
        value = jax.vmap(V)(prm.v_params, out.x.T) if V is not None else jnp.zeros((1,))
        flat = [out.a, out.u_raw, out.u, value[None], out.stopped[None], state.done[None]]
        flat += [applied(out.u, ctrl.profile), out.x]
        return state, jnp.concatenate([f[:, 0].astype(jnp.float64) for f in flat])

    core = jax.jit(core)
    first = init(ctrl, jnp.zeros((3, 1)))

    def step(state: LawState, x, t: float, fresh: bool = True) -> tuple[LawState, Update]:
        """fresh: the pose x arrived since the last update (the estimator's correction)."""
        ctrl_state = first if state.ctrl is None else state.ctrl
        new, flat = core(params, ctrl_state, np.asarray(x, np.float64), float(t), bool(fresh))
        out = np.asarray(flat)
        if not np.isfinite(out).all():
            raise FloatingPointError(f"control law gave a non-finite value at x = {list(x)}, t = {t}: {out}")
        v = out.tolist()
        a = (v[0], v[1], v[2])
        up = Update(a, (v[3], v[4]), (v[5], v[6]), v[7], v[8] > 0.5, (v[10], v[11]), (v[12], v[13], v[14]))
        return LawState(new, v[9] > 0.5, a), up

    step(LawState(), (0.0, 0.0, 0.0), 0.0)  # compile now
    return step

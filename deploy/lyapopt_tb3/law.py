"""The control law as the robot runs it: ``controllers.controller.update``, the simulator's own
update (docs/math.md section 2), jitted once for one run (a batch of one) with the node's
``Controller`` and its parameters. Nothing of the law is written here: this module turns the
node's floats into the update's arrays and back, and refuses a non-finite command.

A call sends one vector (the pose, the time, whether the pose is fresh, and the controller's state
raveled by ``jax.flatten_util.ravel_pytree``) and brings back one (a, u_raw, u, V(x), stopped,
done, stopped for good, the motion the profile predicts for u, the pose the law used, and the new state): one
transfer each way, which is most of the cost of a call.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from controllers.controller import Controller, LawParams, init, update
from controllers.controller import resumed as controller_resumed
from controllers.robot import applied
from lyapopt import require_x64


class Law(NamedTuple):
    """What the node runs: the controller (checked when it was made) and its parameters, V's
    (arrays) and the gains (floats), for one run."""

    controller: Controller
    params: LawParams


class LawState(NamedTuple):
    """The controller's state as one float64 vector (``update.unpack`` gives the
    ``ControllerState``; None before the first update), whether it has stopped, the bracket
    coefficients of the last update (for the trial log), and whether it has stopped for good (the
    stop rule's look again at rest done, or none to do)."""

    ctrl: np.ndarray | None = None
    done: bool = False
    a: tuple[float, float, float] = (0.0, 0.0, 0.0)
    final: bool = False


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


def resumed(law: Law, state: LawState, x, update) -> LawState:
    """The state after the robot was held at zero (stale poses): ``controllers.controller.resumed``."""
    if state.ctrl is None:
        return state
    pose = jnp.asarray(np.asarray(x, np.float64))[:, None]
    return state._replace(ctrl=update.pack(controller_resumed(law.controller, update.unpack(state.ctrl), pose)))


def make_update(law: Law) -> Callable[[LawState, Any, float, bool], tuple[LawState, Update]]:
    """``update(state, x, t, fresh=True) -> (state, Update)``; compiled once, here, so that the
    first control tick is as fast as the others. One float64 vector goes in (the pose, t, fresh and
    the state, raveled) and one comes out (the outputs and the new state): the parameters are
    constants of the compiled update. Raises FloatingPointError rather than return a NaN command.
    ``update.unpack(vector)`` and ``update.pack(ControllerState)`` convert the state."""
    require_x64("the robot node's control law")
    ctrl = law.controller
    params = _one_run(law.params)
    V = ctrl.law.V if ctrl.law.oscillates else None
    first, unravel = ravel_pytree(init(ctrl, jnp.zeros((3, 1))))
    n_out = 16

    def core(packed):
        pose, t, fresh = packed[0:3], packed[3], packed[4] > 0.5
        state, out = update(ctrl, params, unravel(packed[5:]), pose[:, None], t, fresh)
        value = jax.vmap(V)(params.v_params, out.x.T) if V is not None else jnp.zeros((1,))
        flat = [out.a, out.u_raw, out.u, value[None], out.stopped[None], state.done[None]]
        flat += [applied(out.u, ctrl.profile), out.x, state.final[None]]
        return jnp.concatenate([f[:, 0].astype(jnp.float64) for f in flat] + [ravel_pytree(state)[0]])

    core = jax.jit(core)
    first = np.asarray(first)

    def step(state: LawState, x, t: float, fresh: bool = True) -> tuple[LawState, Update]:
        """fresh: the pose x arrived since the last update (the estimator's correction)."""
        flat_state = first if state.ctrl is None else state.ctrl
        packed = np.concatenate([np.asarray(x, np.float64), (float(t), float(bool(fresh))), flat_state])
        out = np.asarray(core(packed))
        v = out[:n_out].tolist()
        if not np.isfinite(v).all():
            raise FloatingPointError(f"control law gave a non-finite value at x = {list(x)}, t = {t}: {v}")
        a = (v[0], v[1], v[2])
        up = Update(a, (v[3], v[4]), (v[5], v[6]), v[7], v[8] > 0.5, (v[10], v[11]), (v[12], v[13], v[14]))
        return LawState(out[n_out:], v[9] > 0.5, a, v[15] > 0.5), up

    step.unpack = unravel
    step.pack = lambda ctrl_state: np.asarray(ravel_pytree(ctrl_state)[0])
    step(LawState(), (0.0, 0.0, 0.0), 0.0)  # compile now
    return step

"""``lyapopt simulate --system NAME`` for another driftless system than the unicycle: one closed
loop (or the starts --x0 gives) of ``controllers.driftless`` on the ideal plant (docs/math.md
section 7; docs/commands.md, "lyapopt simulate"), its t_conv, final |x| and largest |u_i| as
``controllers.driftless.simulate`` gives them, and with --plot the logged path of every update.

V, the gains, the mode, the period and the tolerance are parsed by ``lyapopt evaluate --system``'s
helpers (``_evaluate._potential``, ``_evaluate._loop``); the numbers printed and written are
``controllers.evaluation.evaluate_driftless``'s (``controllers.driftless.simulate``). The logged
path for the plot is :func:`logged_paths`, the loop of ``controllers.driftless._run_one`` with each
update's state and input kept, built from the module's public functions (``coefficients``,
``oscillating_input``, ``rk4_held``)."""

from __future__ import annotations

import argparse
import functools
import json
import sys

import numpy as np

from controllers.driftless import DEFAULTS as DRIFTLESS_DEFAULTS
from lyapopt.errors import InputError
from lyapopt.jsonsafe import json_safe
from lyapopt.validate import number_in

from ._common import CLIError, check_writable, emit, overrides_given, parse_float, parse_floats, render

MAX_PLOT_STARTS = 8  # one column of the figure per start
MAX_LOGGED = 2_000_000  # starts x updates logged for --plot (each update's x and u kept)
DRIFTLESS_ONLY = ("v_diag", "gamma", "eps", "k1", "substeps", "tol")  # refused on the unicycle
COLUMNS = ("start", "x0", "t_conv", "final |x|", "largest |u_i|")


def add_options(p: argparse.ArgumentParser) -> None:
    """--system and the options of another system than the unicycle (evaluate --system's)."""
    d = DRIFTLESS_DEFAULTS
    p.add_argument(
        "--system",
        help="the system (lyapopt.systems.SYSTEMS; default unicycle): another system than the unicycle "
        "runs the law of controllers/driftless.py on the ideal plant (docs/math.md section 7)",
    )
    p.add_argument("--V-diag", dest="v_diag", metavar="C1,...,CN", help="another system: V = sum_i c_i x_i^2")
    p.add_argument("--gamma", help=f"another system: the law's gain gamma > 0 (default {d['gamma']:g})")
    p.add_argument("--eps", help=f"another system: the base oscillation's period eps = 2 pi / omega, s (default {d['eps']:g})")
    p.add_argument("--k1", help=f"another system: k1 > 0, k2 = 4 / k1 (default {d['k1']:g})")
    p.add_argument("--substeps", help=f"another system: RK4 steps per controller period (default {d['substeps']})")
    p.add_argument("--tol", help=f"another system: the tolerance on the Euclidean |x| (default {d['tol']:g})")


def refuse_system_flags(args: argparse.Namespace) -> None:
    """The unicycle: the options of another system, each refused in one line naming it."""
    for dest in DRIFTLESS_ONLY:
        if getattr(args, dest) is not None:
            flag = "--V-diag" if dest == "v_diag" else f"--{dest}"
            raise CLIError(f"{flag}: applies to another system than the unicycle (--system)")


def _refuse_unicycle_flags(args: argparse.Namespace, system) -> None:
    """The unicycle's robot, plant, preset, law and options: one line naming the first one given."""
    given = [("--robot", args.robot is not None, "no robot profile")]
    given += [(f"--{flag}", True, "no robot profile") for flag in overrides_given(args)]
    given += [
        ("--plant mujoco", args.plant == "mujoco", "not a robot's plant"),
        ("--preset", args.preset is not None, "the presets are the unicycle's"),
        (f"--controller {args.controller}", args.controller != "gradient", "the gradient law only"),
        ("--saturation", args.saturation is not None, "no saturation"),
        ("--estimator-gain", args.estimator_gain is not None, "no pose estimate"),
        ("--heading-margin", args.heading_margin is not None, "no heading"),
        ("--seed", args.seed is not None, "no noise to seed"),
        ("--csv", args.csv is not None, "the CSV has the unicycle's columns; use --out or --plot"),
        ("--mode both", args.mode == "both", "one mode a run: sampling (default) or continuous"),
    ]
    for flag, bad, what in given:
        if bad:
            raise CLIError(
                f"{flag}: applies to the unicycle; system {system.name} runs controllers/driftless.py on the "
                f"ideal plant dx/dt = sum_i u_i f_i(x): {what}"
            )


def parse_starts(text: str | None, n: int) -> np.ndarray:
    """--x0 for another system: X1,...,XN, several starts separated by ';' (default the first start
    of ``controllers.driftless.sphere_starts(n)``: e_1). Shape (S, n)."""
    from controllers.driftless import sphere_starts

    if text is None:
        return sphere_starts(n)[:1]
    starts = [parse_floats(part.strip(), "--x0") for part in text.split(";")]
    if any(len(x0) != n for x0 in starts):
        raise CLIError(f"--x0: expected {n} numbers X1,...,X{n} a start (n = {n}; starts separated by ';'), got {text!r}")
    return np.array(starts, dtype=float)


def _potential(args: argparse.Namespace, system):
    """(V, params, description) by evaluate's ``_potential``, its FILE read as --V's."""
    from ._evaluate import _potential as evaluate_potential

    try:
        return evaluate_potential(argparse.Namespace(file=args.vfile, v_diag=args.v_diag), system)
    except CLIError as exc:
        text = str(exc)
        text = "--V:" + text[len("FILE:"):] if text.startswith("FILE:") else text
        raise CLIError(text.replace("(FILE)", "(--V FILE)").replace("FILE gives V", "--V gives V")) from None


def _loop(args: argparse.Namespace, system):
    """The closed loop of the flags (evaluate's ``_loop``; defaults controllers.driftless.DEFAULTS)."""
    from ._evaluate import _loop as evaluate_loop

    horizon = number_in(parse_float(args.T, "--T"), "--T:", 1e-3, 1e5, unit="s", error=CLIError)
    flags = {k: getattr(args, k) for k in ("gamma", "eps", "k1", "mode", "dt_ctrl", "substeps", "tol")}
    return evaluate_loop(argparse.Namespace(**flags), system, horizon)


def run_system(args: argparse.Namespace, system) -> int:
    """``simulate --system NAME``: the run(s), printed (table or JSON), --out's JSON, --plot's figure."""
    from controllers.evaluation import evaluate_driftless

    _refuse_unicycle_flags(args, system)
    check_writable(args.plot, "--plot", args.force)
    check_writable(args.out, "--out", args.force)
    V, params, potential = _potential(args, system)
    loop = _loop(args, system)
    starts = parse_starts(args.x0, system.n)
    if args.plot:
        _check_plot(loop, starts)
    try:
        ev = evaluate_driftless(loop, V, params, starts, potential)
    except InputError as exc:
        raise CLIError(f"--x0: {exc}") from None
    doc = {"file": args.vfile, "x0": args.x0 or "sphere_starts(n)[0]", **ev.document()}
    if args.out:
        emit(json.dumps(json_safe(doc), indent=2) + "\n", args.out)
    if args.plot:
        t, xs, us = logged_paths(loop, V, params, starts)
        plot_system_runs(args.plot, loop, t, xs, us, ev.result.t_conv)
        print(f"wrote {args.plot}", file=sys.stderr)
    sys.stdout.write(json.dumps(json_safe(doc), indent=2) + "\n" if args.format == "json" else table(doc))
    return 0


def table(doc: dict) -> str:
    """One row per start (COLUMNS: t_conv as the float it is, inf when not converged for good)
    under a line saying what ran."""
    g, v = doc["gains"], doc["V"]
    v_text = f"V {v['family']} from {doc['file']}" if v["kind"] == "file" else f"V diag({','.join(f'{c:g}' for c in v['weights'])})"
    head = (
        f"{doc['system']} on the ideal plant; {v_text}; gamma {g['gamma']:g}, k1 {g['k1']:g}, k2 {g['k2']:g}, "
        f"eps {g['eps']:g} s; {doc['mode']}, dt_ctrl {doc['dt_ctrl']:g} s, {doc['substeps']} RK4 steps; "
        f"T {doc['horizon']:g} s; tolerance |x| <= {doc['tol']:g}; t_conv in s, inf: not converged for good\n"
    )
    rows = [
        {
            "start": r["start"], "x0": ",".join(f"{c:g}" for c in r["x0"]), "t_conv": repr(r["t_conv"]),
            "final |x|": f"{r['final_norm']:.4g}", "largest |u_i|": f"{max(r['max_input']):.4g}",
        }
        for r in doc["runs"]
    ]  # fmt: skip
    return head + render(rows, "table", COLUMNS)


# -- the logged path (--plot) ---------------------------------------------------------------------


def _check_plot(loop, starts: np.ndarray) -> None:
    if len(starts) > MAX_PLOT_STARTS:
        raise CLIError(f"--plot: draws at most {MAX_PLOT_STARTS} starts (one column each), got {len(starts)}")
    if len(starts) * loop.updates > MAX_LOGGED:
        raise CLIError(
            f"--plot: logs every update, {len(starts)} start(s) x {loop.updates} updates; at most {MAX_LOGGED} "
            "(a shorter --T, a longer --dt-ctrl or fewer starts)"
        )


def _logged_one(loop, V, params, x0):
    """``controllers.driftless._run_one``'s loop with every update's state (before the update) and
    input kept: (x at the horizon, x (updates, n), u (updates, m))."""
    import jax
    import jax.numpy as jnp

    from controllers.driftless import coefficients, oscillating_input, rk4_held

    system, gains, dt = loop.system, loop.gains, loop.dt_ctrl
    block, h = loop.block, loop.dt_ctrl / loop.substeps
    grad = jax.grad(V, argnums=1)

    def update(carry, k):
        x, a = carry
        u = oscillating_input(system, a, k * dt, gains)
        return (rk4_held(system, u, x, h, loop.substeps), a), (x, u)

    def hold(x, j):
        ks = (j * block + jnp.arange(block)).astype(x.dtype)
        a = coefficients(system, grad(params, x), x, gains.gamma)
        (x, _), logged = jax.lax.scan(update, (x, a), ks)
        return x, logged

    x, (xs, us) = jax.lax.scan(hold, x0, jnp.arange(loop.updates // block))
    return x, xs.reshape(-1, system.n), us.reshape(-1, system.m)


@functools.cache
def _logged_batch():
    import jax

    return jax.jit(jax.vmap(_logged_one, in_axes=(None, None, None, 0)), static_argnums=(0, 1))


def logged_paths(loop, V, params, starts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The closed loop from every start with each update logged: t (updates + 1,) the update times
    and the horizon, x (S, updates + 1, n) the state at them, u (S, updates, m) the input held from
    each update to the next."""
    import jax.numpy as jnp

    x, xs, us = _logged_batch()(loop, V, params, jnp.asarray(np.asarray(starts, dtype=float)))
    x, xs = np.asarray(x), np.asarray(xs)
    t = np.arange(loop.updates + 1) * loop.dt_ctrl
    return t, np.concatenate([xs, x[:, None, :]], axis=1), np.asarray(us)


def plot_system_runs(path: str, loop, t, xs, us, t_conv) -> None:
    """One column per start: each state coordinate against time, each input (held between updates),
    and |x| (log scale) with the tolerance band and t_conv."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from controllers.plots import save_figure

    system, cols = loop.system, len(xs)
    fig, axes = plt.subplots(3, cols, figsize=(6.0 * cols, 10), squeeze=False, sharex=True)
    for c in range(cols):
        done = np.isfinite(t_conv[c])
        axes[0, c].set_title(f"{system.name} from start {c}: " + (f"t_conv = {t_conv[c]:.3f} s" if done else "not converged"))
        for i, name in enumerate(system.state_names):
            axes[0, c].plot(t, xs[c, :, i], lw=0.8, label=name)
        for i in range(system.m):
            axes[1, c].step(t[:-1], us[c, :, i], where="post", lw=0.5, label=f"u{i + 1}")
        norm = np.linalg.norm(xs[c], axis=1)
        ax = axes[2, c]
        ax.semilogy(t, np.maximum(norm, 1e-300), lw=0.9, color="k", label="|x|")
        low = min(float(np.min(norm[norm > 0], initial=loop.tol)), loop.tol) / 10
        ax.axhspan(low, loop.tol, color="g", alpha=0.15, label=f"|x| <= tol = {loop.tol:g}")
        for a in axes[:, c]:
            if done:
                a.axvline(t_conv[c], color="k", ls=":", lw=1)
            a.legend(loc="upper right", fontsize=8, ncols=2)
        axes[0, c].set_ylabel("state")
        axes[1, c].set_ylabel("input")
        ax.set_ylabel("|x|")
        ax.set_xlabel("t (s)")
    save_figure(fig, axes, path)

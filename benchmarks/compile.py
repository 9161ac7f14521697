"""Compile time and run time of the closed loop and of J_X under XLA's two CPU code generators.

``lyapopt.configure()`` asks XLA's CPU compiler for its loop emitters
(``--xla_cpu_use_fusion_emitters=false``, docs/architecture.md, "Process configuration"); ``LYAPOPT_FAST_COMPILE=0``
keeps XLA's default fusion emitters. The choice is process-wide, so each setting runs in a child
process of its own, both in this run, and the ratios compare them. Each child compiles:

- the shipped V file's closed loop on the field Burger (controllers.simulate of ring32, 30 s,
  sampling mode as the file says), then runs it again: compile = first call - mean of the next;
- J_X of the diagonal quadratic on the unicycle (Gauss-Legendre 32^3), the same way;

and reports JAX's own compile clock (``/jax/core/compile/backend_compile_duration``, the XLA part).

    python benchmarks/compile.py [--quick] [--out benchmarks/records/compile.json]

The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from _output import emit

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SETTINGS = {"loop": None, "fusion": "0"}  # the emitters: lyapopt's default, LYAPOPT_FAST_COMPILE=0


def child(rounds: int) -> dict:
    """One setting, measured in this process."""
    import collections

    import jax
    import numpy as np

    import lyapopt

    lyapopt.configure()
    clock = collections.Counter()
    jax.monitoring.register_event_duration_secs_listener(lambda ev, d, **_: clock.__setitem__(ev, clock[ev] + d))
    from controllers.profiles import BURGER
    from controllers.settings import controller_settings
    from controllers.simulator import simulate
    from controllers.spec import file_spec
    from controllers.starts import ring32
    from controllers.tune.objective import field_robot
    from lyapopt import vfile

    vf = vfile.load(os.path.join(ROOT, "examples", "tuned.json"))
    spec = file_spec(vf)
    settings = controller_settings(spec, field_robot(BURGER), horizon=30.0)
    x0 = ring32()
    params = spec.law_params(vf.params, batch=len(x0))

    def closed_loop(seed):
        m, _ = simulate(settings, x0, V=vf.family.V, v_params=params.v_params, gains=params.gains, seed=seed)
        return float(np.nanmean(np.where(np.isfinite(m.t_conv), m.t_conv, np.nan)))

    from lyapopt import Box
    from lyapopt.candidates import DIAG
    from lyapopt.functional import admissibility_batch
    from lyapopt.quadrature import GaussLegendre
    from lyapopt.systems import UNICYCLE

    domain, rule = Box.cube(), GaussLegendre(32)

    def j_x(scale):
        c = {"c1": np.array([1.0 * scale]), "c2": np.array([1.0]), "c3": np.array([0.5])}
        return float(admissibility_batch(DIAG.V, c, UNICYCLE, domain, rule=rule).value[0])

    out = {}
    for name, fn in (("closed_loop", closed_loop), ("j_x", j_x)):
        before = clock["/jax/core/compile/backend_compile_duration"]
        t = time.perf_counter()
        first = fn(1)
        first_s = time.perf_counter() - t
        xla_s = clock["/jax/core/compile/backend_compile_duration"] - before
        times = []
        for i in range(rounds):
            t = time.perf_counter()
            fn(2 + i)
            times.append(time.perf_counter() - t)
        run_s = float(np.mean(times))
        out[name] = {
            "first_call_s": first_s, "run_s": run_s, "compile_s": first_s - run_s, "xla_compile_s": xla_s,
            "value": first,
        }  # fmt: skip
    out["xla_flags"] = os.environ.get("XLA_FLAGS", "")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer timed runs")
    ap.add_argument("--out", default="")
    ap.add_argument("--child", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child)))
        return
    rounds = 2 if args.quick else 10
    results = {}
    for name, choice in SETTINGS.items():
        env = {k: v for k, v in os.environ.items() if k not in ("LYAPOPT_FAST_COMPILE", "XLA_FLAGS")}
        env["LYAPOPT_COMPILE_CACHE"] = "off"  # every program compiled, none loaded
        if choice is not None:
            env["LYAPOPT_FAST_COMPILE"] = choice
        proc = subprocess.run(
            [sys.executable, os.path.abspath(__file__), "--child", str(rounds)],
            env=env, capture_output=True, text=True, check=False,
        )  # fmt: skip
        if proc.returncode != 0:
            sys.exit(f"compile.py: the child for {name!r} failed:\n{proc.stderr[-3000:]}")
        results[name] = json.loads(proc.stdout.strip().splitlines()[-1])
    loop, fusion = (results[n] for n in SETTINGS)
    from lyapopt._config import LOOP_EMITTERS_FLAG

    if LOOP_EMITTERS_FLAG not in loop["xla_flags"]:
        sys.exit(f"compile.py: this jaxlib gets no {LOOP_EMITTERS_FLAG} from lyapopt.configure(): nothing to compare")
    print(f"{'case':28s} {'compile s':>10s} {'XLA s':>8s} {'run s':>8s}")
    for name, r in results.items():
        for what in ("closed_loop", "j_x"):
            c = r[what]
            print(f"{name + ' emitters, ' + what:28s} {c['compile_s']:10.2f} {c['xla_compile_s']:8.2f} {c['run_s']:8.3f}")
    ratios = {
        what: {
            "compile": loop[what]["compile_s"] / fusion[what]["compile_s"],
            "xla_compile": loop[what]["xla_compile_s"] / fusion[what]["xla_compile_s"],
            "run": loop[what]["run_s"] / fusion[what]["run_s"],
            "same_value": loop[what]["value"] == fusion[what]["value"],
        }
        for what in ("closed_loop", "j_x")
    }
    for what, r in ratios.items():
        print(f"{what}: loop / fusion emitters: compile x{r['compile']:.2f}, XLA x{r['xla_compile']:.2f}, "
              f"run x{r['run']:.2f}, same value: {r['same_value']}")  # fmt: skip
    emit({"rounds": rounds, "cores": os.cpu_count(), "settings": results, "ratios": ratios}, args.out, indent=1)


if __name__ == "__main__":
    main()

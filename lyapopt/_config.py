"""Process-wide JAX settings, applied only when asked: ``configure()`` and ``require_x64()``.

Importing lyapopt changes neither ``XLA_FLAGS`` nor JAX's configuration. A program (the
``lyapopt`` command line, the ROS nodes, the tests, the benchmarks) calls :func:`configure` once
at its start; a library caller may instead set ``jax_enable_x64`` itself.
"""

from __future__ import annotations

import os

import jax
import numpy as np

from .errors import ConfigurationError, InputError

MAX_DEFAULT_CPU_DEVICES = 8
_FORCE_FLAG = "--xla_force_host_platform_device_count"
LOOP_EMITTERS_FLAG = "--xla_cpu_use_fusion_emitters"
LOOP_EMITTERS = f"{LOOP_EMITTERS_FLAG}=false"
# the jaxlib versions (major, minor) whose XLA has that flag, checked here: XLA ends the process at
# a flag it does not know, and it is retiring the loop emitters the flag chooses
LOOP_EMITTERS_JAXLIB = ((0, 10),)
FAST_COMPILE_ENV = "LYAPOPT_FAST_COMPILE"
ADDED_ENV = "LYAPOPT_ADDED_LOOP_EMITTERS"  # "1": the flag in XLA_FLAGS is lyapopt's, not the user's
_OFF = ("", "off", "0", "no", "false")


def _backends_initialised() -> bool:
    try:
        from jax._src import xla_bridge
    except ImportError:  # pragma: no cover - a JAX without the private module: assume the worst
        return True
    return bool(xla_bridge.backends_are_initialized())


def _count(value: object, what: str) -> int:
    text = str(value).strip()
    if isinstance(value, bool) or not text.isdigit() or int(text) < 1:
        raise InputError(f"{what} must be an integer >= 1, got {value!r}")
    return int(text)


def _ask_for_cpu_devices(count: int) -> None:
    """Ask XLA for ``count`` host devices (backends not yet initialised)."""
    if hasattr(jax.config, "jax_num_cpu_devices"):  # JAX >= 0.4.38: a config option, no env var
        jax.config.update("jax_num_cpu_devices", count)
        return
    flags = [f for f in os.environ.get("XLA_FLAGS", "").split() if not f.startswith(_FORCE_FLAG)]
    os.environ["XLA_FLAGS"] = " ".join([*flags, f"{_FORCE_FLAG}={count}"])


def loop_emitter_flags(xla_flags: str, jaxlib_version: str, choice: str | None, inherited: bool = False) -> str:
    """``XLA_FLAGS`` with XLA's CPU loop emitters chosen (``--xla_cpu_use_fusion_emitters=false``)
    where that is known to be safe: the flag not already given, a jaxlib of LOOP_EMITTERS_JAXLIB,
    and ``LYAPOPT_FAST_COMPILE`` (``choice``) not off. ``inherited``: the flag in ``xla_flags`` is
    the one lyapopt added in the process that started this one (``LYAPOPT_ADDED_LOOP_EMITTERS``),
    so it is decided again here, not kept as the user's. They compile the shipped file's closed
    loop in 0.81 of the time and XLA's part of it in 0.73 (benchmarks/compile.py; docs/architecture.md,
    "Process configuration", also for run times)."""
    flags = [f for f in xla_flags.split() if not (inherited and f == LOOP_EMITTERS)]
    if choice is not None and choice.strip().lower() in _OFF:
        return " ".join(flags)
    if any(f.startswith(LOOP_EMITTERS_FLAG) for f in flags):
        return " ".join(flags)  # the user's own choice
    parts = jaxlib_version.split(".")
    known = len(parts) >= 2 and all(p.isdigit() for p in parts[:2])
    if not known or (int(parts[0]), int(parts[1])) not in LOOP_EMITTERS_JAXLIB:
        return " ".join(flags)
    return " ".join([*flags, LOOP_EMITTERS])


def _ask_for_loop_emitters() -> None:
    """Set ``XLA_FLAGS`` by :func:`loop_emitter_flags`, marking the flag as lyapopt's (processes
    started from this one inherit both and decide again)."""
    import jaxlib

    before = os.environ.get("XLA_FLAGS", "")
    inherited = os.environ.pop(ADDED_ENV, None) == "1"
    after = loop_emitter_flags(before, jaxlib.__version__, os.environ.get(FAST_COMPILE_ENV), inherited)
    if after != before:
        os.environ["XLA_FLAGS"] = after
    users = not inherited and LOOP_EMITTERS in before.split()
    if LOOP_EMITTERS in after.split() and not users:
        os.environ[ADDED_ENV] = "1"


def configure(cpu_devices: int | None = None) -> None:
    """Configure JAX for lyapopt: float64 on, one CPU device per core, the CPU compiler's loop
    emitters. Idempotent.

    - Enables float64 (``jax_enable_x64``): J_X is reported to 10 digits, the simulator runs in
      float64; float32 stays available per call with ``dtype=jnp.float32``.
    - Asks XLA for ``cpu_devices`` CPU devices; by default ``LYAPOPT_CPU_DEVICES`` if set, else
      the count already given in ``XLA_FLAGS`` (``--xla_force_host_platform_device_count``) or
      ``jax_num_cpu_devices`` if any, else one per core, at most 8. Sharded closed-loop batches
      (``controllers.simulate(shard=True)``, ``lyapopt tune``, ``score --closed-loop``) use every
      device: a single XLA CPU device runs such a loop on one core (measured x1.9 on 2 cores,
      benchmarks/tune.py). Unsharded work runs on the first device. ``LYAPOPT_CPU_DEVICES=1``
      opts out.

    The device count and the emitters can only be chosen before JAX's backends are initialised (before the first
    JAX computation). Once they are up, the count is left as it is; if ``cpu_devices`` was given
    explicitly and differs from the running count, :class:`lyapopt.errors.ConfigurationError` is
    raised. The environment variable and the default never raise.

    Raises:
        InputError: ``cpu_devices`` or ``LYAPOPT_CPU_DEVICES`` is not an integer >= 1.
        ConfigurationError: an explicit ``cpu_devices`` that the running backend does not have.
    """
    explicit = None if cpu_devices is None else _count(cpu_devices, "configure(cpu_devices=...)")
    env = os.environ.get("LYAPOPT_CPU_DEVICES")
    wanted = explicit if explicit is not None else (_count(env, "LYAPOPT_CPU_DEVICES") if env else None)
    jax.config.update("jax_enable_x64", True)
    if _backends_initialised():
        if explicit is not None:
            running = jax.local_device_count("cpu")
            if running != explicit:
                raise ConfigurationError(
                    f"configure(cpu_devices={explicit}): JAX is already running with {running} CPU "
                    f"device(s); call lyapopt.configure() before the first JAX computation"
                )
        return
    _ask_for_loop_emitters()
    if wanted is None:
        if _FORCE_FLAG in os.environ.get("XLA_FLAGS", ""):
            return  # the user chose the count in XLA_FLAGS
        if getattr(jax.config, "jax_num_cpu_devices", -1) != -1:
            return  # ... or in jax.config
        wanted = min(os.cpu_count() or 1, MAX_DEFAULT_CPU_DEVICES)
    _ask_for_cpu_devices(wanted)


COMPILE_CACHE_ENV = "LYAPOPT_COMPILE_CACHE"


def use_compile_cache() -> str | None:
    """Keep compiled programs on disk between processes (JAX's persistent compilation cache), so
    that a command run again skips the compiles of its closed loops (``lyapopt tune --budget-s
    60``: 15 s less, docs/tune.md). The folder: ``LYAPOPT_COMPILE_CACHE`` if set (``off``: no
    cache), else ``$XDG_CACHE_HOME/lyapopt/jax`` (``~/.cache/lyapopt/jax``). Only programs that
    took a second or more to compile are kept (JAX's default). Returns the folder, or None. The
    command line calls it; a library caller may. Results are those of a fresh compile (the same
    executable)."""
    choice = os.environ.get(COMPILE_CACHE_ENV)
    if choice is not None and choice.strip().lower() in _OFF:
        return None
    folder = choice or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "lyapopt", "jax"
    )
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return None  # an unwritable home: compile every time, as without a cache
    jax.config.update("jax_compilation_cache_dir", folder)
    return folder


def x64_enabled() -> bool:
    """True when JAX computes in float64 (``jax_enable_x64``, also inside ``jax.enable_x64()``)."""
    return jax.dtypes.canonicalize_dtype(np.float64) == np.dtype(np.float64)


def require_x64(what: str) -> None:
    """Raise :class:`lyapopt.errors.ConfigurationError` unless float64 is enabled in JAX."""
    if not x64_enabled():
        raise ConfigurationError(
            f"{what} needs float64: call lyapopt.configure() "
            f"(or jax.config.update('jax_enable_x64', True)) before computing"
        )

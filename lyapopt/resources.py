"""Limits on what one call may ask of the machine: inputs whose memory or time would exceed it are
refused before anything is allocated, with the estimate and the limit in the message."""

from __future__ import annotations

import math
import os

from .errors import InputError, ResourceError

MEMORY_FRACTION = 0.25  # of the machine's memory (or the cgroup's limit) that one call may use
GIB = 2.0**30


def _machine_memory() -> tuple[int, str]:
    """Physical memory in bytes, or the cgroup (container) limit where that is smaller."""
    total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    where = "the machine's memory"
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path) as fh:
                text = fh.read().strip()
        except OSError:
            continue
        if text.isdigit() and 0 < int(text) < total:
            total, where = int(text), "the container's memory limit"
        break
    return total, where


def memory_limit() -> tuple[float, str]:
    """(bytes, explanation): what one call may allocate (a quadrature rule, a logged trajectory).

    ``LYAPOPT_MEMORY_LIMIT_GIB`` sets it in GiB; otherwise it is MEMORY_FRACTION (a quarter) of the
    machine's physical memory (``os.sysconf``), or of the cgroup memory limit where that is smaller.
    """
    env = os.environ.get("LYAPOPT_MEMORY_LIMIT_GIB")
    if env:
        try:
            gib = float(env)
        except ValueError:
            gib = math.nan
        if not (math.isfinite(gib) and gib > 0):
            raise InputError(f"LYAPOPT_MEMORY_LIMIT_GIB must be a finite number > 0 (GiB), got {env!r}")
        return gib * GIB, "set by LYAPOPT_MEMORY_LIMIT_GIB"
    total, where = _machine_memory()
    return (
        MEMORY_FRACTION * total,
        f"a quarter of {where}, {total / GIB:.3g} GiB; LYAPOPT_MEMORY_LIMIT_GIB overrides",
    )


def check_memory(nbytes: float, what: str) -> None:
    """Refuse ``what`` when it needs more than :func:`memory_limit`."""
    limit, why = memory_limit()
    if nbytes > limit:
        raise ResourceError(f"{what} needs about {nbytes / GIB:.3g} GiB; the limit is {limit / GIB:.3g} GiB ({why})")


def check_work(units: float, limit: float, what: str, unit: str, rate: float, rate_unit: str) -> None:
    """Refuse ``what`` when its work (``units`` of ``unit``) exceeds ``limit``; the message gives
    the time it would take at ``rate`` units per second."""
    if units > limit:
        raise ResourceError(
            f"{what} is {units:.3g} {unit}, about {units / rate / 3600:.3g} h at {rate:.3g} {rate_unit}; "
            f"the limit is {limit:.3g} {unit}"
        )

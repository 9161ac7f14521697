"""Limits on what one call may ask of the machine: inputs whose memory or time would exceed it are
refused before anything is allocated, with the estimate and the limit in the message."""

from __future__ import annotations

import os

from .errors import ResourceError

MEMORY_FRACTION = 0.25  # of the physical memory, for one array a call allocates


def memory_limit_bytes() -> int:
    """A quarter of the machine's physical memory (``LYAPOPT_MEMORY_LIMIT_GB`` overrides)."""
    override = os.environ.get("LYAPOPT_MEMORY_LIMIT_GB")
    if override:
        return int(float(override) * 2**30)
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        total = 8 * 2**30
    return int(total * MEMORY_FRACTION)


def check_memory(nbytes: float, what: str) -> None:
    """Refuse ``what`` when it needs more than :func:`memory_limit_bytes`."""
    limit = memory_limit_bytes()
    if nbytes > limit:
        raise ResourceError(
            f"{what} needs about {nbytes / 2**30:.3g} GiB; the limit is {limit / 2**30:.3g} GiB "
            f"(a quarter of this machine's memory; LYAPOPT_MEMORY_LIMIT_GB overrides)"
        )


def check_work(units: float, limit: float, what: str, unit: str, rate: float, rate_unit: str) -> None:
    """Refuse ``what`` when its work (``units`` of ``unit``) exceeds ``limit``; the message gives
    the time it would take at ``rate`` units per second."""
    if units > limit:
        raise ResourceError(
            f"{what} is {units:.3g} {unit}, about {units / rate / 3600:.3g} h at {rate:.3g} {rate_unit}; "
            f"the limit is {limit:.3g} {unit}"
        )

"""The command line in a process of its own, as an interactive shell starts it."""

from __future__ import annotations

import sys

# a shell's background job (nohup, &) starts with SIGINT ignored, Python then keeps it ignored and
# every child inherits that: the shim restores Python's own handler, as an interactive run has it,
# so that a test's Ctrl-C reaches the command however the suite was started
_SHIM = (
    "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "sys.argv = ['lyapopt', *sys.argv[1:]]; runpy.run_module('lyapopt_cli', run_name='__main__')"
)


def interactive_cli(*args: str) -> list[str]:
    """The argv of ``lyapopt ARGS`` in a fresh interpreter that takes Ctrl-C (SIGINT)."""
    return [sys.executable, "-c", _SHIM, *args]

"""The error types of lyapopt's boundary: what a user can get wrong.

``InputError`` is raised by every validator of user input (flags, files, parameters, settings);
the command line reports it as one line and exit status 2. Any other exception is a bug and
is shown as one (a traceback, exit status 1). It subclasses ``ValueError`` so that library
callers that catch ``ValueError`` keep working.
"""

from __future__ import annotations


class InputError(ValueError):
    """A bad input: the message names the field, the value and the allowed range."""


class ResourceError(InputError):
    """An input whose memory or time would exceed the machine: the message gives the estimate
    and the limit."""


class ConfigurationError(RuntimeError):
    """The program has not configured JAX the way a computation needs (e.g. float64 is off):
    the message says which call turns it on. Not an input error: a caller's setup is wrong."""

"""The ``lyapopt`` command line."""

from __future__ import annotations

import sys
import warnings

from lyapopt._config import configure
from lyapopt.errors import InputError

from . import _compare, _dryrun, _evaluate, _identify, _optimize, _score, _simulate, _table, _tune
from ._common import CLIError as CLIError
from ._common import Parser
from ._tune import default_search as default_search

COMMANDS = {
    "optimize-V": _optimize,
    "table": _table,
    "score": _score,
    "simulate": _simulate,
    "evaluate": _evaluate,
    "compare": _compare,
    "identify": _identify,
    "tune": _tune,
    "dry-run": _dryrun,
}


def build_parser() -> Parser:
    from lyapopt import __version__

    parser = Parser(prog="lyapopt", description="Lyapunov function candidates for nonholonomic robots.")
    parser.add_argument("--version", action="version", version=f"lyapopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for module in COMMANDS.values():
        module.add_parser(sub)
    for command in sub.choices.values():
        if any("--out" in a.option_strings for a in command._actions):
            command.add_argument(
                "--force", action="store_true", help="overwrite an existing --out (and --export-best) file"
            )
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; ``argv`` defaults to ``sys.argv[1:]``. Returns the exit status: 0, 2 for a
    bad input (:class:`lyapopt.errors.InputError`, one line on stderr), 3 for a non-finite result,
    130 when interrupted. Any other exception is a bug and propagates with its traceback."""
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    parser = build_parser()
    with warnings.catch_warnings():
        warnings.showwarning = _one_line_warning
        return _main(parser, argv)


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"lyapopt: warning: {message}", file=sys.stderr)


def _main(parser, argv: list[str]) -> int:
    try:
        configure()
        args = parser.parse_args(argv)
        args.argv = argv  # the command line actually run, for the V file's provenance
        return COMMANDS[args.command].run(args) or 0
    except InputError as exc:  # CLIError, VFileError, ResourceError: the user's input, one line
        print(f"lyapopt: error: {exc}", file=sys.stderr)
        return 2
    except FloatingPointError as exc:
        print(f"lyapopt: error: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("lyapopt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

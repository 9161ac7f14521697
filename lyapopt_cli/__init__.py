"""The ``lyapopt`` command line."""

from __future__ import annotations

import sys
import warnings

from lyapopt._config import configure, use_compile_cache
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
                "--force", action="store_true", help="overwrite existing output files (--out, --plot, --csv, --history, --report, --export-best)"
            )
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; ``argv`` defaults to ``sys.argv[1:]``. Returns the exit status: 0, 2 for a
    bad input (:class:`lyapopt.errors.InputError`, one line on stderr), 3 for a non-finite result,
    130 when interrupted. Any other exception is a bug and propagates with its traceback."""
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    parser = build_parser()
    with warnings.catch_warnings():
        warnings.showwarning = _one_line_warnings()
        return _main(parser, argv)


def _one_line_warnings():
    """A showwarning that prints each distinct warning once per command, on one line."""
    seen: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        text = str(message)
        if text not in seen:
            seen.add(text)
            print(f"lyapopt: warning: {text}", file=sys.stderr)

    return show


def _main(parser, argv: list[str]) -> int:
    try:
        configure()
        use_compile_cache()
        args, extra = parser.parse_known_args(argv)
        if extra:
            raise CLIError(unrecognized(parser, args.command, extra))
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


def unrecognized(parser: Parser, command: str, extra: list[str]) -> str:
    """The error for arguments no option of ``command`` takes, with the closest option's name for
    a misspelt flag (difflib, as the ROS nodes' parameters suggest theirs)."""
    import difflib

    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    names = [o[2:] for a in sub._actions for o in a.option_strings if o.startswith("--")]
    flag = extra[0].split("=", 1)[0]
    close = difflib.get_close_matches(flag.lstrip("-"), names, n=1, cutoff=0.7) if flag.startswith("-") else []
    hint = f"; did you mean --{close[0]}?" if close else f" (lyapopt {command} --help lists its options)"
    return f"{command}: unrecognized argument{'s' if len(extra) > 1 else ''} {' '.join(extra)}{hint}"


if __name__ == "__main__":
    sys.exit(main())

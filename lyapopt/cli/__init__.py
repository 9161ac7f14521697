"""The ``lyapopt`` command line."""

from __future__ import annotations

import sys

from . import _compare, _identify, _optimize, _score, _simulate, _table, _tune
from ._common import CLIError, Parser

COMMANDS = {
    "optimize-V": _optimize,
    "table": _table,
    "score": _score,
    "simulate": _simulate,
    "compare": _compare,
    "identify": _identify,
    "tune": _tune,
}


def build_parser() -> Parser:
    parser = Parser(prog="lyapopt", description="Lyapunov function candidates for nonholonomic robots.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for module in COMMANDS.values():
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return COMMANDS[args.command].run(args) or 0
    except (CLIError, ValueError) as exc:
        print(f"lyapopt: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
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

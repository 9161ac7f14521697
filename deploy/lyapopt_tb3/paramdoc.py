"""The parameter table of docs/deploy.md, generated from the node's own declarations
(``params.PARAMETERS``), so that the documentation cannot drift from the code.

    python -m lyapopt_tb3.paramdoc            # print the table
    python -m lyapopt_tb3.paramdoc --write    # replace it in docs/deploy.md

The table sits between ``BEGIN`` and ``END`` (two HTML comments, invisible when rendered).
No rclpy: this runs wherever lyapopt is installed.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from typing import Any

BEGIN = "<!-- parameters:begin -->"
END = "<!-- parameters:end -->"
DEPLOY_DOC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "docs", "deploy.md")

_NOT_SET = "unset"  # declared without a value; the description says where it comes from


def _default(value: Any) -> str:
    """The default as one writes it after ``-p name:=``; None: declared without a value."""
    if value is None:
        return _NOT_SET
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, (list, tuple)):
        return "`[" + ", ".join(repr(float(v)) for v in value) + "]`"
    if isinstance(value, float):
        return f"`{value!r}`"
    return f"`{value}`"


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def parameter_table(parameters: Sequence[Any] | None = None) -> str:
    """The markdown table of ``parameters`` (default: the node's ``PARAMETERS``), one row each:
    name, type, default, allowed values, description; ends with a newline."""
    if parameters is None:
        from .params import PARAMETERS as parameters
    rows = [
        "| parameter | type | default | allowed | description |",
        "|---|---|---|---|---|",
    ]
    for p in parameters:
        rows.append(
            f"| `{p.name}` | {p.kind} | {_cell(_default(p.default))} | {_cell(p.allowed)} | {_cell(p.description)} |"
        )
    return "\n".join(rows) + "\n"


def replace_table(document: str, table: str) -> str:
    """``document`` with the text between BEGIN and END replaced by ``table``."""
    start, end = document.find(BEGIN), document.find(END)
    if start < 0 or end < start:
        raise ValueError(f"the document has no {BEGIN} ... {END} block")
    return document[: start + len(BEGIN)] + "\n" + table + document[end:]


def current_table(document: str) -> str:
    """The text between BEGIN and END, without the newline that follows BEGIN."""
    start, end = document.find(BEGIN), document.find(END)
    if start < 0 or end < start:
        raise ValueError(f"the document has no {BEGIN} ... {END} block")
    return document[start + len(BEGIN) : end].removeprefix("\n")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m lyapopt_tb3.paramdoc", description="the lyapopt-tb3 parameter table (markdown)"
    )
    parser.add_argument("--write", action="store_true", help="replace the table in the document")
    parser.add_argument("--doc", default=DEPLOY_DOC, help="the document (default: docs/deploy.md)")
    args = parser.parse_args(argv)
    table = parameter_table()
    if not args.write:
        sys.stdout.write(table)
        return 0
    with open(args.doc) as fh:
        document = fh.read()
    updated = replace_table(document, table)
    if updated != document:
        with open(args.doc, "w") as fh:
            fh.write(updated)
    return 0


if __name__ == "__main__":
    sys.exit(main())

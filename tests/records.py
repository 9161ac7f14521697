"""Helpers for the tests that hold a page of docs/ to a benchmark's committed record."""

from __future__ import annotations

import re

from studies.docblocks import read_record as read_record


def signed_numbers(*records) -> set[str]:
    """Every float of the records as a page quotes a correlation: signed, three decimals."""
    known: set[str] = set()

    def walk(o):
        if isinstance(o, dict):
            for v in o.values():
                walk(v)
        elif isinstance(o, list):
            for v in o:
                walk(v)
        elif isinstance(o, float):
            known.add(f"{o:+.3f}")

    for r in records:
        walk(r)
    return known


def assert_quotes_only(text: str, *records) -> None:
    """Every signed three-decimal number of ``text`` is one of the records' (and there is one)."""
    quoted = set(re.findall(r"[+-]\d\.\d{3}\b", text))
    assert quoted, "no numbers quoted"
    missing = quoted - signed_numbers(*records)
    assert not missing, sorted(missing)


NUMBER = re.compile(r"(?<![\w.^/])-?(\d+\.\d+)(?![\w.])")  # the digits; a sign is compared away


def record_numbers(node, out: set) -> set:
    """Every number of a record, unsigned, into ``out``."""
    if isinstance(node, dict):
        for v in node.values():
            record_numbers(v, out)
    elif isinstance(node, list):
        for v in node:
            record_numbers(v, out)
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        out.add(abs(float(node)))
    return out


def quotes_missing(text: str, numbers: set) -> list[str]:
    """The decimal numbers of ``text`` that no number of the record gives at the printed
    precision, as it is or in milli-units or per cent."""
    missing = []
    for literal in NUMBER.findall(text):
        digits = len(literal.split(".")[1])
        if not any(f"{scale * v:.{digits}f}" == literal for v in numbers for scale in (1, 1e3, 1e2)):
            missing.append(literal)
    return missing

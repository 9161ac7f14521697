"""Helpers for the tests that hold a page of docs/ to a benchmark's committed record."""

from __future__ import annotations

import functools
import importlib
import os
import re
from dataclasses import dataclass
from typing import Any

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


# -- figures by name ---------------------------------------------------------------------------

_STEP = re.compile(r"\.?([^.\[\]]+)|\[(-?\d+)\]|\[\"([^\"]+)\"\]")
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# the number of a figure: like NUMBER, and also at the end of a sentence ("... at 0.0374.")
FIGURE_NUMBER = re.compile(r"(?<![\w.^/])-?(\d+\.\d+)(?!\w|\.\d)")


@dataclass(frozen=True)
class Figure:
    """Figures a page quotes, each by name: ``quote.format(*values)`` must appear in the page
    exactly, the values being ``fields`` of ``source``.

    ``source`` is a record (a path from the repository root, ``benchmarks/records/x.json``) or a
    Python attribute (``module:NAME``) for a setting the code defines; a field is a path into it,
    ``a.b[2].c`` or ``plants["burger, 0.1 ms"].x`` for a key with a dot (empty for the attribute
    itself), optionally scaled: ``a.b*1e3`` for millimetres
    from metres, ``a.b*100`` for per cent.
    """

    quote: str
    source: str
    fields: tuple[str, ...]

    def values(self) -> list[Any]:
        return [_field(_load(self.source), f) for f in self.fields]

    def text(self) -> str:
        return self.quote.format(*self.values())


@functools.lru_cache(maxsize=None)
def _load(source: str) -> Any:
    if source.endswith(".json"):
        return read_record(os.path.join(_ROOT, source))
    module, _, name = source.partition(":")
    return getattr(importlib.import_module(module), name)


def _field(root: Any, field: str) -> Any:
    """``field`` (a path, optionally ``*scale``) of ``root``."""
    path, _, scale = field.partition("*")
    node = root
    for key, index, quoted in _STEP.findall(path):
        if index:
            node = node[int(index)]
        else:
            key = quoted or key
            node = node[key] if isinstance(node, dict) else getattr(node, key)
    return float(scale) * node if scale else node


def prose(text: str) -> str:
    """``text`` without its generated blocks (``<!-- name:begin -->`` .. ``end``), fenced code and
    inline code: what is left is what a writer typed."""
    text = re.sub(r"<!-- ([\w:-]+):begin -->.*?<!-- \1:end -->", "", text, flags=re.S)
    text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    return re.sub(r"`[^`\n]*`", "", text)


def unnamed_figures(text: str, figures: list[Figure], stated: dict[str, str] | None = None) -> list[str]:
    """The decimal numbers of ``text`` that lie in no figure's quote, each with its line number;
    raises AssertionError where a figure's quote is not in ``text`` (it names its value).

    ``stated``: quotes whose numbers no record or code holds because the page itself sets them
    (an example's input, a definition), each with the reason.
    """
    quotes = [(q, f"the page does not say {q!r}") for q in stated or {}]
    quotes += [(f.text(), f"the page does not quote {f.text()!r} ({f.source}: {', '.join(f.fields)})") for f in figures]
    covered = []
    for quoted, missing in quotes:
        spans = [m.span() for m in re.finditer(re.escape(quoted), text)]
        assert spans, missing
        covered.extend(spans)
    loose = []
    for m in FIGURE_NUMBER.finditer(text):
        if not any(a <= m.start() and m.end() <= b for a, b in covered):
            loose.append(f"line {text.count(chr(10), 0, m.start()) + 1}: {m.group(0)}")
    return loose


def assert_every_figure_named(text: str, figures: list[Figure], covered: dict[str, str] | None = None) -> None:
    """The check of each page's test: it names figures, every decimal of ``text`` lies in one of
    their quotes (or in ``covered``'s: stated, derived or unbacked), and a number added to the
    page would be caught."""
    assert figures, "no figures: the check would be empty"
    assert unnamed_figures(text, figures, covered) == []
    added = unnamed_figures(text + "\nt_conv 12345.678 s\n", figures, covered)
    assert added == [f"line {text.count(chr(10)) + 2}: 12345.678"], added

"""JSON for results: a time that never happened (inf) or a value that does not exist (NaN) is
written as null, since JSON has neither; reading a user's JSON file with one-line errors; and the
one atomic write of a JSON document (V files, profiles, trial summaries)."""

from __future__ import annotations

import json
import math
import os
from typing import Any

from .errors import InputError


def read_json(path: str, where: str | None = None, error: type[Exception] = InputError) -> Any:
    """The JSON document in ``path``; ``error("<where>: cannot read: ...")`` or "not valid JSON"."""
    where = path if where is None else where
    try:
        with open(path) as fh:
            return json.load(fh)
    except OSError as exc:
        raise error(f"{where}: cannot read: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise error(f"{where}: not valid JSON: {exc}") from None


def write_json(path: str, doc: Any) -> None:
    """Write ``doc`` to ``path`` as indented JSON, atomically: into ``path.tmp``, then renamed over
    ``path``, so that a crash never leaves half a file."""
    tmp = f"{path}.tmp"
    with open(tmp, "w") as fh:
        json.dump(doc, fh, indent=2)
        fh.write("\n")
    os.replace(tmp, path)


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None, through dicts, lists and tuples."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value

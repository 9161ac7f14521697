"""What every benchmark script ends with: its JSON object as the last stdout line, and in a file;
and what the closed-loop studies of one V file share (their flags, the file with its controller
section changed)."""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # studies/ sits beside benchmarks/


def emit(doc: dict, out: str = "", indent: int | None = None) -> None:
    """Print ``doc`` as one JSON line (the script's last) and, with ``out``, write it there too
    (``indent`` spaces a level in the file, for a record meant to be read in a diff)."""
    line = json.dumps(doc)
    if out:
        with open(out, "w") as fh:
            fh.write((json.dumps(doc, indent=indent) if indent else line) + "\n")
    print(line)


def read(path: str) -> dict:
    """An earlier run's object: its file's, or its last line's (``studies.docblocks.read_record``)."""
    from studies.docblocks import read_record

    return read_record(path)


def file_study_args(doc: str) -> argparse.Namespace:
    """The flags of a closed-loop study of one V file: --V (default the shipped file), --seeds
    (default 4) and --out; ``doc`` the script's docstring (its first line the description)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--V", default="examples/tuned.json")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--out", default="")
    return ap.parse_args()


def with_controller(vf, **fields):
    """The V file ``vf`` with these fields of its controller section replaced (its path kept),
    parsed and checked as a file is."""
    from dataclasses import replace

    from lyapopt import vfile

    return replace(vfile.parse(dict(vf.raw, controller=dict(vf.raw["controller"], **fields))), path=vf.path)

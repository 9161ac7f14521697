"""Wall time of ``lyapopt tune --budget-s 60``, the whole command, as a record (docs/tune.md, "Wall
time"). Three runs, each a fresh process on this machine, timed around the process:

- ``fresh``: no compile cache (``LYAPOPT_COMPILE_CACHE=off``), the report's peers on a thread
  beside the search (the default);
- ``after``: no compile cache, ``--report-after-search`` (the search keeps every core, the peers
  are simulated after it: the command before the thread);
- ``warm``: the default, its compile cache in a new folder filled by one run before (not timed).

Each row keeps the report JSON's seconds (search, report after it, the thread beside it), the
generations, configurations and best objective of the search: what the thread costs the search.
Not a ratio benchmark: the command is measured, not a computation against a NumPy reference.

    python benchmarks/tune_wall.py [--budget S] [--out benchmarks/records/tune_wall.json]

Prints the record as the last line.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def timed_tune(folder: str, budget: float, cache: str, *flags: str) -> dict:
    """One ``lyapopt tune`` in a fresh process: its wall time and the report's search figures."""
    out = os.path.join(folder, f"t{len(os.listdir(folder))}.json")
    env = dict(os.environ, LYAPOPT_COMPILE_CACHE=cache, PYTHONPATH=ROOT)
    command = [sys.executable, "-m", "lyapopt_cli", "tune", "--budget-s", f"{budget:g}", "--out", out, *flags]
    t0 = time.perf_counter()
    done = subprocess.run(command, cwd=folder, env=env, capture_output=True, text=True, timeout=3600)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        sys.exit(f"tune failed ({done.returncode}): {done.stderr[-2000:]}")
    report = json.load(open(out.replace(".json", ".report.json")))
    search = report["search"]
    return {
        "flags": " ".join(flags),
        "whole_s": round(wall, 1),
        "seconds": report["seconds"],
        "generations": search["generations"],
        "configurations": search["configurations"],
        "best_objective": round(search["best_objective"], 4),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=60.0)
    ap.add_argument("--out", default=os.path.join(ROOT, "benchmarks", "records", "tune_wall.json"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cache = os.path.join(tmp, "cache")
        runs = {
            "fresh": timed_tune(tmp, args.budget, "off"),
            "after": timed_tune(tmp, args.budget, "off", "--report-after-search"),
        }
        timed_tune(tmp, args.budget, cache)  # fills the cache
        runs["warm"] = timed_tune(tmp, args.budget, cache)
    record = {
        "command": f"lyapopt tune --budget-s {args.budget:g}",
        "date": datetime.date.today().isoformat(),
        "cores": os.cpu_count(),
        "runs": runs,
    }
    from _output import emit  # benchmarks/, the script's folder, is on sys.path

    emit(record, args.out, indent=2)


if __name__ == "__main__":
    main()

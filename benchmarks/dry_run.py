"""The dry run of the shipped file, as a record (docs/deploy.md, "Dry run in one command"): runs
``lyapopt dry-run examples/tuned.json`` (the node against the simulated Burger over real ROS 2, in
real time) and keeps the record the dry run writes (compare's JSON document: the trial's metrics,
the re-simulation's, the paths' distance) with the node's stop line. Not a timing benchmark.

    python benchmarks/dry_run.py [--out benchmarks/records/dry_run.json]

Prints the record as the last line; docs/deploy.md's paragraph is rendered from it
(``python -m studies.headline --write``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import re
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHIPPED = "examples/tuned.json"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "benchmarks", "records", "dry_run.json"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = os.path.join(tmp, "run")
        command = [sys.executable, "-m", "lyapopt_cli", "dry-run", SHIPPED, "--out", folder]
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([ROOT, os.path.join(ROOT, "deploy")]))
        done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
        if done.returncode != 0:
            sys.exit(f"dry run failed ({done.returncode}): {done.stderr[-2000:]}")
        compare = json.load(open(os.path.join(folder, "compare.json")))
        node_log = open(os.path.join(folder, "node.log")).read()
    stop = re.search(r"stopping at t = [^\n]*", node_log)
    record = {
        "command": "lyapopt dry-run " + SHIPPED,
        "date": datetime.date.today().isoformat(),
        "stop_line": stop.group(0) if stop else None,
        "real": compare["real"],
        "simulated": compare["simulated"],
        "deviation": compare["deviation"],
        "law_check": compare["law_check"],
    }
    from _output import emit  # benchmarks/, the script's folder, is on sys.path

    emit(record, args.out, indent=2)


if __name__ == "__main__":
    main()

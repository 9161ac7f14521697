"""docs/tutorial.md: its python blocks, in order, in a fresh interpreter, print what the page
says they do (a user's system registered, J_X, optimize_V, the general closed loop, the shipped
V file on the Burger in the field over 4 seeds, a user's law, the plot), figure for figure."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PRINTED = [
    "3 2",
    "J_X[|x|^2] = 0.3333 +- <roundoff>",  # the error estimate at rounding level (1.1e-16 here)
    "J_X: 0.3333 -> 0.0282",
    "{'c1': 0.201, 'c2': 1.0, 'c3': 0.063}",
    "12/12 converged, worst t_conv 1.485 s",
    "t_conv over 4 seeds: 6.12 s +- 0.43; rests 3.03 mm from the goal",
    "turn-drive rests 500 mm from the goal, t_conv inf",
    "wrote tutorial_paths.png",
]


def tutorial_code() -> str:
    return "\n".join(re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "tutorial.md").read_text(), re.S))


def test_the_tutorial_runs_in_a_fresh_interpreter_and_prints_its_figures(tmp_path):
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "deploy")]))
    done = subprocess.run(
        [sys.executable, "-c", tutorial_code()], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.splitlines()
    error = re.fullmatch(r"J_X\[\|x\|\^2\] = 0\.3333 \+- (\S+)", lines[1])
    assert error and float(error.group(1)) < 1e-12
    assert lines[:1] + lines[2:] == PRINTED[:1] + PRINTED[2:]
    assert (tmp_path / "tutorial_paths.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

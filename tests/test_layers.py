"""The layers are the packages, and their dependencies run one way (docs/architecture.md):

    lyapopt (the core) < controllers (the closed loop) < controllers.field (the field tools)
        < lyapopt_tb3 (the robot package) < lyapopt_cli (the command line, the top)

and studies/ (code only benchmarks and tests use, not installed) may import any installed layer
but the command line, while no installed module imports it.

A lower layer never imports a higher one: checked at run time (each layer imported in a fresh
interpreter, then sys.modules inspected) and statically (every ``import`` in a lower layer's
source, inside functions too, since a lazy import is still a dependency). A module's layer is its
package: there is no list of modules to keep. ROS (rclpy and its message packages, rosbags) is
used only by the robot package's node modules, the field tools' recording readers and the tests.
"""

from __future__ import annotations

import ast
import functools
import importlib.util
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# (layer, package), lowest first; a module's layer is the last whose package holds it
LAYERS = (
    ("core", "lyapopt"),
    ("controllers", "controllers"),
    ("field", "controllers.field"),
    ("lyapopt_tb3", "lyapopt_tb3"),
    ("top", "lyapopt_cli"),
    ("studies", "studies"),
)
PACKAGES = {layer: package for layer, package in LAYERS}
RCLPY = ("rclpy", "rcl_interfaces", "geometry_msgs", "nav_msgs", "rosgraph_msgs")
ROS = (*RCLPY, "rosbags")


def _above(layer: str) -> tuple[str, ...]:
    names = [name for name, _ in LAYERS]
    return tuple(PACKAGES[n] for n in names[names.index(layer) + 1 :] if n != "studies") + ("studies",)


FORBIDDEN = {  # layer -> the packages it must not import
    "core": (*_above("core"), *ROS),
    "controllers": (*_above("controllers"), *ROS),
    # the recording readers (controllers.field.recordings) use the pure-Python rosbags inside functions;
    # importing the field tools still loads none of ROS (checked at run time below)
    "field": (*_above("field"), *RCLPY),
    "lyapopt_tb3": _above("lyapopt_tb3"),
    # the command line runs the robot package's node only as its own console script: compare reads
    # recordings with controllers.field.comparison, which the node fills its parameters from too
    "top": ("lyapopt_tb3", "studies"),
    "studies": ("lyapopt_cli", *RCLPY),
}


def _module_files() -> dict[str, Path]:
    """Every module of the three packages, by dotted name."""
    out = {}
    for base, package in ((ROOT, "lyapopt"), (ROOT, "controllers"), (ROOT / "deploy", "lyapopt_tb3"),
                          (ROOT, "lyapopt_cli"), (ROOT, "studies")):
        for path in sorted((base / package).rglob("*.py")):
            parts = path.relative_to(base).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


MODULES = _module_files()
NAMED = {f for names in FORBIDDEN.values() for f in names}


def _under(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def layer_of(name: str) -> str:
    """The layer of the package that holds the module (the innermost)."""
    held = [layer for layer, package in LAYERS if _under(name, package)]
    return held[-1] if held else "unplaced"


def imports_of(name: str, path: Path, top_level_only: bool = False) -> set[str]:
    """The absolute module names a module imports (relative imports resolved; ``from a import b``
    gives a, and a.b where that is a module of ours or a forbidden package)."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    nodes = ast.walk(tree) if not top_level_only else _top_level(tree.body)
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module
            found.add(mod)
            found |= {f"{mod}.{a.name}" for a in node.names} & (MODULES.keys() | NAMED)
    return found


def _top_level(body):
    """Statements run at import time: the module body, with if/try/with blocks opened."""
    for stmt in body:
        yield stmt
        for field in ("body", "orelse", "finalbody", "handlers"):
            inner = getattr(stmt, field, None)
            if isinstance(inner, list) and not isinstance(stmt, (ast.FunctionDef, ast.ClassDef)):
                yield from _top_level(inner)


def _hits(names: set[str], forbidden: tuple[str, ...]) -> list[str]:
    return sorted(n for n in names if any(_under(n, f) for f in forbidden))


def test_every_module_is_in_a_layer_and_the_core_holds_no_command_line():
    """The command line is a package of its own (it imports every layer), not a part of the core."""
    unplaced = [n for n in MODULES if layer_of(n) == "unplaced"]
    assert unplaced == [], f"modules in no layer: {unplaced}"
    for gone in ("lyapopt.tune", "lyapopt.cli", "lyapopt.__main__", "controllers.paper", "controllers.identify"):
        assert importlib.util.find_spec(gone) is None, gone


def test_studies_are_not_installed():
    import fnmatch
    import tomllib

    include = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]["include"]
    assert [p for p in include if fnmatch.fnmatch("studies", p)] == [], include
    assert [p for p in include if fnmatch.fnmatch("lyapopt_cli", p)] != [], include


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_no_module_imports_a_higher_layer_anywhere_in_its_source(layer):
    bad = {
        name: _hits(imports_of(name, path), FORBIDDEN[layer])
        for name, path in MODULES.items()
        if layer_of(name) == layer
    }
    bad = {k: v for k, v in bad.items() if v}
    assert bad == {}, f"{layer} modules importing a higher layer: {json.dumps(bad, indent=1)}"


def _needs_ros(name: str) -> bool:
    """True when importing the module imports ROS (directly or through a sibling) at import time:
    some module its import-time imports reach imports ROS (each module's imports read once)."""
    todo, seen = [name], {name}
    while todo:
        names = _top_level_imports(todo.pop())
        if _hits(names, ROS):
            return True
        fresh = [n for n in names if n in MODULES and n not in seen]
        seen.update(fresh)
        todo.extend(fresh)
    return False


@functools.cache
def _top_level_imports(name: str) -> frozenset[str]:
    return frozenset(imports_of(name, MODULES[name], top_level_only=True))


CHECK = textwrap.dedent(
    """
    import importlib, json, sys
    modules, forbidden = json.loads(sys.argv[1]), json.loads(sys.argv[2])
    blame = {}
    for name in modules:
        importlib.import_module(name)
        for loaded in list(sys.modules):
            if any(loaded == f or loaded.startswith(f + ".") for f in forbidden):
                blame.setdefault(loaded.split(".")[0] if loaded.split(".")[0] != "lyapopt" else loaded, name)
    print(json.dumps(blame))
    """
)


def _fresh_import(modules: list[str], forbidden: tuple[str, ...]) -> dict[str, str]:
    """Import ``modules`` in order in a new interpreter; {forbidden package: the first module
    after whose import it was loaded}."""
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(ROOT / "deploy"), env.get("PYTHONPATH", "")])
    proc = subprocess.run(
        [sys.executable, "-c", CHECK, json.dumps(modules), json.dumps(list(forbidden))],
        capture_output=True,
        text=True,
        timeout=240,
        env=env,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_importing_the_core_loads_no_higher_layer():
    modules = [n for n in MODULES if layer_of(n) == "core"]
    assert {"lyapopt.functional", "lyapopt.vfile"} <= set(modules)
    blame = _fresh_import(modules, FORBIDDEN["core"])
    assert blame == {}, f"forbidden package: the core module whose import loaded it: {blame}"


def test_importing_controllers_loads_neither_the_robot_package_nor_the_cli_nor_ros():
    modules = [n for n in MODULES if layer_of(n) in ("controllers", "field")]
    assert {"controllers.simulator", "controllers.field.identify"} <= set(modules)
    blame = _fresh_import(modules, (*FORBIDDEN["field"], "rosbags"))
    assert blame == {}, f"forbidden package: the controllers module whose import loaded it: {blame}"


def test_importing_the_plain_robot_modules_loads_no_cli_and_no_ros():
    modules = [n for n in MODULES if layer_of(n) == "lyapopt_tb3" and not _needs_ros(n)]
    assert {"lyapopt_tb3.law", "lyapopt_tb3.params", "lyapopt_tb3.convert"} <= set(modules)
    blame = _fresh_import(modules, (*FORBIDDEN["lyapopt_tb3"], *ROS))
    assert blame == {}, f"forbidden package: the lyapopt_tb3 module whose import loaded it: {blame}"


@pytest.mark.ros
def test_importing_the_ros_nodes_loads_no_cli():
    modules = [n for n in MODULES if layer_of(n) == "lyapopt_tb3" and _needs_ros(n)]
    assert {"lyapopt_tb3.node", "lyapopt_tb3.sim", "lyapopt_tb3._ros"} <= set(modules)
    blame = _fresh_import(modules, FORBIDDEN["lyapopt_tb3"])
    assert blame == {}, f"forbidden package: the lyapopt_tb3 module whose import loaded it: {blame}"


def test_the_scanner_sees_lazy_and_relative_imports():
    """The static check is only as good as its scanner: it must find imports inside functions
    and resolve relative ones (the command line, the top layer, has both)."""
    assert "controllers.profiles" in imports_of("lyapopt_cli._common", MODULES["lyapopt_cli._common"])  # in a function
    assert "lyapopt_cli._compare" in imports_of(
        "lyapopt_cli", MODULES["lyapopt_cli"]
    )  # from . import _compare
    assert "lyapopt.domain" in imports_of(
        "lyapopt_cli._common", MODULES["lyapopt_cli._common"]
    )  # from ..domain
    assert "controllers.field.trial" in imports_of("lyapopt_cli._compare", MODULES["lyapopt_cli._compare"])
    assert _needs_ros("lyapopt_tb3.node") and not _needs_ros("lyapopt_tb3.law")

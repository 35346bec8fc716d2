"""The house's layout, read from the code's own imports: the core stands below the nodes and
imports no ROS, the ROS wiring (herding_ros) below the dog side and the sim side, the product never
imports the research tooling, no modules import each other in a circle, no two modules share a
name, and no code outside the registry compares a controller's name. The core also installs with
plain pip and runs with ROS out of reach."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from conftest import ROOT

SRC = ROOT / "herding_ws" / "src"
PACKAGES = ("herding_core", "herding_ros", "herding_control", "herding_sim", "herding_research")
# what a ROS-free module may not import: rclpy and the rest of the ROS client stack, messages
ROS = ("rclpy", "rcl", "rmw", "rosidl", "ament_index_python", "builtin_interfaces", "rcl_interfaces")
ROS_FREE_WIRE = ("herding_ros.cdr", "herding_ros.frames", "herding_ros.topics", "herding_ros.process_env")


def _is_ros(name: str) -> bool:
    top = name.split(".")[0]
    return top in ROS or top.startswith(("rcl", "rmw", "rosidl")) or top.endswith("_msgs")


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                lines.update(range(sub.lineno, (sub.end_lineno or sub.lineno) + 1))
    return lines


def module_imports() -> dict[str, set[str]]:
    """Every module of the four Python packages -> what it imports (anywhere in the file, a
    function's lazy imports too; not what only a type checker reads)."""
    out: dict[str, set[str]] = {}
    for pkg in PACKAGES:
        for f in sorted((SRC / pkg / pkg).rglob("*.py")):
            mod = ".".join(f.relative_to(SRC / pkg).with_suffix("").parts).removesuffix(".__init__")
            tree = ast.parse(f.read_text(), str(f))
            skip = _type_checking_lines(tree)
            names: set[str] = set()
            for node in ast.walk(tree):
                if getattr(node, "lineno", None) in skip:
                    continue
                if isinstance(node, ast.Import):
                    names.update(a.name for a in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    names.add(node.module)
                    names.update(f"{node.module}.{a.name}" for a in node.names)
            out[mod] = names
    return out


def test_the_core_imports_no_ros_and_nothing_above_it():
    imports = module_imports()
    core = {m: i for m, i in imports.items() if m.startswith("herding_core")}
    assert len(core) > 20
    for mod, names in core.items():
        bad = sorted(n for n in names if _is_ros(n) or n.split(".")[0] in PACKAGES[1:])
        assert not bad, f"{mod} imports {bad}: the core stands below the nodes and knows no ROS"
    for mod in ROS_FREE_WIRE:  # the launcher and the in-process tools import these without rclpy
        bad = sorted(n for n in imports[mod] if _is_ros(n))
        assert not bad, f"{mod} imports {bad}"


def test_the_ros_wiring_stands_below_the_dog_side_and_the_sim_side():
    imports = module_imports()
    wiring = {m: i for m, i in imports.items() if m.startswith("herding_ros")}
    assert len(wiring) > 10
    for mod, names in wiring.items():
        bad = sorted(n for n in names if n.split(".")[0] in ("herding_control", "herding_sim", "herding_research"))
        assert not bad, f"{mod} imports {bad}: the ROS wiring knows neither the dogs nor the simulator"
    for mod, names in imports.items():  # the sim side stands on the wiring, never on the dog side's modules
        if mod.startswith("herding_sim"):
            bad = sorted(n for n in names if n.startswith("herding_control"))
            assert not bad, f"{mod} imports {bad}"


def test_no_two_modules_share_a_name():
    by_name: dict[str, list[str]] = {}
    for mod in module_imports():
        if "." in mod:
            by_name.setdefault(mod.rsplit(".", 1)[1], []).append(mod)
    clashes = {name: mods for name, mods in by_name.items() if len(mods) > 1}
    assert not clashes, f"modules of one name: {clashes}"


def test_no_code_compares_a_controller_name_outside_the_registry():
    """What a controller asks of the graph is asked of the registry (``registry.distributed``, ...),
    so that a new controller is one class and one line there, and no node needs telling."""
    from herding_core.registry import CONTROLLERS

    names = set(CONTROLLERS)
    offenders = []
    for pkg in PACKAGES:
        for f in sorted((SRC / pkg / pkg).rglob("*.py")):
            if f.name == "registry.py" and pkg == "herding_core":
                continue
            for node in ast.walk(ast.parse(f.read_text(), str(f))):
                if isinstance(node, ast.Compare) and any(isinstance(op, (ast.Eq, ast.NotEq)) for op in node.ops):
                    sides = [node.left, *node.comparators]
                    if any(isinstance(v, ast.Constant) and v.value in names for v in sides):
                        offenders.append(f"{f.relative_to(SRC)}:{node.lineno}")
    assert not offenders, f"a controller's name compared outside the registry: {offenders}"


def test_the_product_never_imports_the_research_tooling():
    for mod, names in module_imports().items():
        if not mod.startswith("herding_research"):
            bad = sorted(n for n in names if n.startswith("herding_research"))
            assert not bad, f"{mod} imports {bad}"


def test_no_modules_import_each_other_in_a_circle():
    imports = module_imports()
    graph = {m: {n for n in names if n in imports and n != m} for m, names in imports.items()}
    for m in graph:  # `from pkg import mod` is an import of pkg.mod; a package imports nothing here
        graph[m] = {n for n in graph[m] if not n.endswith("__init__")}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = []
            while True:
                w = stack.pop()
                part.append(w)
                if w == v:
                    break
            if len(part) > 1:
                circles.append(sorted(part))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not circles, f"modules that import each other: {circles}"


def test_the_core_manifest_has_no_ros_dependency():
    root = ET.parse(SRC / "herding_core" / "package.xml").getroot()
    deps = [e.text for e in root if e.tag.endswith("depend")]
    assert deps and all(d.startswith("python3-") for d in deps), deps


def test_the_core_installs_with_pip_and_runs_with_ros_out_of_reach(tmp_path):
    """`pip install herding_ws/src/herding_core`, then every core module imported and a library
    scenario run, in an isolated interpreter (no PYTHONPATH, so no colcon workspace) in which an
    import of rclpy, a message package or a herding package above the core fails. (pip builds it
    offline with the environment's setuptools and wheel: the project's requirements have both.)"""
    pytest.importorskip("wheel", reason="pip builds herding_core offline with wheel (requirements.txt)")
    target, source = tmp_path / "site", tmp_path / "herding_core"
    shutil.copytree(SRC / "herding_core", source, ignore=shutil.ignore_patterns("__pycache__"))  # pip builds in it
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--no-deps",
         "--no-build-isolation", "--no-compile", "--target", str(target), str(source)],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    code = f"""
import importlib.abc, pkgutil, sys
class NoRos(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        top = name.split(".")[0]
        if top.startswith(("rclpy", "rcl", "rmw", "rosidl", "ament")) or top.endswith("_msgs") or top in (
            "builtin_interfaces", "herding_ros", "herding_control", "herding_sim", "herding_research"):
            raise ImportError(f"{{name}} is out of reach in this test")
sys.meta_path.insert(0, NoRos())
sys.path.insert(0, {str(target)!r})
import herding_core
assert herding_core.__file__.startswith({str(target)!r}), herding_core.__file__
mods = [m.name for m in pkgutil.walk_packages(herding_core.__path__, "herding_core.")]
for m in mods:
    __import__(m)
from herding_core.catalog import listing, resolve
from herding_core.engine import simulate
from herding_core.scenario import load_scenario
assert len(listing()) >= 19
for c in ("centralized", "one_to_one", "dual_subgradient"):
    run = simulate(load_scenario(resolve("paper_2v2")).with_(controller=c, duration=0.5))
    assert run.ended == "completed", run.ended
print(len(mods))
"""
    out = subprocess.run([sys.executable, "-I", "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout) >= 20

"""The contract document holds what the code declares: every ROS parameter a node declares is in
docs/INTERFACES.md, so that a user who reads it finds every knob (no DDS here: the source is read)."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def declared_parameters() -> list[tuple[str, str]]:
    """(file, name) of every ``declare(node, "name", ...)`` in the packages' sources."""
    out = []
    for package in ("herding_control", "herding_sim"):
        for f in sorted((ROOT / "herding_ws" / "src" / package / package).glob("*.py")):
            for node in ast.walk(ast.parse(f.read_text())):
                if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "declare" and len(node.args) > 1:
                    name = node.args[1]
                    if isinstance(name, ast.Constant) and isinstance(name.value, str):
                        out.append((f.name, name.value))
    return out


def test_every_declared_parameter_is_in_the_contract():
    params = declared_parameters()
    assert len(params) > 40 and ("dog_node.py", "nominal.external") in params  # the reader finds them
    doc = (ROOT / "docs" / "INTERFACES.md").read_text()
    missing = [f"{f}: {name}" for f, name in params if f"| `{name}` |" not in doc]
    assert not missing, f"declared but not in docs/INTERFACES.md's parameter tables: {missing}"

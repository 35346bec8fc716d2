"""The contract document holds what the code declares. Every node declares its parameters from
one table (``herding_control.dog_params``, ``herding_sim.sim_params``), and every row of those
tables is in docs/INTERFACES.md's parameter tables, so that a user who reads it finds every knob.
No DDS here: the tables are plain Python and the sources are read."""

import ast

from conftest import ROOT
from herding_control import dog_params as control
from herding_sim import sim_params as sim

SRC = ROOT / "herding_ws" / "src"


def test_every_parameter_of_every_table_is_in_the_contract():
    tables = {**control.TABLES, **sim.TABLES}
    assert set(tables) >= {"common", "dog_node", "unicycle_bridge", "compose", "sheep_sim", "monitor", "nominal_player"}
    names = [(node, p.name) for node, table in tables.items() for p in table]
    assert len(names) > 40 and ("dog_node", "nominal.external") in names
    doc = (ROOT / "docs" / "INTERFACES.md").read_text()
    missing = [f"{node}: {name}" for node, name in names if f"| `{name}` |" not in doc]
    assert not missing, f"in a parameter table but not in docs/INTERFACES.md's: {missing}"
    for table in tables.values():
        assert len({p.name for p in table}) == len(table), "a parameter twice in one table"
        for p in table:
            assert p.description.strip(), p.name
            assert (p.lo is None) == (p.hi is None), f"{p.name}: a range has both ends"


def test_the_nodes_declare_parameters_only_from_their_tables():
    """One place declares: params.declare (from a table row). A node that called rclpy's
    declare_parameter itself would hold a parameter the contract test cannot see."""
    offenders = []
    for package in ("herding_ros", "herding_control", "herding_sim"):
        for f in sorted((SRC / package / package).glob("*.py")):
            if f.name == "params.py":
                continue
            for node in ast.walk(ast.parse(f.read_text())):
                if isinstance(node, ast.Attribute) and node.attr in ("declare_parameter", "declare_parameters"):
                    offenders.append(f"{f.name}:{node.lineno}")
    assert not offenders, f"parameters declared outside a table: {offenders}"

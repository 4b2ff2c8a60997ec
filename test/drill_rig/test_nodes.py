"""The recipe "add a node": every module of drill_rig/nodes is wired the same way.

A node is a core object in drill_sim (no ROS), an rclpy ``Node`` subclass in
drill_rig/nodes/ whose ``main()`` hands it to drill_rig.runner.run_node and which reports
its state with a StatusPublisher, an entry point in setup.py (``ros2 run drill_rig NAME``)
and a line in drill_rig/cli.py (``drill-rig NAME``). This test fails when a node misses
one of them, so the recipe in docs/how-to-change.md is the complete list.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

from drill_rig.cli import SUBCOMMANDS

ROOT = Path(__file__).resolve().parents[2]
NODE_FILES = sorted(p for p in (ROOT / "drill_rig" / "nodes").glob("*.py")
                    if p.name != "__init__.py")
NODES = [p.stem for p in NODE_FILES]


def _entry_points() -> dict[str, str]:
    """console_scripts of setup.py, read from its syntax tree (no setuptools run)."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    lines = [elt.value for elt in value.elts]
                    return dict(line.replace(" ", "").split("=", 1) for line in lines)
    raise AssertionError("setup.py has no console_scripts")


def test_the_suite_has_its_five_nodes():
    assert NODES == ["controller", "experiment", "filter", "plant", "recorder"]


@pytest.mark.parametrize("name", NODES)
def test_a_node_has_an_entry_point_for_ros2_run_and_a_drill_rig_subcommand(name):
    assert _entry_points()[name] == f"drill_rig.nodes.{name}:main"
    assert SUBCOMMANDS[name][0] == f"drill_rig.nodes.{name}"


@pytest.mark.parametrize("name", NODES)
def test_a_node_is_a_node_subclass_that_reports_its_status(name):
    pytest.importorskip("rclpy")
    from rclpy.node import Node

    module = importlib.import_module(f"drill_rig.nodes.{name}")
    classes = [obj for obj in vars(module).values()
               if isinstance(obj, type) and issubclass(obj, Node) and obj is not Node
               and obj.__module__ == module.__name__]
    assert len(classes) == 1, f"{name}: one Node subclass expected, found {classes}"
    source = Path(module.__file__).read_text()
    assert "StatusPublisher(" in source


@pytest.mark.parametrize("path", NODE_FILES, ids=NODES)
def test_a_node_runs_through_the_one_runner(path):
    """main() (in the module, or for the experiment in drill_rig/experiment_cli.py, which
    also starts the plants) calls drill_rig.runner.run_node; no node module initialises
    or spins rclpy itself."""
    source = path.read_text()
    assert "rclpy.spin(" not in source and "rclpy.init(" not in source
    if path.stem == "experiment":
        source = (ROOT / "drill_rig" / "experiment_cli.py").read_text()
    assert "run_node(" in source

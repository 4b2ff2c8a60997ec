"""launch/drill_rig.launch.py: the rig's nodes as ROS launch expects them -- the plant's
config passed as parameters, every node in the rig's namespace with the rig's own /clock
and /diagnostics, every node required.

The launch packages (launch, launch_ros) are not installable from PyPI: where they are
importable the description is built and its nodes expanded with the launch API; the file
itself is checked everywhere by reading it (ast)."""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

LAUNCH_FILE = Path(__file__).resolve().parents[1] / "launch" / "drill_rig.launch.py"


def _tree() -> ast.Module:
    return ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))


def _node_calls(tree: ast.Module) -> dict[str, dict[str, ast.expr]]:
    """The keyword arguments of every ``Node(...)`` call, by executable."""
    out = {}
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, "id", None) == "Node":
            kw = {k.arg: k.value for k in call.keywords}
            out[ast.literal_eval(kw["executable"])] = kw
    return out


def _constant(tree: ast.Module, name: str):
    for stmt in tree.body:
        if isinstance(stmt, ast.Assign) and getattr(stmt.targets[0], "id", None) == name:
            return ast.literal_eval(stmt.value)
    raise AssertionError(f"no module-level {name} in {LAUNCH_FILE}")


def test_the_launch_file_passes_parameters_namespaces_and_remaps_to_every_node():
    tree = _tree()
    nodes = _node_calls(tree)
    assert set(nodes) == {"recorder", "filter", "controller", "plant"}
    remaps = _constant(tree, "RIG_REMAPS")
    assert ("/clock", "clock") in remaps and ("/diagnostics", "diagnostics") in remaps
    for executable, kw in nodes.items():
        assert ast.literal_eval(kw["name"]) == executable      # the recorder: "recorder"
        assert ast.unparse(kw["namespace"]) == "namespace"      # LaunchConfiguration
        assert ast.unparse(kw["remappings"]) == "RIG_REMAPS"
        assert ast.unparse(kw["on_exit"]) == "required"
        assert "parameters" in kw
    plant = nodes["plant"]["parameters"]
    assert isinstance(plant, ast.List) and ast.unparse(plant.elts[0]) == "ConfigFile(config)"
    overrides = {ast.literal_eval(k) for k in plant.elts[1].keys}
    assert {"sim_time", "lockstep", "rate", "real_time_factor",
            "wait_for_subscribers"} <= overrides
    for executable in ("recorder", "filter", "controller"):
        assert "use_sim_time" in ast.unparse(nodes[executable]["parameters"])
    controller = ast.unparse(nodes["controller"]["parameters"])
    assert "controllers.yaml" in controller and "'controller': controller" in controller
    assert "IfCondition(controlled)" == ast.unparse(nodes["controller"]["condition"])
    # the nodes are built in generate_launch_description itself (`ros2 launch --print`
    # shows them), not in an OpaqueFunction
    (generate,) = [f for f in tree.body if isinstance(f, ast.FunctionDef)
                   and f.name == "generate_launch_description"]
    assert {ast.literal_eval(k["executable"]) for k in _node_calls(generate).values()} == set(
        nodes)
    text = LAUNCH_FILE.read_text()
    assert "--namespace" not in text and "\"sigterm_timeout\"" in text
    assert "--config" not in text and "--sim-time" not in text


def _with(context, **configurations):
    context.launch_configurations.update(configurations)
    return context


@pytest.mark.skipif(importlib.util.find_spec("launch_ros") is None,
                    reason="launch_ros is not installed (not on PyPI)")
def test_the_launch_description_expands_to_namespaced_required_nodes(tmp_path):
    """With the launch API: the nodes' namespaces, remaps, parameter files and overrides
    as launch_ros expands them, and a failing node raises (ros2 launch exits 1)."""
    from launch import LaunchContext
    from launch.events.process import ProcessExited
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    spec = importlib.util.spec_from_file_location("drill_rig_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    context = LaunchContext()
    config = tmp_path / "tuned.yaml"
    config.write_text("/**:\n  ros__parameters:\n    T_sl: 0.3\n")
    context.launch_configurations.update({
        "config": str(config), "sim_time": "true", "namespace": "rig2",
        "bag": str(tmp_path / "bag"), "rate": "500", "real_time_factor": "0.0",
        "controller": "", "lockstep": "false"})
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    from drill_sim.model.parameters import ParameterError

    actions = [e for e in description.entities if not isinstance(e, DeclareLaunchArgument)]
    assert isinstance(actions[0], OpaqueFunction)      # the config check, before the nodes
    assert actions[0].execute(context) == []
    nodes = {n.node_executable: n for n in description.entities if isinstance(n, Node)
             if n.condition is None or n.condition.evaluate(context)}
    assert set(nodes) == {"recorder", "filter", "plant"}    # no controller:=NAME given
    for executable, node in nodes.items():
        node._perform_substitutions(context)
        assert node.node_name == f"/rig2/{executable}"
        assert node.expanded_node_namespace == "/rig2"
        remaps = dict(node.expanded_remapping_rules)
        assert remaps == {"/clock": "clock", "/diagnostics": "diagnostics"}
        assert node.condition is None or node.condition.evaluate(context)
    files, values = [], {}
    for entry in nodes["plant"]._Node__expanded_parameter_arguments:
        path, is_file = entry
        files.append(path)
    assert str(config) in files
    import yaml
    for path in files:
        doc = yaml.safe_load(Path(path).read_text())
        for section in doc.values():
            values.update(section["ros__parameters"])
    assert values["sim_time"] is True and values["rate"] == 500 and values["T_sl"] == 0.3
    assert values["wait_for_subscribers"].startswith("joint_states:2")
    # a shipped config by name; a missing file ends the launch before any node starts
    # (not a plant on its defaults)
    with pytest.raises(ParameterError, match="does not exist"):
        actions[0].execute(_with(LaunchContext(), config="/nonexistent.yaml"))
    assert module.ConfigFile(LaunchConfiguration("c")).perform(
        _with(context, c="torsional")).endswith("config/torsional.yaml")
    with pytest.raises(ParameterError, match="'/nonexistent.yaml' does not exist"):
        module.ConfigFile(LaunchConfiguration("c")).perform(
            _with(context, c="/nonexistent.yaml"))
    exited = ProcessExited(returncode=2, action=nodes["plant"], name="plant-1", cmd=[],
                           cwd=None, env=None, pid=1)
    with pytest.raises(module.RequiredNodeFailed, match="plant-1 exited with code 2"):
        module.required(exited, context)
    clean = ProcessExited(returncode=0, action=nodes["plant"], name="plant-1", cmd=[],
                          cwd=None, env=None, pid=1)
    assert type(module.required(clean, context)[0]).__name__ == "Shutdown"

"""The layering of the core: the contract of .importlinter holds on the tree and fails on a
deliberate violation (a core module importing rclpy, drill_rig or the CLI), no import
cycle among the drill_sim modules, and importing every drill_sim module pulls in no ROS."""

import configparser
import os
import shutil
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

import drill_sim

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"
#: what the core must not import (the forbidden modules of the no-ros contract)
ROS = ("rclpy", "std_msgs", "sensor_msgs", "geometry_msgs", "rosgraph_msgs",
       "diagnostic_msgs", "std_srvs", "builtin_interfaces", "rcl_interfaces")


def env_with_path(path: Path) -> dict:
    """The environment with PYTHONPATH ``path``, without the ROS wheels' bootstrap
    variables (stale ones from another python break this one)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "LD_LIBRARY_PATH")}
    env["PYTHONPATH"] = str(path)
    return env


def lint_imports(cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(LINT_IMPORTS), "--no-cache", "--no-logo"], cwd=cwd,
                          env=env_with_path(cwd), capture_output=True, text=True, timeout=120)


@pytest.fixture
def tree_copy(tmp_path) -> Path:
    """A copy of the drill_sim tree and .importlinter that keeps the contract."""
    shutil.copytree(Path(drill_sim.__file__).parent, tmp_path / "drill_sim",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / ".importlinter", tmp_path / ".importlinter")
    assert lint_imports(tmp_path).returncode == 0
    return tmp_path


def contracts() -> configparser.ConfigParser:
    config = configparser.ConfigParser()
    config.read(ROOT / ".importlinter")
    return config


def subpackages() -> set[str]:
    """drill_sim's direct children (subpackages and modules) but __init__."""
    return {f"drill_sim.{p.stem}" for p in Path(drill_sim.__file__).parent.iterdir()
            if (p.is_dir() and (p / "__init__.py").exists())
            or (p.suffix == ".py" and p.stem != "__init__")}


def test_the_tree_keeps_the_contract():
    proc = lint_imports(ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Contracts: 3 kept, 0 broken." in proc.stdout


def test_the_contract_names_every_subpackage():
    """A new subpackage must take its place in the layers and be kept from the CLI."""
    config = contracts()
    layers = {name.strip() for line in config["importlinter:contract:layers"]["layers"].split()
              for name in line.split("|") if name.strip()}
    no_cli = set(config["importlinter:contract:no-cli"]["source_modules"].split())
    library = subpackages() - {"drill_sim.cli", "drill_sim.__main__"}
    assert library - no_cli == set(), "missing from the no-cli contract"
    assert (library | {"drill_sim.cli"}) - layers == set(), "missing from the layers"
    assert set(config["importlinter:contract:no-ros"]["forbidden_modules"].split()) \
        == {"drill_rig", *ROS}


VIOLATIONS = {
    # an import inside a function counts as much as one at the top
    "rclpy": ("model/_violation.py", "def spin():\n    import rclpy\n    rclpy.init()\n",
              ["The core imports neither drill_rig nor rclpy", "drill_sim.model._violation",
               "rclpy"]),
    "drill_rig": ("measure/_violation.py", "from drill_rig import interface\n",
                  ["The core imports neither drill_rig nor rclpy",
                   "drill_sim.measure._violation", "drill_rig"]),
    "cli": ("simulate/_violation.py", "from drill_sim.cli.common import parse_float\n",
            ["Library modules do not import the command line", "drill_sim.simulate._violation",
             "drill_sim.cli.common"]),
    "argparse": ("equilibria/_violation.py",
                 "import argparse\n\n\ndef solve(args: argparse.Namespace):\n"
                 "    return getattr(args, 'voltage', None)\n",
                 ["Library modules do not import the command line",
                  "drill_sim.equilibria._violation", "argparse"]),
}


@pytest.mark.parametrize("kind", sorted(VIOLATIONS))
def test_the_contract_fails_on_a_core_module_importing_ros_drill_rig_or_the_cli(tree_copy,
                                                                               kind):
    """Also on one that parses a command line itself (argparse)."""
    path, text, fragments = VIOLATIONS[kind]
    (tree_copy / "drill_sim" / path).write_text(text)
    proc = lint_imports(tree_copy)
    assert proc.returncode != 0
    for fragment in fragments:
        assert fragment in proc.stdout, proc.stdout


def test_the_layers_contract_fails_on_an_import_upwards(tree_copy):
    (tree_copy / "drill_sim" / "model" / "_violation.py").write_text(
        "from drill_sim.simulate.simulator import simulate\n")
    proc = lint_imports(tree_copy)
    assert proc.returncode != 0
    assert "drill_sim.model is not allowed to import drill_sim.simulate" in proc.stdout
    assert "drill_sim.model._violation -> drill_sim.simulate.simulator" in proc.stdout


def test_the_package_itself_does_not_import_the_cli():
    """The no-cli contract names the subpackages; drill_sim/__init__.py is checked here."""
    graph = grimp.build_graph("drill_sim", cache_dir=None)
    imported = graph.find_modules_directly_imported_by("drill_sim")
    assert imported and not [m for m in imported if m.startswith("drill_sim.cli")], imported


def import_cycles(graph) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    modules = sorted(graph.modules)
    index, low, on_stack, stack, cycles = {}, {}, set(), [], []
    for root in modules:
        if root in index:
            continue
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in graph.modules:
                    continue
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.find_modules_directly_imported_by(w)))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    component = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        component.append(w)
                        if w == v:
                            break
                    if len(component) > 1:
                        cycles.append(sorted(component))
    return cycles


def test_no_import_cycle_among_the_drill_sim_modules():
    """grimp sees the imports inside functions too, so a cycle cannot hide there; imports
    made only for type annotations (under ``if TYPE_CHECKING:``) never run and do not
    count."""
    graph = grimp.build_graph("drill_sim", cache_dir=None, exclude_type_checking_imports=True)
    cycles = import_cycles(graph)
    described = []
    for component in cycles:
        a, b = component[0], component[1]
        path = graph.find_shortest_chain(a, b) + graph.find_shortest_chain(b, a)[1:]
        described.append(" -> ".join(path))
    assert not cycles, "import cycles: " + "; ".join(described)


def test_the_cycle_finder_names_a_cycle():
    graph = grimp.ImportGraph()
    for name in ("p", "p.a", "p.b", "p.c"):
        graph.add_module(name)
    graph.add_import(importer="p.a", imported="p.b")
    graph.add_import(importer="p.b", imported="p.a")
    graph.add_import(importer="p.c", imported="p.a")
    assert import_cycles(graph) == [["p.a", "p.b"]]


#: run in a fresh interpreter: the ROS packages made unimportable before anything else,
#: then every drill_sim module imported
NO_ROS_SCRIPT = """
import importlib, pkgutil, sys
BLOCKED = set(sys.argv[1].split(","))

class Blocker:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{name} is blocked in this test")
        return None

sys.meta_path.insert(0, Blocker())
import drill_sim
names = [m.name for m in pkgutil.walk_packages(drill_sim.__path__, "drill_sim.")
         if m.name != "drill_sim.__main__"]
for name in names:
    importlib.import_module(name)
loaded = sorted(n for n in sys.modules if n.split(".")[0] in BLOCKED)
print(len(names), "modules;", "loaded:", ",".join(loaded) or "none")
"""


def test_importing_every_drill_sim_module_pulls_in_no_ros():
    proc = subprocess.run([sys.executable, "-c", NO_ROS_SCRIPT, ",".join(("drill_rig",) + ROS)],
                          cwd=ROOT, env=env_with_path(ROOT), capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    count, _, loaded = proc.stdout.strip().partition(" modules; loaded: ")
    # every file but drill_sim/__init__.py and __main__.py is one module of the walk
    files = list(Path(drill_sim.__file__).parent.rglob("*.py"))
    assert int(count) == len(files) - 2 and loaded == "none", proc.stdout

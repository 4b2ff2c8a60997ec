"""Packaging for drill_rig: the pure simulation core (drill_sim) and the ROS 2 nodes (drill_rig).

Works both with pip (``pip install -e '.[dev]'``, as scripts/setup does) and with colcon's
ament_python build type (data_files below give the ament index entry and the share/ files).
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "drill_rig"

setup(
    name=PACKAGE,
    version="0.1.0",
    description=(
        "ROS 2 node suite and analysis toolkit for the TU/e drill-string test rig "
        "(simulated plant with exact stick-slip, equilibria, limit cycles, estimation)"
    ),
    license="Apache-2.0",
    packages=find_packages(include=["drill_rig*", "drill_sim*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"share/{PACKAGE}/config/studies", glob("config/studies/*")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    python_requires=">=3.10",
    # no ROS wheel: drill_sim runs without ROS; mcap: drill_sim.io.bags reads bags with it;
    # dask[distributed] runs the points of `drill-sim study` (drill_sim.study.runner) on a
    # local or remote cluster, pyarrow writes their Parquet tables (drill_sim.study.store);
    # numba compiles the simulation kernel (drill_sim.simulate.kernel)
    install_requires=["numpy", "scipy", "pyyaml", "matplotlib", "rosbags", "mcap",
                      "dask[distributed]", "pyarrow", "numba"],
    # import-linter: the layering contract of .importlinter (scripts/test runs lint-imports);
    # grimp, its import graph, is used directly by test/test_layering.py
    extras_require={"dev": ["pytest", "hypothesis", "ruff", "import-linter", "grimp"]},
    zip_safe=True,
    entry_points={
        "console_scripts": [
            "drill-sim = drill_sim.cli:main",
            "drill-rig = drill_rig.cli:main",
            # the nodes, for `ros2 run drill_rig <node>` (setup.cfg puts them in lib/drill_rig)
            "plant = drill_rig.nodes.plant:main",
            "filter = drill_rig.nodes.filter:main",
            "experiment = drill_rig.nodes.experiment:main",
            "recorder = drill_rig.nodes.recorder:main",
            "controller = drill_rig.nodes.controller:main",
        ],
    },
)

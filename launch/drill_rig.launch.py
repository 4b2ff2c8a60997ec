"""Launch the simulated rig for users with a full ROS 2 install (launch, launch_ros).

    ros2 launch drill_rig drill_rig.launch.py config:=full sim_time:=true namespace:=rig2 \
        bag:=/tmp/run1 rate:=1000.0
    ros2 launch drill_rig drill_rig.launch.py controller:=soft_torque lockstep:=true

The same as ``drill-rig up`` (which needs no launch): the recorder (only with ``bag:=DIR``),
the filter, the controller (only with ``controller:=NAME``, gains from
config/controllers.yaml; ``lockstep:=true`` runs the plant lock-step with it) and the
plant as separate processes. ``config`` is torsional, full (the
shipped files in share/drill_rig/config) or the path of a YAML in the ROS 2 parameter
layout. This file cannot be run on machines without the launch packages (e.g. the
PyPI-wheel installs drill-rig is developed on); ``drill-rig up`` is tested instead.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _config_path(config: str) -> str:
    if config in ("torsional", "full"):
        share = get_package_share_directory("drill_rig")
        return os.path.join(share, "config", f"{config}.yaml")
    return config


def _nodes(context):
    config = _config_path(LaunchConfiguration("config").perform(context))
    sim_time = LaunchConfiguration("sim_time").perform(context).lower() in ("true", "1")
    namespace = LaunchConfiguration("namespace").perform(context).strip("/")
    bag = LaunchConfiguration("bag").perform(context)
    rate = LaunchConfiguration("rate").perform(context)
    controller = LaunchConfiguration("controller").perform(context)
    lockstep = LaunchConfiguration("lockstep").perform(context).lower() in ("true", "1")
    sim_time = sim_time or lockstep

    nodes = []
    if bag:
        recorder_args = ["--output", bag]
        if namespace:
            recorder_args += ["--namespace", namespace]
        if sim_time:
            recorder_args.append("--sim-time")
        nodes.append(Node(package="drill_rig", executable="recorder",
                          arguments=recorder_args, output="screen"))
    nodes.append(Node(package="drill_rig", executable="filter", name="filter",
                      namespace=namespace, parameters=[{"use_sim_time": sim_time}],
                      output="screen"))
    if controller:
        share = get_package_share_directory("drill_rig")
        nodes.append(Node(package="drill_rig", executable="controller", name="controller",
                          namespace=namespace,
                          arguments=["--controller", controller, "--rate", rate],
                          parameters=[os.path.join(share, "config", "controllers.yaml"),
                                      {"use_sim_time": sim_time}], output="screen"))
    plant_args = ["--config", config, "--rate", rate]
    if sim_time:
        plant_args.append("--sim-time")
    nodes.append(Node(package="drill_rig", executable="plant", name="plant",
                      namespace=namespace, arguments=plant_args, output="screen",
                      parameters=[{"lockstep": lockstep}]))
    return nodes


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("config", default_value="torsional",
                              description="torsional, full or a parameter YAML"),
        DeclareLaunchArgument("sim_time", default_value="false",
                              description="simulated time: the plant publishes /clock"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of the rig (a second rig: rig2)"),
        DeclareLaunchArgument("bag", default_value="",
                              description="record into this new bag folder"),
        DeclareLaunchArgument("rate", default_value="1000.0",
                              description="sample rate of the plant, Hz"),
        DeclareLaunchArgument("controller", default_value="",
                              description="also run the controller node with this law"),
        DeclareLaunchArgument("lockstep", default_value="false",
                              description="simulated time, lock-step with the controller"),
        OpaqueFunction(function=_nodes),
    ])

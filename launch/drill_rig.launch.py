"""Launch the simulated rig for users with a full ROS 2 install (launch, launch_ros).

    ros2 launch drill_rig drill_rig.launch.py config:=full sim_time:=true namespace:=rig2 \
        bag:=/tmp/run1 rate:=1000.0
    ros2 launch drill_rig drill_rig.launch.py controller:=soft_torque lockstep:=true

The same as ``drill-rig up`` (which needs no launch): the recorder (only with ``bag:=DIR``),
the filter, the controller (only with ``controller:=NAME``, gains from
config/controllers.yaml; ``lockstep:=true`` runs the plant lock-step with it, in
simulated time) and the plant as separate processes, as ROS nodes take their settings:

* the plant's parameters are ``parameters=[CONFIG_YAML, {rate, sim_time, ...}]``: the
  config file (``torsional``, ``full``: the shipped files in share/drill_rig/config, or
  the path of a YAML in the ROS 2 parameter layout, e.g. a ``ros2 param dump`` of a
  tuned plant), then the launch arguments;
* every node is pushed into ``namespace`` (``namespace=``, i.e. ``-r __ns:=/NS``), the
  recorder included, and every node of the rig has ``/clock`` and ``/diagnostics``
  remapped into it (``/NS/clock``, ``/NS/diagnostics``), so two simulated-time rigs in
  two namespaces keep their own time and each bag holds its own rig's messages;
* every node is required: when one exits, the launch shuts down; when it exited with
  an error (a bad config: the plant exits 2), ``ros2 launch`` ends with a non-zero code.

This file needs the launch packages, which the PyPI-wheel installs drill-rig is developed
on do not have: test/test_launch_file.py checks it with the launch API where that
is installed and by reading it otherwise; ``drill-rig up`` is the tested bring-up.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription, Substitution
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch.utilities import perform_substitutions
from launch_ros.actions import Node

from drill_rig.processes import subscriber_gate
from drill_sim.model.parameters import resolve_config

#: what a rig's nodes see as /clock and /diagnostics: the rig's own, in its namespace
RIG_REMAPS = [("/clock", "clock"), ("/diagnostics", "diagnostics")]
#: the plant starts its simulated time once these have matched (drill-rig up's gate),
#: without and with a recorder
GATE = {(recording, control): subscriber_gate(recording, controller=control)
        for recording in (False, True) for control in (False, True)}


class RequiredNodeFailed(RuntimeError):
    """A node of the rig exited with an error: ``ros2 launch`` reports it and exits 1."""


class ConfigFile(Substitution):
    """The parameter file of the ``config`` argument: a shipped config by name, else the
    path as given. A file that does not exist is an error that ends the launch (launch_ros
    would only warn and start the plant with its defaults)."""

    def __init__(self, config):
        super().__init__()
        self.config = config

    def describe(self) -> str:
        return f"ConfigFile({self.config.describe()})"

    def perform(self, context) -> str:
        config = perform_substitutions(context, [self.config])
        return str(resolve_config(config))      # ParameterError naming it if missing


def check_config(context):
    """First action: the config exists, before any node starts (an error raised while a
    node's parameters are expanded would leave the nodes started before it running)."""
    ConfigFile(LaunchConfiguration("config")).perform(context)
    return []


def required(event, context):
    """on_exit of every node: the rig does not run without it. An exit with an error
    raises (launch then shuts everything down and returns 1), a clean exit shuts down."""
    if event.returncode != 0:
        raise RequiredNodeFailed(f"{event.process_name} exited with code {event.returncode}")
    return [Shutdown(reason=f"{event.process_name} exited")]


def generate_launch_description():
    config = LaunchConfiguration("config")
    sim_time = LaunchConfiguration("sim_time")
    namespace = LaunchConfiguration("namespace")
    bag = LaunchConfiguration("bag")
    controller = LaunchConfiguration("controller")
    lockstep = LaunchConfiguration("lockstep")
    recording = PythonExpression(["'", bag, "' != ''"])
    controlled = PythonExpression(["'", controller, "' != ''"])
    # lock-step is simulated time
    simulated = PythonExpression(["'", sim_time, "'.lower() in ('true', '1') or '", lockstep,
                                  "'.lower() in ('true', '1')"])
    gate = PythonExpression(["{", ", ".join(f"({r}, {c}): '{g}'" for (r, c), g in GATE.items()),
                             "}[('", bag, "' != '', '", controller, "' != '')]"])
    share = get_package_share_directory("drill_rig")
    return LaunchDescription([
        DeclareLaunchArgument("config", default_value="torsional",
                              description="torsional, full or a parameter YAML "
                                          "(e.g. a ros2 param dump of the plant)"),
        DeclareLaunchArgument("sim_time", default_value="false",
                              description="simulated time: the plant publishes the rig's "
                                          "clock, filter and recorder use it"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of the rig (a second rig: rig2)"),
        DeclareLaunchArgument("bag", default_value="",
                              description="record into this new bag folder"),
        DeclareLaunchArgument("rate", default_value="1000.0",
                              description="sample rate of the plant, Hz"),
        DeclareLaunchArgument("real_time_factor", default_value="0.0",
                              description="simulated time: plant seconds per wall second "
                                          "(0 = as fast as the subscribers keep up)"),
        DeclareLaunchArgument("controller", default_value="",
                              description="also run the controller node with this law "
                                          "(pi_speed, soft_torque)"),
        DeclareLaunchArgument("lockstep", default_value="false",
                              description="simulated time, lock-step with the controller"),
        # launch's own timeouts (ExecuteProcess reads these names), longer than its 5 s:
        # after Ctrl-C the plant waits for its subscribers and the recorder writes what is
        # queued and closes the bag, which on a loaded machine takes longer
        DeclareLaunchArgument("sigterm_timeout", default_value="20",
                              description="s after Ctrl-C before a node still running "
                                          "gets SIGTERM"),
        DeclareLaunchArgument("sigkill_timeout", default_value="10",
                              description="s after SIGTERM before SIGKILL"),
        OpaqueFunction(function=check_config),
        Node(package="drill_rig", executable="recorder", name="recorder",
             namespace=namespace, arguments=["--output", bag],
             parameters=[{"use_sim_time": simulated}], remappings=RIG_REMAPS,
             condition=IfCondition(recording), on_exit=required, output="screen"),
        Node(package="drill_rig", executable="filter", name="filter", namespace=namespace,
             parameters=[{"use_sim_time": simulated}], remappings=RIG_REMAPS,
             on_exit=required, output="screen"),
        Node(package="drill_rig", executable="controller", name="controller",
             namespace=namespace,
             parameters=[os.path.join(share, "config", "controllers.yaml"),
                         {"controller": controller, "rate": LaunchConfiguration("rate"),
                          "use_sim_time": simulated}],
             remappings=RIG_REMAPS, condition=IfCondition(controlled), on_exit=required,
             output="screen"),
        Node(package="drill_rig", executable="plant", name="plant", namespace=namespace,
             parameters=[ConfigFile(config),
                         {"sim_time": simulated, "lockstep": lockstep,
                          "rate": LaunchConfiguration("rate"),
                          "real_time_factor": LaunchConfiguration("real_time_factor"),
                          "wait_for_subscribers": gate}],
             remappings=RIG_REMAPS, on_exit=required, output="screen"),
    ])

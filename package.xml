<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>drill_rig</name>
  <version>0.1.0</version>
  <description>
    ROS 2 node suite and analysis toolkit for the TU Eindhoven drill-string test rig
    (Mihajlovic, 2005): a simulated plant with exact stick-slip, sensors, and tools for
    equilibria, limit cycles and parameter estimation.
  </description>
  <maintainer email="drill-rig@example.invalid">drill-rig maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosbags (bag reading/writing, MCAP) has no rosdep key: it is pip-only and is
       installed from setup.py's install_requires by scripts/setup. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>essg_sim_bridge</name>
  <version>0.1.0</version>
  <description>Embedded simulator on the iTHOR layouts (Open3D ray casting), the AI2-THOR adapter and the sim_bridge node.</description>
  <maintainer email="essg@example.org">ESSG developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>essg_interfaces</exec_depend>
  <exec_depend>essg_common</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>essg_graph</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <!-- the rosdep rule installs open3d with pip; docker/Dockerfile skips it for the pinned open3d-cpu -->
  <exec_depend>python3-open3d-pip</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- the scene metadata comes from the procthor wheel, installed without its dependencies (no rosdep key); ai2thor is optional -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

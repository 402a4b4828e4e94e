<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>essg_graph</name>
  <version>0.1.0</version>
  <description>The global scene graph: fusion of local graphs (paper section 4), metrics, and the global_graph node.</description>
  <maintainer email="essg@example.org">ESSG developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>essg_interfaces</exec_depend>
  <exec_depend>essg_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-networkx</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- caption_metrics (evaluation only, not the captioner node) needs sacrebleu: pinned in
       requirements/base.txt; no rosdep key is known for it -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

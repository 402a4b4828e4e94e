<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>essg_common</name>
  <version>0.1.0</version>
  <description>Plumbing every ESSG package shares: typed parameters declared from dataclasses, QoS profiles, share paths, atomic file writes, the error base, a node's main().</description>
  <maintainer email="essg@example.org">ESSG developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-onnxruntime-pip</exec_depend>
  <!-- onnxruntime: the sessions of our ONNX exports (onnx_models.py); onnx only writes their metadata
       at export time, beside torch (requirements/base.txt) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

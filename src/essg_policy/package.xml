<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>essg_policy</name>
  <version>0.1.0</version>
  <description>The exploration policy (paper section 5): models, expert, imitation and reinforcement learning, baselines, the policy node.</description>
  <maintainer email="essg@example.org">ESSG developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>essg_interfaces</exec_depend>
  <exec_depend>essg_common</exec_depend>
  <exec_depend>essg_graph</exec_depend>
  <exec_depend>essg_sim_bridge</exec_depend>
  <exec_depend>essg_perception</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- torch (and torchvision): no rosdep key resolves on Ubuntu 24.04 (python3-torch has no noble package);
       pip, pinned: requirements/base.txt here, docker/requirements-torch.txt in the image -->
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

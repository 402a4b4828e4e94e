<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>essg_perception</name>
  <version>0.1.0</version>
  <description>Detectors, RGB-D back-projection and the local scene graph predictor; the perception node.</description>
  <maintainer email="essg@example.org">ESSG developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>essg_interfaces</exec_depend>
  <exec_depend>essg_common</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>essg_graph</exec_depend>
  <!-- the detector's training data and walks render the embedded simulator -->
  <exec_depend>essg_sim_bridge</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-onnxruntime-pip</exec_depend>
  <!-- torch (and torchvision): no rosdep key resolves on Ubuntu 24.04 (python3-torch has no noble package);
       pip, pinned: requirements/base.txt here, docker/requirements-torch.txt in the image.
       onnxruntime (the learned detector's default runtime) is declared by its pip rosdep key above; the image
       skips that key and pins it in docker/requirements-pip.txt instead -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

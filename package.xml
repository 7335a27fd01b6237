<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>siamsa_ros</name>
  <!-- The version is written in siamsa_core/_version.py; setup.py reads it, and
       test/siamsa_ros/test_packaging.py checks that this line agrees. -->
  <version>0.1.0</version>
  <description>SiamSA visual object tracker (IROS 2022 / TII 2022) for UAM approaching: the siamsa_core engine and its ROS 2 node.</description>
  <maintainer email="siamsa-ros@example.org">SiamSA ROS maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS 2 packages the node, the controller and the bag tools import. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- Python packages with rosdep keys (apt on Ubuntu 24.04). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- the browser console (siamsa_ros/console) -->
  <exec_depend>python3-aiohttp</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- pip-only (no rosdep key on Ubuntu 24.04; install them into the workspace's venv, README
       "ROS 2 Jazzy workspace"):
       onnxruntime  the node's default backend without torch (the bundled ONNX graphs); required
       torch        optional: the torch backend, checkpoints, export, training (CPU build from
                    https://download.pytorch.org/whl/cpu; setup.py extra 'torch')
       onnx         optional: siamsa export / int8 quantisation
       openvino     optional: backend openvino
       rosbags      optional: siamsa bag tools
       scikit-image optional: the simulator's photo textures (python3-skimage works too) -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-yaml</test_depend>
  <test_depend>python3-skimage</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>store_rig</name>
  <version>0.1.0</version>
  <description>
    Nodes of the store_rig emulator: gust generator, store plant, sensor emulator,
    recorder, player, online identifier, limit-cycle detector and campaign runner.
  </description>
  <maintainer email="store-rig@example.com">store_rig maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages imported by store_rig/ and launch/ (tests/test_package_xml.py keeps
       this list equal to the imports) -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>store_rig_msgs</exec_depend>

  <!-- Python libraries by their rosdep keys (rosdistro rosdep/python.yaml);
       mcap-ros2-support and python3-rosbags-pip are pip keys, mcap-ros2-support brings
       the mcap library with it, and mcap zstandard -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <!-- pip-only (no rosdep key), optional: pip install -r requirements-pip-only.txt
       distributed: store-rig sweep on a Dask cluster (its scheduler option)
       pysindy: the sparse-regression baseline of store-rig diagnose
       foxglove: the live view's Foxglove WebSocket server (foxglove-sdk; store-rig launch live) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypelocation="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fad</name>
  <version>0.1.0</version>
  <description>A human arm with reflex delays driving a force augmenting device (Gadi et al. 2017), simulated as a node graph, recorded and analysed. Installed with pip (pyproject.toml), not colcon: this file and the ament index entry let `ros2 run fad NODE` and `ros2 pkg` find it.</description>
  <maintainer email="fad-developers@invalid">fad developers</maintainer>
  <license>unspecified</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>herding_control</name>
  <version>0.1.0</version>
  <description>Dog controllers for non-cooperative herding (Mohanty, Grover, Liu, Sycara): the ROS-free core (sheep dynamics, barrier constraints, centralized QP, one-dog-per-sheep and distributed dual subgradient) and the dog and unicycle bridge nodes.</description>
  <maintainer email="herding@example.org">Herding stack maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>herding_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- proxsuite: `pip install proxsuite` (rosdep key python3-proxsuite-pip where defined). -->
  <exec_depend>python3-proxsuite-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>herding_ros</name>
  <version>0.1.0</version>
  <description>The ROS wiring every node of the herding stack stands on, the dog side (herding_control) and the sim side (herding_sim) alike: every topic's name and QoS, parameter tables and their declaration, the stack's messages as CDR bytes, mocap frames, the lean executor, a node process's runtime, and who writes what. No executables; the mathematics is herding_core's.</description>
  <maintainer email="herding@example.org">Herding stack maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>herding_msgs</exec_depend>
  <exec_depend>herding_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>herding_control</name>
  <version>0.1.0</version>
  <description>The dog side of non-cooperative herding (Mohanty, Grover, Liu, Sycara): the dog node (each dog's controller, approach 2's multipliers over /herding/dual), the unicycle bridge (Khepera IV wheel commands), compose (several in one process), and their wire code (QoS, topics, parameters, CDR, the executor). The mathematics is herding_core's.</description>
  <maintainer email="herding@example.org">Herding stack maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>herding_msgs</exec_depend>
  <exec_depend>herding_core</exec_depend>
  <exec_depend>herding_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

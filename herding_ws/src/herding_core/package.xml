<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>herding_core</name>
  <version>0.1.0</version>
  <description>The ROS-free core of non-cooperative herding (Mohanty, Grover, Liu, Sycara): the sheep's Boids model (eq. 1), the second-order barrier rows, the QP, the three controllers (eq. 12, approach 1, Algorithm 1), assignment, the robust and predictive guards, the unicycle map, scenarios and their library, and the in-process world and engine with the run summary. Plain numpy and proxsuite: it installs with pip and needs no ROS.</description>
  <maintainer email="herding@example.org">Herding stack maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <!-- No ROS dependency: pip install herding_ws/src/herding_core works without ROS. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- proxsuite: `pip install proxsuite` (rosdep key python3-proxsuite-pip where defined). -->
  <exec_depend>python3-proxsuite-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-scipy</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

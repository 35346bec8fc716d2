<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>herding_sim</name>
  <version>0.1.0</version>
  <description>The sim side of the herding stack: a sheep simulator that stands in for Vicon, sheep behaviour for real sheep robots, the monitor (breach check, metrics, markers, recording, live view), the nominal player, and the launcher and `herd` command. The world and the in-process engine are herding_core's.</description>
  <maintainer email="herding@example.org">Herding stack maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>herding_msgs</exec_depend>
  <exec_depend>herding_core</exec_depend>
  <exec_depend>herding_ros</exec_depend>
  <exec_depend>herding_control</exec_depend>  <!-- the launcher starts its executables -->
  <exec_depend>ament_index_python</exec_depend>
  <!-- bag.py reads .msg files with rosidl's parser (rosidl_adapter.parser). -->
  <exec_depend>rosidl_adapter</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- Bags without rosbag2: `pip install mcap mcap-ros2-support`. -->
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-mcap-ros2-support-pip</exec_depend>
  <!-- The live view (the monitor parameter live_port): `pip install foxglove-sdk`. -->
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

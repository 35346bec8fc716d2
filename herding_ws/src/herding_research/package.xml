<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>herding_research</name>
  <version>0.1.0</version>
  <description>Research tooling of the herding stack, apart from the product: seeded sweeps (herd sweep), the winnability bound and witness search (herd winnable), the renderer of docs/RESULTS.md (scripts/results) and the benchmarks (scripts/bench). No node or robot process imports it; leave it out of a robot's build (colcon build --packages-skip herding_research).</description>
  <maintainer email="herding@example.org">Herding stack maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>herding_core</exec_depend>
  <exec_depend>herding_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>
  <exec_depend>python3-bokeh-pip</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rlt_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the RTHT-RLT graph: case files, launch file, offline and multi-process runners, the rlt command.</description>
  <maintainer email="maintainers@rtht-rlt.org">RTHT-RLT maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rlt_msgs</exec_depend>
  <exec_depend>rlt_common</exec_depend>
  <exec_depend>rlt_numerical</exec_depend>
  <exec_depend>rlt_restart_module</exec_depend>
  <exec_depend>rlt_actuator_sim</exec_depend>
  <exec_depend>rlt_analysis</exec_depend>
  <exec_depend>rlt_recorder</exec_depend>
  <exec_depend>rlt_dashboard</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

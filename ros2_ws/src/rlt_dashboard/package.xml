<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rlt_dashboard</name>
  <version>0.1.0</version>
  <description>Live dashboard of the RTHT-RLT graph: a node that serves a web page (progress, this cycle's loops, the force history, repeatability and tracking, real-time figures, health, the operator stop), and the same views of a recorded bag. Ships uPlot 1.6.32 (MIT, web/vendor/uplot/LICENSE).</description>
  <maintainer email="maintainers@rtht-rlt.org">RTHT-RLT maintainers</maintainer>
  <license>Apache-2.0</license>
  <license file="web/vendor/uplot/LICENSE">MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rlt_msgs</exec_depend>
  <exec_depend>rlt_common</exec_depend>
  <exec_depend>rlt_analysis</exec_depend>
  <exec_depend>rlt_recorder</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-aiohttp</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

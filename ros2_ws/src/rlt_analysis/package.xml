<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rlt_analysis</name>
  <version>0.1.0</version>
  <description>Post-test analysis of RTHT-RLT runs from their bags: metrics, figures, HTML report, the pure-numerical reference.</description>
  <maintainer email="maintainers@rtht-rlt.org">RTHT-RLT maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rlt_numerical</exec_depend>
  <exec_depend>rlt_actuator_sim</exec_depend>
  <exec_depend>rlt_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rlt_numerical</name>
  <version>0.1.0</version>
  <description>Numerical substructure of the RTHT-RLT graph: SDOF frame, explicit central difference, ground motions.</description>
  <maintainer email="maintainers@rtht-rlt.org">RTHT-RLT maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rlt_msgs</exec_depend>
  <exec_depend>rlt_common</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

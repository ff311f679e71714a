cmake_minimum_required(VERSION 3.8)
project(rlt_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/LoadingTarget.msg"
  "msg/SetpointBlock.msg"
  "msg/MeasurementBlock.msg"
  "msg/RestoringForce.msg"
  "msg/NumericalState.msg"
  "msg/TestStatus.msg"
  "msg/PublicationCount.msg"
  "msg/RecordProgress.msg"
  "msg/Heartbeat.msg"
  "srv/Command.srv"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

cmake_minimum_required(VERSION 3.16)
project(wheelchair_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/MarkerFrame.msg"
  "msg/SagittalFrame.msg"
  "msg/SegmentEnergies.msg"
  "msg/StrokeEvent.msg"
  "msg/StrokeParameters.msg"
  "msg/LedgerEntry.msg"
  "msg/StrokePhase.msg"
  "msg/StrokeSolution.msg"
  "msg/CycleSummary.msg"
  "msg/CycleSolution.msg"
  "msg/SearchAxis.msg"
  "msg/StreamProgress.msg"
  "srv/SolveStroke.srv"
  "srv/SolveLastCycle.srv"
  "action/SearchMotionSpace.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

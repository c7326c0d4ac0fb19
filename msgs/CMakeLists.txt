cmake_minimum_required(VERSION 3.8)
project(formation_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AgentState.msg"
  "msg/AgentStates.msg"
  "msg/GradientTerm.msg"
  "msg/GradientTerms.msg"
  "msg/NodeStatus.msg"
  "msg/SafetyAction.msg"
  "msg/SafetyReport.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

cmake_minimum_required(VERSION 3.8)
project(wmm_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TouchSensorRaw.msg"
  "msg/TrackingError.msg"
  "msg/PlatformError.msg"
  "msg/WheelEncoders.msg"
  "msg/WheelTorqueCommand.msg"
  "msg/JointVelocityCommand.msg"
  "msg/WeldCommand.msg"
  "msg/WeldState.msg"
  "msg/PlatformMotion.msg"
  "msg/CycleCommand.msg"
  "msg/WeldRecordInfo.msg"
  "action/Weld.action"
  DEPENDENCIES std_msgs builtin_interfaces action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

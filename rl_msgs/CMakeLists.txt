cmake_minimum_required(VERSION 3.16)
project(rl_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/RLAction.msg"
  "msg/RLStateReward.msg"
  "msg/RLEnvDescription.msg"
  "msg/RLEnvSeedExperience.msg"
  "msg/RLExperimentInfo.msg"
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

cmake_minimum_required(VERSION 3.16)
project(essg_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/RGBDFrame.msg"
  "msg/Detection.msg"
  "msg/DetectionArray.msg"
  "msg/ObjectNode.msg"
  "msg/Relation.msg"
  "msg/DepthView.msg"
  "msg/GraphStats.msg"
  "msg/SceneGraph.msg"
  "msg/NodeOperation.msg"
  "msg/EdgeOperation.msg"
  "msg/SceneGraphUpdate.msg"
  "msg/NavAction.msg"
  "msg/EpisodeStatus.msg"
  "msg/Room.msg"
  "msg/RoomArray.msg"
  "srv/GetGraph.srv"
  "srv/ResetEpisode.srv"
  "srv/SaveGraph.srv"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

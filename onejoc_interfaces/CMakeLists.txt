cmake_minimum_required(VERSION 3.8)
project(onejoc_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)

# ONEJOC_PYTHON_ONLY (scripts/setup.sh sets it; a colcon build of a ROS install does not): rclpy uses the C
# message code and its C type supports only (introspection and Fast DDS, behind rosidl_typesupport_c's
# dispatch). rosidl_default_generators also registers the C++ message code and the three C++ type
# supports, which only C++ nodes would use and which are about half the compile: they are taken out of
# the generators rosidl_generate_interfaces runs.
option(ONEJOC_PYTHON_ONLY "generate the C and Python code only, no C++ message code or type supports" OFF)
if(ONEJOC_PYTHON_ONLY)
  list(FILTER AMENT_EXTENSIONS_rosidl_generate_idl_interfaces EXCLUDE REGEX
       "^rosidl_(generator|typesupport|typesupport_fastrtps|typesupport_introspection)_cpp:")
endif()
message(STATUS "onejoc_interfaces generators: ${AMENT_EXTENSIONS_rosidl_generate_idl_interfaces}")

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PartDescription.msg"
  "msg/PartPose.msg"
  "msg/FenceMotion.msg"
  "msg/Primitive.msg"
  "msg/Plan.msg"
  "msg/FenceCommand.msg"
  "srv/SpawnPart.srv"
  "action/PlanFeed.action"
  "action/PlanSensorless.action"
  "action/ExecuteFeed.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

cmake_minimum_required(VERSION 3.16)
project(store_rig_msgs C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

# Every .msg in msg/, sorted so the generated code does not depend on directory order.
file(GLOB _msg_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg")
list(SORT _msg_files)
if(NOT _msg_files)
  message(FATAL_ERROR "store_rig_msgs: no .msg files found in ${CMAKE_CURRENT_SOURCE_DIR}/msg")
endif()

rosidl_generate_interfaces(${PROJECT_NAME}
  ${_msg_files}
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

cmake_minimum_required(VERSION 3.16)
project(gmd_ros)

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(action_msgs REQUIRED)

# rosidl generates the Python package `gmd_ros` (gmd_ros.msg / .srv / .action).
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Keyframe.msg"
  "msg/MotionPlan.msg"
  "srv/GenerateMotion.srv"
  "action/GenerateMotion.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs nav_msgs trajectory_msgs action_msgs
)

# The hand-written modules go *into* the generated package. This rule comes after
# rosidl_generate_interfaces so that our __init__.py (which extends __path__) wins;
# ament_python_install_package(gmd_ros) would collide with the generated package.
# REALPATH: the setup script configures from a staging tree of symlinks (see scripts/setup.sh).
get_filename_component(GMD_SRC "${CMAKE_CURRENT_SOURCE_DIR}/gmd_ros" REALPATH)
get_filename_component(GMD_TOP "${GMD_SRC}" DIRECTORY)
ament_get_python_install_dir(GMD_PYTHON_INSTALL_DIR)
install(DIRECTORY "${GMD_SRC}/"
  DESTINATION "${GMD_PYTHON_INSTALL_DIR}/gmd_ros"
  PATTERN "__pycache__" EXCLUDE
  PATTERN "*.pyc" EXCLUDE)

# Executables for `ros2 run gmd_ros ...` and launch_ros.
install(PROGRAMS "${GMD_TOP}/scripts/gmd_planner" "${GMD_TOP}/scripts/map_publisher"
  DESTINATION lib/${PROJECT_NAME})

install(DIRECTORY "${GMD_TOP}/launch" "${GMD_TOP}/config" "${GMD_TOP}/models" "${GMD_TOP}/maps"
  DESTINATION share/${PROJECT_NAME})

ament_export_dependencies(rosidl_default_runtime)
ament_package()

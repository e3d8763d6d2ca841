"""Bring up the gmd_ros planner: `ros2 launch gmd_ros bringup.launch.py [map:=/path/map.yaml] [rviz:=true]`."""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    share = get_package_share_directory("gmd_ros")
    params = LaunchConfiguration("params_file")
    map_yaml = LaunchConfiguration("map")
    # string parameters stay strings (launch_ros would YAML-parse e.g. "123" or "true" into int/bool)
    as_str = lambda sub: ParameterValue(sub, value_type=str)  # noqa: E731
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "gmd.yaml"),
                              description="gmd_planner parameters"),
        DeclareLaunchArgument("trajectory_model", default_value="",
                              description="trajectory model checkpoint ('' = embedded default)"),
        DeclareLaunchArgument("motion_model", default_value="",
                              description="motion model checkpoint ('' = embedded default)"),
        DeclareLaunchArgument("map", default_value="",
                              description="map_server .yaml to publish on /map ('' = none: use your map_server)"),
        DeclareLaunchArgument("rviz", default_value="false", description="start rviz2 with config/gmd.rviz"),
        Node(package="gmd_ros", executable="gmd_planner", name="gmd_planner", output="screen",
             parameters=[params, {"trajectory_model": as_str(LaunchConfiguration("trajectory_model")),
                                  "motion_model": as_str(LaunchConfiguration("motion_model"))}]),
        Node(package="gmd_ros", executable="map_publisher", name="map_server", output="screen",
             parameters=[{"yaml_filename": as_str(map_yaml)}],
             condition=IfCondition(PythonExpression(["'", map_yaml, "' != ''"]))),
        Node(package="rviz2", executable="rviz2", name="rviz2", output="screen",
             arguments=["-d", os.path.join(share, "config", "gmd.rviz")],
             condition=IfCondition(LaunchConfiguration("rviz"))),
    ])

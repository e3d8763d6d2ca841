"""Bring up the gmd_ros planner: `ros2 launch gmd_ros bringup.launch.py [map:=/path/map.yaml] [rviz:=true]`.

Lifecycle: the whole launch shuts down when gmd_planner (or the map publisher) exits, e.g. on a bad
checkpoint or parameter. With rviz:=true, rviz2 is looked up before anything starts, so a machine
without rviz2 stops the launch with a clear error instead of leaving the other nodes running.
"""
import os

from ament_index_python.packages import PackageNotFoundError, get_package_prefix, get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def _require_rviz(context):
    if LaunchConfiguration("rviz").perform(context).lower() not in ("true", "1", "yes"):
        return []
    try:
        get_package_prefix("rviz2")
    except PackageNotFoundError:
        raise RuntimeError("rviz:=true, but the rviz2 package is not installed (install it or use rviz:=false)") \
            from None
    return []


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
        OpaqueFunction(function=_require_rviz),  # before any process starts
        Node(package="gmd_ros", executable="gmd_planner", name="gmd_planner", output="screen",
             parameters=[params, {"trajectory_model": as_str(LaunchConfiguration("trajectory_model")),
                                  "motion_model": as_str(LaunchConfiguration("motion_model"))}],
             on_exit=Shutdown(reason="gmd_planner exited")),
        Node(package="gmd_ros", executable="map_publisher", name="map_server", output="screen",
             parameters=[{"yaml_filename": as_str(map_yaml)}],
             condition=IfCondition(PythonExpression(["'", map_yaml, "' != ''"])),
             on_exit=Shutdown(reason="map_server exited")),
        Node(package="rviz2", executable="rviz2", name="rviz2", output="screen",
             arguments=["-d", os.path.join(share, "config", "gmd.rviz")],
             condition=IfCondition(LaunchConfiguration("rviz"))),
    ])

"""Bring up the gmd_ros planner: `ros2 launch gmd_ros bringup.launch.py [map:=/path/map.yaml] [rviz:=true]`.

Lifecycle: the whole launch shuts down when gmd_planner (or the map publisher) exits; when it exits
with a non-zero code (a failed start: a bad checkpoint, parameter or params file) the launch exits
non-zero too (`ros2 launch` returns 1 when an action or event handler raises, 0 after a plain
Shutdown). With rviz:=true, rviz2 is looked up before anything starts, so a machine without rviz2
stops the launch with a clear error instead of leaving the other nodes running.
"""
import os


def required_exited(name: str):
    """The ``on_exit`` of a process the launch needs: a Shutdown, or for a non-zero exit code an
    error, which shuts the launch down with exit code 1."""
    def on_exit(event, _context):
        if event.returncode != 0:
            raise RuntimeError(f"{name} exited with code {event.returncode}")
        from launch.actions import Shutdown

        return [Shutdown(reason=f"{name} exited")]
    return on_exit


def _require_rviz(context):
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    from launch.substitutions import LaunchConfiguration

    if LaunchConfiguration("rviz").perform(context).lower() not in ("true", "1", "yes"):
        return []
    try:
        get_package_prefix("rviz2")
    except PackageNotFoundError:
        raise RuntimeError("rviz:=true, but the rviz2 package is not installed (install it or use rviz:=false)") \
            from None
    return []


def generate_launch_description():
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.conditions import IfCondition
    from launch.substitutions import LaunchConfiguration, PythonExpression
    from launch_ros.actions import Node
    from launch_ros.parameter_descriptions import ParameterValue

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
             on_exit=required_exited("gmd_planner")),
        Node(package="gmd_ros", executable="map_publisher", name="map_server", output="screen",
             parameters=[{"yaml_filename": as_str(map_yaml)}],
             condition=IfCondition(PythonExpression(["'", map_yaml, "' != ''"])),
             on_exit=required_exited("map_server")),
        Node(package="rviz2", executable="rviz2", name="rviz2", output="screen",
             arguments=["-d", os.path.join(share, "config", "gmd.rviz")],
             condition=IfCondition(LaunchConfiguration("rviz"))),
    ])

"""A small stand-in for nav2_map_server (not installable here): loads a map_server .yaml/.pgm map
and publishes it once on ``map`` as nav_msgs/OccupancyGrid, reliable + transient local, like
map_server does. Parameters: ``yaml_filename`` (required), ``frame_id`` (default "map").
"""
from __future__ import annotations

import rclpy
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from gmd_ros.maps import load_map
from gmd_ros.ros.convert import grid_to_msg
from gmd_ros.ros.node import LATCHED


class MapPublisher(Node):
    def __init__(self, **kwargs):
        super().__init__("map_server", **kwargs)
        path = self.declare_parameter("yaml_filename", "").value
        frame = self.declare_parameter("frame_id", "map").value
        if not path:
            raise ValueError("map_publisher: parameter 'yaml_filename' is empty")
        grid = load_map(path)
        grid.frame_id = frame
        self.msg = grid_to_msg(grid, self.get_clock().now().to_msg())
        self.pub = self.create_publisher(OccupancyGridMsg, "map", LATCHED)
        self.pub.publish(self.msg)
        self.get_logger().info(f"published {path}: {grid.width}x{grid.height} cells at {grid.resolution:.4g} m")


def main(args=None) -> int:
    rclpy.init(args=args)
    try:
        node = MapPublisher()
    except Exception as exc:
        rclpy.logging.get_logger("map_server").fatal(f"failed to start: {exc}")
        rclpy.try_shutdown()
        return 1
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0

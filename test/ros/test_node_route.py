"""Over rclpy: a failed plan is never published as a plan."""
from __future__ import annotations

import time

import numpy as np
import pytest
from harness import NodeHarness, grid_msg, node_planner, walk_request

pytestmark = pytest.mark.ros


def test_failed_request_publishes_nothing_on_path(ros_context):
    from nav_msgs.msg import Path

    from gmd_ros.ros.outputs import LATCHED

    a = np.zeros((80, 80), np.int8)   # 8 x 8 m at 0.1 m, origin (-4, -4)
    a[:, 50:52] = 100                 # a wall across the map at x = 1: the right part is walled off
    h = NodeHarness(ros_context, node_planner(), {"require_map": True, "playback": False})
    try:
        paths = []
        h.client.create_subscription(Path, "gmd/path", paths.append, LATCHED)
        h.client.create_publisher(type(grid_msg(a)), "map", LATCHED).publish(grid_msg(a))
        assert h.wait_for(lambda: h.node._sdf is not None), "the node never converted the map"
        resp = h.call(walk_request(goal=(2.5, 0.0), start=(-2.0, 0.0)))
        assert resp.error_code == 8 and "the goal (2.50, 0.00)" in resp.error_msg  # NO_VALID_PLAN, naming it
        assert len(resp.plan.path.poses) == 0                                   # no trajectory in the answer
        time.sleep(1.0)
        assert paths == []                                                      # nothing on gmd/path
    finally:
        h.close()

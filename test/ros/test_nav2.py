"""The node's Nav2 entry point: ComputePathToPose served where nav2_msgs is installed.  nav2_msgs has
no PyPI wheel, so here the action's types are stand-ins with its fields and constants (both the
releases whose result has ``error_msg`` and those without, harness.Nav2Result); the handler runs in
the real node."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from harness import Nav2Result, Nav2ResultWithMessage, NodeHarness, action_server_ready, node_planner, path_xy, pose

pytestmark = pytest.mark.ros


class _Goal:
    def __init__(self, goal, start=None, planner_id=""):
        self.goal, self.planner_id = goal, planner_id
        self.use_start, self.start = start is not None, start if start is not None else pose(0, 0)


class _Handle:
    def __init__(self, request):
        self.request, self.outcome = request, None

    def succeed(self):
        self.outcome = "succeeded"

    def abort(self):
        self.outcome = "aborted"


@pytest.mark.skipif(importlib.util.find_spec("nav2_msgs") is not None, reason="nav2_msgs installed here")
def test_without_nav2_msgs_the_action_is_not_served(ros_context):
    h = NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": False})
    try:
        from rclpy.action import get_action_names_and_types

        assert h.node._nav2.server is None
        assert h.wait_for(lambda: any(n.endswith("plan_motion") for n, _ in get_action_names_and_types(h.node)), 10.0)
        assert not any(n.endswith("compute_path_to_pose") for n, _ in get_action_names_and_types(h.node))
    finally:
        h.close()


@pytest.mark.parametrize("result_type", [Nav2Result, Nav2ResultWithMessage])
def test_compute_path_to_pose_plans_to_the_goal_and_maps_the_errors(ros_context, result_type):
    h = NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": False})
    try:
        h.node._nav2.action_type = type("ComputePathToPose", (), {"Result": result_type})
        handle = _Handle(_Goal(pose(1.5, 0.5, 0.3), start=pose(-0.5, 0.0)))
        res = h.node._nav2.execute(handle)
        assert handle.outcome == "succeeded" and res.error_code == result_type.NONE
        xy = path_xy(res.path)
        assert np.allclose(xy[0], [-0.5, 0.0], atol=1e-4) and np.linalg.norm(xy[-1] - [1.5, 0.5]) < 0.2
        assert res.planning_time.sec + res.planning_time.nanosec > 0
        bad = _Handle(_Goal(pose(1.5, 0.5), start=pose(0.0, 0.0, frame="nowhere")))
        res = h.node._nav2.execute(bad)
        assert bad.outcome == "aborted" and res.error_code == result_type.UNKNOWN
        other = _Handle(_Goal(pose(1.5, 0.5), planner_id="GridBased"))
        res = h.node._nav2.execute(other)
        assert other.outcome == "aborted"
        if hasattr(res, "error_msg"):
            assert "planner_id 'GridBased'" in res.error_msg
    finally:
        h.close()


@pytest.mark.skipif(importlib.util.find_spec("nav2_msgs") is None, reason="nav2_msgs is not installed (no PyPI wheel)")
def test_a_nav2_client_gets_a_path_from_compute_path_to_pose(ros_context):
    from nav2_msgs.action import ComputePathToPose
    from rclpy.action import ActionClient

    h = NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": False})
    try:
        assert h.node._nav2.server is not None
        client = ActionClient(h.client, ComputePathToPose, "compute_path_to_pose")
        assert action_server_ready(client, 10.0)
        for goal, start, planner_id, ok in ((pose(1.5, 0.5), pose(-0.5, 0.0), "", True),
                                            (pose(1.5, 0.5), None, "GridBased", False)):
            g = ComputePathToPose.Goal(goal=goal, planner_id=planner_id, use_start=start is not None)
            if start is not None:
                g.start = start
            sent = client.send_goal_async(g)
            assert h.wait_for(sent.done, 30.0)
            got = sent.result().get_result_async()
            assert h.wait_for(got.done, 60.0)
            res = got.result().result
            if ok:
                xy = path_xy(res.path)
                assert res.error_code == ComputePathToPose.Result.NONE and np.linalg.norm(xy[-1] - [1.5, 0.5]) < 0.2
            else:
                assert res.error_code == ComputePathToPose.Result.UNKNOWN
                if hasattr(res, "error_msg"):
                    assert "planner_id" in res.error_msg
    finally:
        h.close()

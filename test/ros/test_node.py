"""The gmd_planner node over real rclpy, with tiny random models (plumbing, not motion quality)."""
from __future__ import annotations

import math
import os
import threading

import numpy as np
import pytest
from harness import NodeHarness, action_goal, action_server_ready, box_map, grid_msg, node_planner, pose, walk_request

from gmd_ros.planning.settings import fixed_steps

pytestmark = pytest.mark.ros


@pytest.fixture
def served(ros_context):
    h = NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": False})
    yield h
    h.close()


def test_map_and_goal_pose_publish_path_and_joints(ros_context):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import OccupancyGrid, Path
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from gmd_ros.ros.outputs import LATCHED

    h = NodeHarness(ros_context, node_planner(), {"require_map": True, "playback": False,
                                              "start_x": -1.0, "start_y": -1.0})
    try:
        got = {}
        h.client.create_subscription(Path, "gmd/path", lambda m: got.setdefault("path", m), LATCHED)
        h.client.create_subscription(MultiDOFJointTrajectory, "gmd/joints", lambda m: got.setdefault("joints", m),
                                     LATCHED)
        h.client.create_subscription(OccupancyGrid, "gmd/sdf", lambda m: got.setdefault("sdf", m), LATCHED)
        map_pub = h.client.create_publisher(OccupancyGrid, "map", LATCHED)
        map_pub.publish(grid_msg(box_map()))
        assert h.wait_for(lambda: h.node._sdf is not None), "the node never converted the map"
        assert h.wait_for(lambda: "sdf" in got), "no SDF grid published"
        goal_pub = h.client.create_publisher(PoseStamped, "goal_pose", 10)
        assert h.wait_for(lambda: goal_pub.get_subscription_count() > 0)
        goal_pub.publish(pose(0.5, -1.0, 0.3))
        assert h.wait_for(lambda: "path" in got and "joints" in got, 60.0), "no plan published for goal_pose"
        path, joints = got["path"], got["joints"]
        frames = int(round(6.0 * 20))  # default_duration
        assert path.header.frame_id == "map" and len(path.poses) == frames
        first = path.poses[0].pose.position
        assert (round(first.x, 3), round(first.y, 3)) == (-1.0, -1.0)  # the start parameter
        dt = (path.poses[1].header.stamp.nanosec - path.poses[0].header.stamp.nanosec) % 1_000_000_000
        assert dt == 50_000_000  # 20 Hz
        assert len(joints.joint_names) == 22 and joints.joint_names[0] == "pelvis"
        assert len(joints.points) == frames and len(joints.points[0].transforms) == 22
        q = joints.points[0].transforms[0].rotation
        assert math.isclose(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2, 1.0, rel_tol=1e-4)
        # the next plan starts where this one ended
        end = path.poses[-1].pose.position
        assert h.node._start.x == pytest.approx(end.x, abs=1e-6)
    finally:
        h.close()


def test_generate_motion_with_keyframes_succeeds(served):
    res = served.call(walk_request(goal=(1.5, 0.5), keyframes=[(2.0, 0.8, 0.2)]))
    assert res.success, res.error_msg
    assert res.error_code == 0
    plan = res.plan
    assert len(plan.path.poses) == 80 and len(plan.joints.points) == 80
    assert plan.goal_error >= 0.0 and plan.text == "a person walks"
    assert plan.planning_time.sec > 0 or plan.planning_time.nanosec > 0
    assert len(plan.cost_names) == len(plan.cost_values) > 0
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in plan.path.poses])
    assert np.all(np.isfinite(xy)) and np.allclose(xy[0], [0.0, 0.0], atol=1e-3)


def test_response_says_a_far_goal_overruled_a_stand_text(served):
    res = served.call(walk_request(goal=(5.0, 0.0), text="a person stands still"))
    assert res.success, res.error_msg
    assert "the text asks to stay in place, overruled by the goal 5.00 m away" in res.error_msg
    assert len(res.plan.path.poses) > 0  # the plan itself is delivered as for any goal request
    res = served.call(walk_request(goal=(5.0, 0.0), text="a person walks"))
    assert res.success and "overruled" not in res.error_msg


def test_malformed_requests_get_codes_and_node_keeps_serving(served):
    from gmd_ros.types import Status

    bad = walk_request()
    bad.goal.pose.position.x = float("nan")
    res = served.call(bad)
    assert (res.success, res.error_code) == (False, Status.INVALID_REQUEST)
    assert "goal" in res.error_msg and "finite" in res.error_msg

    bad = walk_request()
    bad.goal.pose.orientation.z = bad.goal.pose.orientation.w = 0.0  # zero quaternion
    assert served.call(bad).error_code == Status.INVALID_REQUEST

    bad = walk_request(keyframes=[(3.0, 1.0, 0.0), (1.0, 0.5, 0.0)])  # out of order
    res = served.call(bad)
    assert res.error_code == Status.INVALID_REQUEST and "order" in res.error_msg

    bad = walk_request()
    bad.goal.header.frame_id = "odom"  # no transform known
    res = served.call(bad)
    assert res.error_code == Status.INVALID_REQUEST and "odom" in res.error_msg

    bad = walk_request(duration=-1.0)
    assert served.call(bad).error_code == Status.INVALID_REQUEST

    res = served.call(walk_request())
    assert res.success, res.error_msg


def test_no_map_is_an_error_when_a_map_is_required(ros_context):
    from gmd_ros.types import Status

    h = NodeHarness(ros_context, node_planner(), {"require_map": True, "playback": False})
    try:
        res = h.call(walk_request())
        assert (res.success, res.error_code) == (False, Status.NO_MAP)
        assert "no map" in res.error_msg
    finally:
        h.close()


def test_action_reports_progress_and_can_be_cancelled(ros_context):
    from rclpy.action import ActionClient

    from gmd_ros.action import GenerateMotion as GenerateMotionAction
    from gmd_ros.types import Status

    h = NodeHarness(ros_context, node_planner(fixed_steps(40, 40)), {"require_map": False, "playback": False})
    try:
        client = ActionClient(h.client, GenerateMotionAction, "plan_motion")
        assert action_server_ready(client, 10.0)

        # 1. runs to the end with feedback
        feedback, stages = [], []
        fut = client.send_goal_async(action_goal(walk_request()), feedback_callback=lambda m: (
            feedback.append(m.feedback.progress), stages.append(m.feedback.stage)))
        assert h.wait_for(fut.done, 10.0)
        handle = fut.result()
        assert handle.accepted
        res_fut = handle.get_result_async()
        assert h.wait_for(res_fut.done, 120.0)
        result = res_fut.result().result
        assert result.success, result.error_msg
        assert feedback and max(feedback) == pytest.approx(1.0, abs=0.05)
        assert all(b >= a - 1e-6 for a, b in zip(feedback, feedback[1:]))  # monotone
        # each feedback names its stage: 40 trajectory steps, then 40 motion steps
        assert stages[0] == "trajectory" and stages[-1] == "motion", stages
        assert stages == sorted(stages, key=["trajectory", "motion"].index)
        split = stages.index("motion")
        assert feedback[split - 1] == pytest.approx(0.5, abs=1e-6)

        # 2. cancelled after the first feedback
        seen = threading.Event()
        fut = client.send_goal_async(action_goal(walk_request(seed=4)), feedback_callback=lambda m: seen.set())
        assert h.wait_for(fut.done, 10.0)
        handle = fut.result()
        assert h.wait_for(seen.is_set, 30.0)
        cancel = handle.cancel_goal_async()
        assert h.wait_for(cancel.done, 10.0)
        res_fut = handle.get_result_async()
        assert h.wait_for(res_fut.done, 60.0)
        result = res_fut.result().result
        assert (result.success, result.error_code) == (False, Status.CANCELED)
        # still serving afterwards
        assert h.call(walk_request(seed=5)).success
    finally:
        h.close()


def test_failed_and_slim_responses(served):
    from rclpy.serialization import serialize_message

    from gmd_ros.types import Status

    bad = walk_request(keyframes=[(3.0, 1.0, 0.0), (1.0, 0.5, 0.0)])  # refused by the planner
    res = served.call(bad)
    assert res.error_code == Status.INVALID_REQUEST
    assert res.plan.planning_time.sec > 0 or res.plan.planning_time.nanosec > 0  # the real time, not 0
    full = served.call(walk_request(seed=7))
    slim_req = walk_request(seed=7)
    slim_req.omit_joints = True
    slim = served.call(slim_req)
    assert full.success and slim.success, (full.error_msg, slim.error_msg)
    assert len(full.plan.joints.points) == 80 and len(slim.plan.joints.points) == 0
    assert slim.plan.joints.joint_names == full.plan.joints.joint_names
    assert len(slim.plan.path.poses) == 80 and slim.plan.goal_error >= 0.0
    big, small = len(serialize_message(full)), len(serialize_message(slim))
    assert small < big / 10, (small, big)


def test_action_goal_is_rejected_when_the_queue_is_full(ros_context):
    from rclpy.action import ActionClient

    from gmd_ros.action import GenerateMotion as GenerateMotionAction

    h = NodeHarness(ros_context, node_planner(fixed_steps(200, 200)),
                {"require_map": False, "playback": False, "max_queue": 0})
    try:
        client = ActionClient(h.client, GenerateMotionAction, "plan_motion")
        assert action_server_ready(client, 30.0)
        first = client.send_goal_async(GenerateMotionAction.Goal(use_goal=True, goal=pose(1.0, 0.0), duration=4.0,
                                                                 num_candidates=1, seed=1))
        assert h.wait_for(first.done, 10.0) and first.result().accepted
        assert h.wait_for(lambda: not h.node._worker.has_room(), 10.0)
        second = client.send_goal_async(GenerateMotionAction.Goal(use_goal=True, goal=pose(1.0, 0.0), duration=4.0,
                                                                  num_candidates=1, seed=2))
        assert h.wait_for(second.done, 10.0)
        assert not second.result().accepted  # rejected in goal_callback, not accepted then aborted
        cancel = first.result().cancel_goal_async()
        assert h.wait_for(cancel.done, 10.0)
    finally:
        h.close()


def test_goal_pose_uses_the_clicked_heading_with_the_default_models(ros_context):
    """rviz's 2D Goal Pose steers the final heading (use_goal_heading) with the embedded models and
    the default settings."""
    from geometry_msgs.msg import PoseStamped

    from gmd_ros.msg import MotionPlan
    from gmd_ros.models.loading import ModelSettings
    from gmd_ros.planner import Planner, PlannerSettings
    from gmd_ros.ros.outputs import LATCHED

    model_dir = ModelSettings().dir
    if not os.path.isfile(os.path.join(model_dir, "motion.safetensors")):
        pytest.skip(f"no embedded default models in {model_dir}")
    planner = Planner.from_default(PlannerSettings())
    h = NodeHarness(ros_context, planner, {"require_map": False, "playback": False, "default_duration": 5.0,
                                       "default_candidates": 2, "start_x": 0.5, "start_y": -0.5})
    try:
        got = []
        h.client.create_subscription(MotionPlan, "gmd/plan", got.append, LATCHED)
        goal_pub = h.client.create_publisher(PoseStamped, "goal_pose", 10)
        assert h.wait_for(lambda: goal_pub.get_subscription_count() > 0)
        goal_pub.publish(pose(2.0, 0.5, 1.571))
        assert h.wait_for(lambda: got, 120.0), "no plan published for goal_pose"
        plan = got[0]
        end = plan.path.poses[-1].pose.orientation
        yaw = math.atan2(2.0 * (end.w * end.z + end.x * end.y), 1.0 - 2.0 * (end.y ** 2 + end.z ** 2))
        print(f"\ngoal_pose yaw 1.571: final yaw {yaw:.3f}, heading_error {plan.heading_error:.3f} rad, "
              f"goal_error {plan.goal_error:.3f} m")
        assert plan.heading_error < math.radians(10.0), plan.heading_error
        assert abs(yaw - 1.571) < math.radians(10.0)
        first = plan.path.poses[0].pose.position
        assert math.hypot(first.x - 0.5, first.y + 0.5) < 0.05  # the start parameter
    finally:
        h.close()

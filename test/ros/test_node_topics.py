"""The node's outputs and flow control over real rclpy: gmd/plan, gmd/markers and gmd/playback
carry the plan the service returned, initialpose moves the next start, a plan past plan_timeout
is answered TIMEOUT (and canceled), requests beyond the queue are answered BUSY at once."""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from harness import NodeHarness, frame_of, node_planner, path_xy, path_yaw, walk_request

pytestmark = pytest.mark.ros


class HeldPlanner:
    """The real tiny planner behind a gate: ``plan`` waits until ``gate`` opens (then plans) or
    the node cancels the job (then the planner sees the cancel and returns CANCELED)."""

    def __init__(self, planner):
        self.planner = planner
        self.gate, self.started, self.canceled = threading.Event(), threading.Event(), threading.Event()

    def plan(self, request, sdf=None, progress=None, should_cancel=None):
        self.started.set()
        while not self.gate.wait(0.01):
            if should_cancel is not None and should_cancel():
                self.canceled.set()
                break
        return self.planner.plan(request, sdf=sdf, progress=progress, should_cancel=should_cancel)


def test_plan_markers_and_playback_carry_the_served_plan(ros_context):
    from visualization_msgs.msg import Marker, MarkerArray

    from gmd_ros.msg import MotionPlan
    from gmd_ros.ros.outputs import LATCHED

    h = NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": True})
    try:
        got: dict = {"playback": []}
        h.client.create_subscription(MotionPlan, "gmd/plan", lambda m: got.__setitem__("plan", m), LATCHED)
        h.client.create_subscription(MarkerArray, "gmd/markers", lambda m: got.__setitem__("markers", m), LATCHED)
        h.client.create_subscription(MarkerArray, "gmd/playback", got["playback"].append, 10)
        res = h.call(walk_request(goal=(1.5, 0.5)))
        assert res.success, res.error_msg
        assert h.wait_for(lambda: "plan" in got and "markers" in got), "gmd/plan or gmd/markers not published"
        plan, served = got["plan"], res.plan
        xy = path_xy(plan.path)
        assert np.array_equal(xy, path_xy(served.path)) and len(xy) == 80
        assert list(plan.cost_names) == list(served.cost_names) and list(plan.cost_values) == list(served.cost_values)
        # known answers: the errors are the distance / angle from the path's end to the goal pose
        assert plan.goal_error == pytest.approx(math.hypot(xy[-1, 0] - 1.5, xy[-1, 1] - 0.5), abs=1e-4)
        assert plan.heading_error == pytest.approx(abs(math.remainder(path_yaw(plan.path)[-1], 2 * math.pi)),
                                                   abs=1e-4)
        joints = np.array([[[t.translation.x, t.translation.y, t.translation.z] for t in pt.transforms]
                           for pt in plan.joints.points])  # (T, 22, 3)
        assert np.allclose(joints[:, 0, :2], xy, atol=1e-3)  # the pelvis over the path

        markers = got["markers"].markers
        assert markers[0].action == Marker.DELETEALL
        line = [m for m in markers if m.ns == "gmd_path"]
        assert len(line) == 1 and len(line[0].points) == len(xy)
        assert np.allclose([[p.x, p.y] for p in line[0].points], xy, atol=1e-5)
        ghosts = [m for m in markers if m.ns == "gmd_ghost"]
        assert len(ghosts) == len(range(0, 80, 10))
        assert all(m.header.frame_id == "map" for m in markers[1:])

        assert h.wait_for(lambda: len(got["playback"]) >= 5), "no playback"
        played = list(got["playback"])[:5]
        frames = [frame_of(np.array([[p.x, p.y, p.z] for p in arr.markers[0].points]), joints) for arr in played]
        assert None not in frames, "a playback message that is no frame of the plan"
        assert frames == sorted(frames) and frames[-1] > frames[0]  # played in order, in time
        t0 = plan.header.stamp.sec + plan.header.stamp.nanosec * 1e-9
        for arr, k in zip(played, frames):  # each frame stamped with the time it plays
            st = arr.markers[0].header.stamp
            assert st.sec + st.nanosec * 1e-9 == pytest.approx(t0 + k / 20.0, abs=2e-3)
    finally:
        h.close()


def test_initialpose_sets_the_next_start(ros_context):
    from geometry_msgs.msg import PoseWithCovarianceStamped

    h = NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": False})
    try:
        pub = h.client.create_publisher(PoseWithCovarianceStamped, "initialpose", 10)
        assert h.wait_for(lambda: pub.get_subscription_count() > 0)

        def send(x, y, yaw, frame="map"):
            msg = PoseWithCovarianceStamped()
            msg.header.frame_id = frame
            msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
            msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
            pub.publish(msg)

        def plan_from_default_start():
            req = walk_request(goal=(2.0, -0.5))
            req.use_start = False
            res = h.call(req)
            assert res.success, res.error_msg
            return res.plan.path

        send(1.0, -1.0, 0.5)
        send(7.0, 7.0, 0.0, frame="nowhere")  # an unknown frame is ignored
        time.sleep(0.5)
        path = plan_from_default_start()
        assert np.allclose(path_xy(path)[0], [1.0, -1.0], atol=1e-3)
        assert path_yaw(path)[0] == pytest.approx(0.5, abs=1e-3)
    finally:
        h.close()


def test_a_plan_past_plan_timeout_is_timeout_and_canceled(ros_context):
    from gmd_ros.types import Status

    held = HeldPlanner(node_planner())
    h = NodeHarness(ros_context, held, {"require_map": False, "playback": False, "plan_timeout": 1.0})  # held: never ready
    try:
        t0 = time.monotonic()
        res = h.call(walk_request(), timeout=30.0)
        assert (res.success, res.error_code) == (False, Status.TIMEOUT)
        assert "plan_timeout" in res.error_msg
        assert time.monotonic() - t0 < 30.0
        assert held.canceled.wait(10.0), "the timed-out plan was never canceled"
        held.gate.set()
        from rclpy.parameter import Parameter
        assert h.node.set_parameters([Parameter("plan_timeout", value=120.0)])[0].successful  # not load-bound
        res = h.call(walk_request(seed=4), timeout=150.0)
        assert res.success, res.error_msg  # the worker is free again
    finally:
        held.gate.set()
        h.close()


def test_requests_beyond_the_queue_are_busy_at_once(ros_context):
    from gmd_ros.srv import GenerateMotion
    from gmd_ros.types import Status

    held = HeldPlanner(node_planner())
    h = NodeHarness(ros_context, held, {"require_map": False, "playback": False, "max_queue": 1})
    try:
        cli = h.client.create_client(GenerateMotion, "generate_motion")
        assert cli.wait_for_service(timeout_sec=10.0)
        first = cli.call_async(walk_request(seed=1))
        assert held.started.wait(30.0)
        later = [cli.call_async(walk_request(seed=s)) for s in (2, 3)]
        # one waits in the queue, the other is answered BUSY while the first still runs
        assert h.wait_for(lambda: any(f.done() for f in later), 30.0), "no BUSY answer"
        assert not first.done()
        busy = [f.result() for f in later if f.done()]
        assert len(busy) == 1 and (busy[0].success, busy[0].error_code) == (False, Status.BUSY)
        assert "busy" in busy[0].error_msg
        held.gate.set()
        assert h.wait_for(lambda: first.done() and all(f.done() for f in later), 60.0)
        assert first.result().success and sum(f.result().success for f in later) == 1
    finally:
        held.gate.set()
        h.close()

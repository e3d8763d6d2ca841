"""Live replanning over real rclpy (tiny models: plumbing, not motion quality): a plan that
continues the motion being played switches at a frame still to come and starts on its body; a
goal_pose while the body moves does so by default; a map that blocks the motion being played makes
the node replan, or stop before the obstacle; replan_rate replans periodically; a motion that ends
stays on its last frame."""
from __future__ import annotations

import time

import numpy as np
import pytest
from harness import NodeHarness, frame_of, grid_msg, node_planner, path_xy, pose, walk_request

pytestmark = pytest.mark.ros


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _joints(plan) -> np.ndarray:
    return np.array([[[t.translation.x, t.translation.y, t.translation.z] for t in pt.transforms]
                     for pt in plan.joints.points])


def _grid_with(msg, x0, x1, y0, y1):
    """``msg`` with the cells between x0..x1, y0..y1 (map frame) occupied."""
    res, n = msg.info.resolution, msg.info.width
    ox, oy = msg.info.origin.position.x, msg.info.origin.position.y
    a = np.array(msg.data, np.int8).reshape(n, n)
    a[int((y0 - oy) / res):int((y1 - oy) / res), int((x0 - ox) / res):int((x1 - ox) / res)] = 100
    out = type(msg)()
    out.header, out.info = msg.header, msg.info
    out.data = a.reshape(-1).tolist()
    return out


class Plans:
    """Every gmd/plan message the client receives."""

    def __init__(self, h):
        from gmd_ros.msg import MotionPlan
        from gmd_ros.ros.outputs import LATCHED

        self.msgs = []
        h.client.create_subscription(MotionPlan, "gmd/plan", self.msgs.append, LATCHED)


def _wholes(msgs) -> list:
    """The plans as they end up playing: a plan in segments whose first segments took over before
    the rest was ready (a slow machine) is published again whole with the same stamp; the last
    message of each stamp."""
    out = []
    for m in msgs:
        if out and _seconds(out[-1].header.stamp) == _seconds(m.header.stamp):
            out[-1] = m
        else:
            out.append(m)
    return out


def _check_switch(old, new):
    """``new`` (a MotionPlan) takes over ``old`` at a frame of it: its stamp is that frame's time and
    its first frame that frame's body and root."""
    k = (_seconds(new.header.stamp) - _seconds(old.header.stamp)) * 20.0
    assert abs(k - round(k)) < 1e-3, "the switch is not at a frame of the motion being played"
    k = int(round(k))
    assert 0 < k < len(old.path.poses)
    assert np.allclose(_joints(new)[0], _joints(old)[k], atol=1e-4)
    assert np.allclose(path_xy(new.path)[0], path_xy(old.path)[k], atol=1e-4)
    return k


def test_a_request_that_continues_the_motion_switches_at_a_frame_still_to_come(ros_context):
    h = NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": True})
    try:
        first = h.call(walk_request(goal=(3.0, 0.0), duration=4.0))
        assert first.success, first.error_msg
        time.sleep(0.3)
        req = walk_request(goal=(2.5, 1.0), duration=3.0)
        req.use_start, req.continue_motion = False, True
        sent = h.node.get_clock().now().nanoseconds * 1e-9
        res = h.call(req)
        assert res.success, res.error_msg
        assert "takes over the motion being played" in res.error_msg
        k = _check_switch(first.plan, res.plan)
        assert _seconds(res.plan.header.stamp) > sent  # a frame not played when the request came
        assert k >= 0.3 * 20
        # the playback goes on with the old motion until the switch, then plays the new one
        assert h.wait_for(lambda: h.node.get_clock().now().nanoseconds * 1e-9 > _seconds(res.plan.header.stamp) + 0.2)
        playing, frame = h.node._schedule.at(h.node.get_clock().now().nanoseconds * 1e-9)
        assert np.allclose(playing.result.joints[0], _joints(res.plan)[0], atol=1e-5) and frame >= 4
    finally:
        h.close()


def test_a_plan_too_late_to_take_over_stops_and_is_made_again(ros_context):
    """A continuing plan still running when it could no longer switch within MAX_LATE frames is
    stopped there (not run to its end) and made again from where the body is by then."""
    from gmd_ros.planning import continuation as cont
    from gmd_ros.types import MotionResult, Status

    planner = node_planner()
    real, slow = planner.plan, []

    def plan(req, sdf=None, progress=None, should_cancel=None, on_segment=None):
        if req.lead_in is not None and not slow:  # the first continuing try takes far too long ...
            t0 = time.monotonic()
            while not should_cancel() and time.monotonic() - t0 < 30.0:
                time.sleep(0.01)
            slow.append(time.monotonic() - t0)  # ... until it is told it is too late
            return MotionResult(Status.CANCELED, "the plan was cancelled")
        return real(req, sdf=sdf, progress=progress, should_cancel=should_cancel)

    planner.plan = plan
    h = NodeHarness(ros_context, planner, {"require_map": False, "playback": True})
    try:
        first = h.call(walk_request(goal=(3.0, 0.0), duration=4.0))
        assert first.success, first.error_msg
        req = walk_request(goal=(2.5, 1.0), duration=3.0)
        req.use_start, req.continue_motion = False, True
        res = h.call(req)
        assert res.success and "takes over the motion being played" in res.error_msg, res.error_msg
        assert len(slow) == 1 and slow[0] < 10.0  # stopped once too late, not after its 30 s
        assert slow[0] >= cont.MAX_LATE / 20.0 - 0.2  # and not before
        k = _check_switch(first.plan, res.plan)
        assert k > cont.MAX_LATE  # made again from where the body had got to
    finally:
        h.close()


def test_continue_motion_with_nothing_playing_plans_from_the_start_and_excludes_use_start(ros_context):
    h = NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": True,
                                              "start_x": -1.0, "start_y": 0.5})
    try:
        req = walk_request(goal=(1.0, 0.0))
        req.use_start, req.continue_motion = False, True
        res = h.call(req)
        assert res.success and "takes over" not in res.error_msg
        assert np.allclose(path_xy(res.plan.path)[0], [-1.0, 0.5], atol=1e-4)
        both = walk_request(goal=(1.0, 0.0))
        both.continue_motion = True  # use_start stays true
        res = h.call(both)
        assert not res.success and res.error_code == 2 and "use_start and continue_motion" in res.error_msg
    finally:
        h.close()


def test_a_goal_pose_while_the_body_moves_continues_its_motion(ros_context):
    from geometry_msgs.msg import PoseStamped

    h = NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": True})
    try:
        plans = Plans(h)
        first = h.call(walk_request(goal=(3.0, 0.0), duration=4.0))
        assert first.success
        assert h.wait_for(lambda: len(plans.msgs) == 1)
        goal_pub = h.client.create_publisher(PoseStamped, "goal_pose", 10)
        assert h.wait_for(lambda: goal_pub.get_subscription_count() > 0)
        goal_pub.publish(pose(2.0, 1.5, 1.0))
        at_goal = lambda: np.linalg.norm(path_xy(plans.msgs[-1].path)[-1] - [2.0, 1.5]) < 0.5  # noqa: E731
        # the goal_pose's plan: whole (one stamp after the first plan's), going to the new goal
        assert h.wait_for(lambda: len(_wholes(plans.msgs)) == 2 and at_goal(), 20.0), \
            f"no whole plan to the goal_pose: {[path_xy(m.path)[-1].round(2).tolist() for m in plans.msgs]}"
        assert len(_wholes(plans.msgs)) == 2
        _check_switch(first.plan, plans.msgs[-1])
    finally:
        h.close()


class MapWalk:
    """A node with a free 12 m map and a client recording its plans and replan statuses;
    :meth:`walk` plans a 6 s walk from (-3, 0) to (3, 0), :meth:`publish` sends a map."""

    def __init__(self, ctx):
        from nav_msgs.msg import OccupancyGrid
        from std_msgs.msg import String

        from gmd_ros.ros.outputs import LATCHED

        self.h = NodeHarness(ctx, node_planner(), {"require_map": True, "playback": True, "publish_sdf": False,
                                               "start_x": -3.0})
        self.plans, self.status = Plans(self.h), []
        self.h.client.create_subscription(String, "gmd/replan_status", lambda m: self.status.append(m.data), 10)
        self.map_pub = self.h.client.create_publisher(OccupancyGrid, "map", LATCHED)
        self.free = grid_msg(np.zeros((120, 120), np.int8), origin=(-6.0, -6.0))  # 12 x 12 m, free
        self.publish(self.free)
        assert self.h.wait_for(lambda: self.h.node._sdf is not None)

    def publish(self, msg):
        self.map_pub.publish(msg)

    def walk(self):
        res = self.h.call(walk_request(goal=(3.0, 0.0), start=(-3.0, 0.0), duration=6.0))
        assert res.success, res.error_msg
        return res

    def said(self, text, timeout=30.0) -> bool:
        return self.h.wait_for(lambda: any(text in s for s in self.status), timeout)

    def newest_after(self, plan):
        """The newest plan once one newer than ``plan`` is published."""
        assert self.h.wait_for(lambda: _seconds(self.plans.msgs[-1].header.stamp) > _seconds(plan.header.stamp), 30.0)
        return self.plans.msgs[-1]


def _clear_on(grid_msg, xy) -> bool:
    from gmd_ros.maps import sdf_from_grid
    from gmd_ros.ros import convert

    return bool((sdf_from_grid(convert.grid_from_msg(grid_msg)).query_np(xy) > 0).all())


def test_a_map_that_blocks_the_motion_makes_the_node_replan_around_it(ros_context):
    w = MapWalk(ros_context)
    try:
        first = w.walk()
        blocked = _grid_with(w.free, 0.5, 1.0, -0.6, 0.6)  # a box on the path, 3.5 m ahead
        w.publish(blocked)
        assert w.said("blocks the motion being played"), w.status
        new = w.newest_after(first.plan)
        assert w.said("replanned", 1.0), w.status
        _check_switch(first.plan, new)
        assert _clear_on(blocked, path_xy(new.path)), f"the new motion collides: {w.status}"
    finally:
        w.h.close()


def test_with_no_way_round_the_body_stops_before_the_obstacle(ros_context):
    w = MapWalk(ros_context)
    try:
        w.walk()
        w.publish(_grid_with(w.free, 0.5, 1.0, -0.6, 0.6))  # first a box it walks round (logged as info)
        assert w.said("replanned"), w.status
        w.publish(w.free)
        first = w.walk()
        wall = _grid_with(w.free, 1.0, 1.3, -6.0, 6.0)  # a wall across the whole map (logged as an error)
        w.publish(wall)
        assert w.said("no way on"), w.status
        new = w.newest_after(first.plan)
        assert w.said("the body stops", 1.0), w.status
        _check_switch(first.plan, new)
        xy = path_xy(new.path)
        assert _clear_on(wall, xy) and xy[:, 0].max() < 1.0  # stops before the wall
    finally:
        w.h.close()


def test_replan_rate_replans_toward_the_goal_while_the_body_moves(ros_context):
    from rclpy.parameter import Parameter

    h = NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": True, "replan_rate": 4.0})
    try:
        plans = Plans(h)
        first = h.call(walk_request(goal=(4.0, 0.0), duration=6.0))
        assert first.success
        # a fourth stamp: the third plan is published whole
        assert h.wait_for(lambda: len(_wholes(plans.msgs)) >= 4, 20.0), "no periodic replans"
        wholes = _wholes(plans.msgs)
        for old, new in zip(wholes[:2], wholes[1:3]):
            _check_switch(old, new)
            assert np.linalg.norm(path_xy(new.path)[-1] - [4.0, 0.0]) < 0.5  # the same goal
        h.node.set_parameters([Parameter("replan_rate", value=0.0)])
        assert h.wait_for(h.node._worker.idle, 30.0)  # a replan already running may still publish
        time.sleep(0.2)
        n = len(plans.msgs)
        time.sleep(1.0)
        assert len(plans.msgs) == n  # off
        assert not h.node.set_parameters([Parameter("replan_rate", value=float("nan"))])[0].successful
    finally:
        h.close()


def test_a_motion_that_ends_stays_on_its_last_frame(ros_context):
    from visualization_msgs.msg import MarkerArray

    h = NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": True})
    try:
        played = []
        h.client.create_subscription(MarkerArray, "gmd/playback", played.append, 10)
        res = h.call(walk_request(goal=(0.5, 0.0), duration=1.0))
        assert res.success
        joints = _joints(res.plan)
        end = _seconds(res.plan.header.stamp) + len(joints) / 20.0
        # the frames played after the motion's end (by their stamps: a message can arrive late)
        after = lambda: [m for m in list(played) if _seconds(m.markers[0].header.stamp) > end + 0.2]
        assert h.wait_for(lambda: len(after()) >= 4, 10.0)
        tail = [frame_of(np.array([[p.x, p.y, p.z] for p in m.markers[0].points]), joints) for m in after()]
        assert tail == [len(joints) - 1] * len(tail)
    finally:
        h.close()


def test_a_robot_continues_from_its_configuration_at_the_switch(ros_context):
    from trajectory_msgs.msg import JointTrajectory

    from gmd_ros.ros.outputs import LATCHED

    h = NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": True, "robot": "g1"})
    try:
        trajs = []
        h.client.create_subscription(JointTrajectory, "gmd/joint_trajectory", trajs.append, LATCHED)
        first = h.call(walk_request(goal=(3.0, 0.0), duration=4.0))
        assert first.success, first.error_msg
        assert h.wait_for(lambda: len(trajs) == 1, 30.0)
        req = walk_request(goal=(2.5, 1.0), duration=3.0)
        req.use_start, req.continue_motion = False, True
        res = h.call(req)
        assert res.success, res.error_msg
        k = _check_switch(first.plan, res.plan)
        assert h.wait_for(lambda: len(trajs) == 2, 30.0)
        old, new = trajs
        assert _seconds(new.header.stamp) == pytest.approx(_seconds(res.plan.header.stamp), abs=1e-6)
        assert np.allclose(new.points[0].positions, old.points[k].positions, atol=1e-9)
    finally:
        h.close()


def test_an_obstacle_nearer_than_a_plan_takes_slows_the_motion_to_a_stop_before_it(ros_context):
    w = MapWalk(ros_context)
    try:
        first = w.walk()
        time.sleep(0.5)
        node = w.h.node
        node._plan_times.first = 30.0  # every plan is expected to take longer than the walk to the wall
        node._plan_times._times.clear()
        now = node.get_clock().now().nanoseconds * 1e-9
        xy = path_xy(first.plan.path)
        x = float(xy[min(int((now - _seconds(first.plan.header.stamp)) * 20) + 25, len(xy) - 1), 0])
        wall = _grid_with(w.free, x, x + 0.3, -6.0, 6.0)
        w.publish(wall)
        assert w.said("slows down along its path"), w.status
        new = w.newest_after(first.plan)
        _check_switch(first.plan, new)
        xy = path_xy(new.path)
        speed = np.linalg.norm(np.diff(xy, axis=0), axis=-1) * 20
        assert _clear_on(wall, xy) and speed[-1] < 0.2 * max(speed[0], 1e-3)  # stopped before it
    finally:
        w.h.close()


class _Slow:
    """The tiny planner, taking ``seconds`` longer per plan."""

    def __init__(self, planner, seconds):
        self.planner, self.seconds, self.settings = planner, seconds, planner.settings

    def plan(self, *a, **kw):
        time.sleep(self.seconds)
        return self.planner.plan(*a, **kw)


def test_a_newer_goal_pose_replaces_one_still_waiting(ros_context):
    from geometry_msgs.msg import PoseStamped

    h = NodeHarness(ros_context, _Slow(node_planner(), 0.6), {"require_map": False, "playback": True})
    try:
        plans = Plans(h)
        goal_pub = h.client.create_publisher(PoseStamped, "goal_pose", 10)
        assert h.wait_for(lambda: goal_pub.get_subscription_count() > 0)
        for x, y in ((1.0, 0.0), (1.0, 1.0), (0.0, 1.5)):  # the second waits behind the first, then is replaced
            goal_pub.publish(pose(x, y))
            time.sleep(0.15)
        assert h.wait_for(lambda: len(plans.msgs) >= 2, 20.0)
        time.sleep(1.5)
        assert len(plans.msgs) == 2
        assert np.linalg.norm(path_xy(plans.msgs[0].path)[-1] - [1.0, 0.0]) < 0.3
        assert np.linalg.norm(path_xy(plans.msgs[1].path)[-1] - [0.0, 1.5]) < 0.3
    finally:
        h.close()


def _segmented_planner(fail_after_first=False):
    """The tiny-model planner with 2 s segments; records when it hands over its first segments, and
    with ``fail_after_first`` answers NO_VALID_PLAN after that (a later segment finds no plan)."""
    from gmd_ros.types import MotionResult, Status

    planner = node_planner({"limits.max_duration": 2.0})
    real, seen = planner.plan, {"handed": [], "playing_then": []}

    def plan(req, sdf=None, progress=None, should_cancel=None, on_segment=None):
        class Failed(Exception):
            pass

        def hand_over(motion):
            seen["handed"].append(motion)
            on_segment(motion)
            seen["playing_then"].append(h_node[0].newest_playing())
            if fail_after_first:
                raise Failed

        try:
            return real(req, sdf=sdf, progress=progress, should_cancel=should_cancel,
                        on_segment=hand_over if on_segment is not None else None)
        except Failed:
            return MotionResult(Status.NO_VALID_PLAN, "segment 2/3: no valid candidate")

    h_node = []
    planner.plan = plan
    return planner, seen, h_node


def _continue_far(h):
    first = h.call(walk_request(goal=(1.5, 0.0), duration=2.0))
    assert first.success, first.error_msg
    req = walk_request(goal=(4.0, 1.0), duration=2.0)  # 4 m on in 2 s segments
    req.use_start, req.continue_motion = False, True
    return first, h.call(req)


def test_a_continuing_plan_in_segments_switches_on_its_first_segment_and_the_rest_follows_on(ros_context):
    planner, seen, h_node = _segmented_planner()
    h = NodeHarness(ros_context, planner, {"require_map": False, "playback": True})
    h_node.append(h.node)
    try:
        plans = Plans(h)
        first, res = _continue_far(h)
        assert res.success, res.error_msg
        assert seen["handed"], "not planned in segments"
        # the switch was made on the first segment, while the rest was still being planned
        assert seen["playing_then"][0].t0 > _seconds(first.plan.header.stamp)
        assert h.wait_for(lambda: len(plans.msgs) >= 3)
        part, whole = plans.msgs[1], plans.msgs[2]
        k = _check_switch(first.plan, part)
        assert _seconds(whole.header.stamp) == _seconds(part.header.stamp)  # the same switch, gone on
        n = len(part.path.poses)
        assert len(whole.path.poses) > n
        assert np.allclose(_joints(whole)[:n], _joints(part), atol=1e-5)  # what plays stays as it was
        assert np.linalg.norm(path_xy(whole.path)[-1] - [4.0, 1.0]) < 0.5
        assert k >= 1
    finally:
        h.close()


def test_when_a_later_segment_fails_the_first_segments_play_and_stop_at_their_end(ros_context):
    planner, seen, h_node = _segmented_planner(fail_after_first=True)
    h = NodeHarness(ros_context, planner, {"require_map": False, "playback": True})
    h_node.append(h.node)
    try:
        plans = Plans(h)
        first, res = _continue_far(h)
        assert not res.success and "stop at their end" in res.error_msg, res.error_msg
        assert h.wait_for(lambda: len(plans.msgs) >= 3)
        part, stop = plans.msgs[1], plans.msgs[2]
        _check_switch(part, stop)  # the brake takes over the first segments at a frame still to come
        end = path_xy(part.path)[-1]
        xy = path_xy(stop.path)
        assert np.linalg.norm(xy[-1] - end) < 1e-3  # stops where the segments planned end ...
        assert np.linalg.norm(xy[-1] - xy[-2]) * 20 < 0.05  # ... at rest
        assert np.abs(np.diff(np.linalg.norm(np.diff(xy, axis=0), axis=-1))).max() * 20 < 0.5  # slowing, no jolt
    finally:
        h.close()


def test_when_the_whole_motion_meets_an_obstacle_at_a_later_join_the_first_segments_stop_at_their_end(ros_context):
    planner, seen, h_node = _segmented_planner()
    h = NodeHarness(ros_context, planner, {"require_map": False, "playback": True})
    h_node.append(h.node)
    checked = []

    def blocked(result, sdf, start=0):  # the first segments are clear; the whole motion is not
        checked.append(len(result.joints))
        return 10 if len(result.joints) > checked[0] else None

    h.node.motion_blocked = blocked
    try:
        plans = Plans(h)
        first, res = _continue_far(h)
        assert not res.success and "touch an obstacle" in res.error_msg and "stop at their end" in res.error_msg
        assert h.wait_for(lambda: len(plans.msgs) >= 3)
        part, stop = plans.msgs[1], plans.msgs[2]
        assert len(stop.path.poses) < 2 * len(part.path.poses)  # the brake, not the whole motion
        assert np.linalg.norm(path_xy(stop.path)[-1] - path_xy(part.path)[-1]) < 1e-3
    finally:
        h.close()

"""Nav2's planner interface: ``compute_path_to_pose`` (nav2_msgs/action/ComputePathToPose),
served where nav2_msgs is installed, so a Nav2 behaviour tree can use this planner for a humanoid."""
from __future__ import annotations

from rclpy.action import ActionServer, CancelResponse

from gmd_ros.ros import convert
from gmd_ros.types import MotionResult, PlanningError, Status


class Nav2Planner:
    """``compute_path_to_pose`` on ``node`` (a :class:`~gmd_ros.ros.node.GmdPlannerNode`);
    ``server`` is None, and the log says so, where nav2_msgs is not installed."""

    def __init__(self, node, callback_group):
        self._node = node
        self.server = None
        try:
            from nav2_msgs.action import ComputePathToPose
        except ImportError:
            node.get_logger().info("nav2_msgs is not installed: compute_path_to_pose (Nav2's ComputePathToPose) "
                                   "is not served")
            return
        self.action_type = ComputePathToPose
        self.server = ActionServer(node, ComputePathToPose, "compute_path_to_pose", execute_callback=self.execute,
                                   goal_callback=node._on_goal_request,
                                   cancel_callback=lambda _h: CancelResponse.ACCEPT, callback_group=callback_group)

    def execute(self, goal_handle):
        """A plan to ``goal`` with the default text, from ``start`` when ``use_start``, else from
        the motion being played (or the current start); the result is the pelvis path, and the
        whole plan is published as for any request.  ``planner_id`` must be empty or "gmd"."""
        node, g = self._node, goal_handle.request
        result_msg = self.action_type.Result()
        try:
            if g.planner_id not in ("", "gmd"):
                raise PlanningError(Status.INVALID_REQUEST, f"planner_id {g.planner_id!r}: this server has "
                                                            f"only the planner 'gmd'")
            if len(getattr(g, "viapoints", ())):  # newer nav2_msgs only
                raise PlanningError(Status.INVALID_REQUEST, "viapoints are not supported (send them as "
                                                            "keyframes to generate_motion)")
            start = None
            if g.use_start:
                start = node.to_map_pose(g.start, "start")
            req = node.goal_request(node.to_map_pose(g.goal, "goal"), start)
        except PlanningError as exc:
            result, plan = MotionResult(exc.status, exc.message), None
        else:
            result, plan = node.submit_and_wait(req, continue_motion=not g.use_start, route_duration=not g.use_start)
        convert.fill_nav2_result(result_msg, result, plan)
        if result.ok:
            goal_handle.succeed()
        else:
            node.get_logger().warning(f"compute_path_to_pose failed: {result.status.name}: {result.message}")
            goal_handle.abort()
        return result_msg

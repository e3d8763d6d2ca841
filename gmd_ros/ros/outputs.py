"""What the planner node publishes: a plan on every output topic, the frame being played, the SDF
and the replanning status.  Latched topics are transient local, so a late rviz still sees the
last result."""
from __future__ import annotations

from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Path
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from gmd_ros.msg import MotionPlan
from gmd_ros.ros import convert
from gmd_ros.ros.joint_output import JointOutput
from gmd_ros.types import MotionRequest, MotionResult

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)


class PlanOutputs:
    """The publishers of ``node``: gmd/path, gmd/joints, gmd/plan, gmd/markers, gmd/sdf (latched),
    gmd/playback, gmd/replan_status, and the robot's joint topics (:class:`JointOutput`)."""

    def __init__(self, node, robot: str, frame_id: str):
        self.joints = JointOutput(node, robot, frame_id)
        self.path = node.create_publisher(Path, "gmd/path", LATCHED)
        self.joint_paths = node.create_publisher(MultiDOFJointTrajectory, "gmd/joints", LATCHED)
        self.plan = node.create_publisher(MotionPlan, "gmd/plan", LATCHED)
        self.markers = node.create_publisher(MarkerArray, "gmd/markers", LATCHED)
        self.sdf = node.create_publisher(OccupancyGridMsg, "gmd/sdf", LATCHED)
        self.playback = node.create_publisher(MarkerArray, "gmd/playback", 10)
        self.replan_status = node.create_publisher(String, "gmd/replan_status", 10)

    def publish_plan(self, result: MotionResult, req: MotionRequest, frame: str, stamp, should_cancel=None,
                     prior=None) -> tuple:
        """Publish ``result`` on every plan topic, stamped ``stamp`` (when its first frame plays):
        ``(MotionPlan, joint sequence or None, failure text or "")``.  ``prior``: ``(joint
        sequence, frame)`` of the motion it takes over there.  The joint output runs first, so its
        figures are in the plan's costs; ``should_cancel`` stops it."""
        seq, failed = self.joints.publish_plan(result, stamp, should_cancel, prior)
        plan = MotionPlan()
        convert.fill_plan(plan, result, frame, stamp, req)
        self.path.publish(plan.path)
        self.joint_paths.publish(plan.joints)
        self.plan.publish(plan)
        self.markers.publish(convert.ghost_markers(result, frame, stamp))
        return plan, seq, failed

    def publish_frame(self, result: MotionResult, seq, i: int, frame: str, stamp) -> None:
        """Frame ``i`` of a motion being played: the skeleton marker and the joint state."""
        arr = MarkerArray()
        arr.markers.append(convert.skeleton_marker(result.joints[i], frame, stamp, "gmd_playback", 0))
        self.playback.publish(arr)
        self.joints.publish_state(seq, i, stamp)

    def publish_sdf(self, sdf, stamp) -> None:
        self.sdf.publish(convert.grid_to_msg(sdf.to_grid(), stamp))

    def publish_status(self, text: str) -> None:
        self.replan_status.publish(String(data=text))

"""Joint-space topics of the gmd_planner node: robot_description, joint states, joint trajectory.

``JointOutput(node, robot)`` with ``robot`` = ``none`` | ``avatar`` | ``g1`` | ``h1`` | a robot YAML path:

- ``robot_description`` (std_msgs/String, transient local): the avatar URDF or the robot's URDF
  with a floating base from the map frame (:mod:`gmd_ros.robots.output`), published once;
- ``gmd/joint_states`` (sensor_msgs/JointState): the motion being played, one frame per playback
  tick (20 Hz), base joints included, for robot_state_publisher;
- ``gmd/joint_trajectory`` (trajectory_msgs/JointTrajectory, transient local): the whole plan with
  positions and velocities (a robot's own joints; the avatar's joints);
- ``gmd/base_path`` (nav_msgs/Path, transient local, robots only): the retargeted floating base.
"""
from __future__ import annotations

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from gmd_ros.ros.convert import _add_seconds, duration_msg

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
ROBOT_CHOICES = "none, avatar, g1, h1 or a path to a robot YAML"


def trajectory_msg(seq, frame_id: str, stamp) -> JointTrajectory:
    msg = JointTrajectory()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    msg.joint_names = list(seq.trajectory_names)
    for t, (q, v) in enumerate(zip(seq.trajectory_positions, seq.trajectory_velocities)):
        pt = JointTrajectoryPoint()
        pt.positions, pt.velocities = [float(x) for x in q], [float(x) for x in v]
        pt.time_from_start = duration_msg(t / seq.fps)
        msg.points.append(pt)
    return msg


def base_path_msg(seq, frame_id: str, stamp) -> Path:
    msg = Path()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    for t, (p, q) in enumerate(zip(seq.base_position, seq.base_orientation)):
        ps = PoseStamped()
        ps.header.frame_id, ps.header.stamp = frame_id, _add_seconds(stamp, t / seq.fps)
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (float(x) for x in p)
        o = ps.pose.orientation
        o.w, o.x, o.y, o.z = (float(x) for x in q)
        msg.poses.append(ps)
    return msg


class JointOutput:
    """Owned by the node: ``publish_plan(result, stamp)`` after each plan, ``publish_state(seq, i)``
    on the playback timer.  ``robot`` none/empty: does nothing.  A bad robot raises ValueError."""

    def __init__(self, node, robot: str, frame_id: str = "map"):
        self.node, self.frame_id = node, frame_id
        self.robot = (robot or "none").strip()
        if self.robot.lower() == "none":
            self.output = None
            return
        from gmd_ros.robots.output import RobotOutput

        try:
            self.output = RobotOutput(self.robot, root_link=frame_id)
            description = self.output.describe()
        except (ValueError, FileNotFoundError) as e:
            raise ValueError(f"parameter robot={robot!r}: {e} (choose {ROBOT_CHOICES})") from e
        self.pub_description = node.create_publisher(String, "robot_description", LATCHED)
        self.pub_states = node.create_publisher(JointState, "gmd/joint_states", 10)
        self.pub_trajectory = node.create_publisher(JointTrajectory, "gmd/joint_trajectory", LATCHED)
        self.pub_base = node.create_publisher(Path, "gmd/base_path", LATCHED)
        self.pub_description.publish(String(data=description))
        if getattr(self.output, "balance_error", ""):
            node.get_logger().warning(self.output.balance_error)

    def publish_plan(self, result, stamp=None, should_cancel=None, prior=None) -> tuple:
        """Retarget (robots) or convert (avatar) the plan and publish its trajectory and base path.

        Returns ``(sequence, "")`` when they were published (``(None, "")`` without joint output),
        else ``(None, why not)``: the plan itself stands, so the caller puts the reason in its
        answer; it is logged here.  ``prior``: ``(sequence, frame)`` when the plan takes over that
        sequence at that frame (a robot's retargeting then starts from its configuration there).
        The plan's per-robot figures (``JointSequence.figures``: limits, tracking, balance) go into
        ``result.costs`` as ``robot.<name>``.  ``should_cancel()`` stops a running retargeting."""
        if self.output is None or not len(result.joints):
            return None, ""
        stamp = stamp if stamp is not None else self.node.get_clock().now().to_msg()
        yaw = result.root[:, 2] if len(result.root) == len(result.joints) else None
        start = prior[0].configuration(prior[1]) if prior is not None and prior[0] is not None else None
        try:
            seq = self.output.joint_sequence(result.joints, yaw=yaw, should_cancel=should_cancel, start=start)
        except Exception as e:  # noqa: BLE001 -- any failure of the joint output is reported, never raised
            reason = f"no joint output ({self.robot}): {type(e).__name__}: {e}"
            self.node.get_logger().error(reason)
            return None, reason
        self.pub_trajectory.publish(trajectory_msg(seq, self.frame_id, stamp))
        topics = ["gmd/joint_trajectory"]
        if seq.base_position is not None:
            self.pub_base.publish(base_path_msg(seq, self.frame_id, stamp))
            topics.append("gmd/base_path")
        result.costs.update({f"robot.{k}": float(v) for k, v in seq.figures.items()})
        self.node.get_logger().info(f"joint output ({self.robot}): {len(seq.trajectory_positions)} frames on "
                                    + ", ".join(topics) + " (gmd/joint_states plays it)")
        return seq, ""

    def publish_state(self, seq, frame: int, stamp) -> None:
        """Publish frame ``frame`` of ``seq`` (a sequence :meth:`publish_plan` returned) as a JointState."""
        if self.output is None or seq is None:
            return
        i = min(int(frame), len(seq.state_positions) - 1)
        msg = JointState()
        msg.header.stamp = stamp
        msg.name = list(seq.state_names)
        msg.position = [float(x) for x in seq.state_positions[i]]
        msg.velocity = [float(x) for x in seq.state_velocities[i]]
        self.pub_states.publish(msg)

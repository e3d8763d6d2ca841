"""Message <-> core type conversion: the only place that knows both ROS messages and gmd_ros types."""
from __future__ import annotations

import array
import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion, Transform
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Path
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from gmd_ros import frames
from gmd_ros.maps import OccupancyGrid
from gmd_ros.motion.metrics import heading_error
from gmd_ros.motion.skeleton import JOINT_NAMES, KINEMATIC_CHAIN
from gmd_ros.plan_checks import goal_error
from gmd_ros.types import FPS, Keyframe, MotionRequest, MotionResult, PlanningError, Pose2D, Status


@dataclass(frozen=True)
class FrameResolver:
    """Which request frames the node accepts (no tf2 here): the map frame and static transforms.

    ``static`` maps a frame id to its pose in the map frame.
    """

    map_frame: str = "map"
    static: dict = field(default_factory=dict)

    def to_map(self, frame_id: str, pose: Pose2D, what: str) -> Pose2D:
        if frame_id in ("", self.map_frame):
            return pose
        if frame_id in self.static:
            o = self.static[frame_id]
            xy = frames.local_to_map(np.array([pose.x, pose.y]), o.x, o.y, o.yaw)
            return Pose2D(float(xy[0]), float(xy[1]), float(frames.wrap_angle(pose.yaw + o.yaw)))
        known = ", ".join([self.map_frame, *sorted(self.static)])
        raise PlanningError(Status.INVALID_REQUEST,
                            f"{what} is in frame {frame_id!r}, which this node cannot transform "
                            f"(known frames: {known}; add a static transform parameter)")


def parse_static_frames(entries: Sequence[str]) -> dict:
    """Parse ``"frame_id x y yaw"`` strings (the frame's pose in the map frame)."""
    out = {}
    for e in entries:
        parts = e.split()
        if len(parts) != 4:
            raise ValueError(f"static frame {e!r} must be 'frame_id x y yaw'")
        out[parts[0]] = Pose2D(float(parts[1]), float(parts[2]), float(parts[3]))
    return out


def pose_to_2d(pose: Pose, what: str) -> Pose2D:
    """A geometry_msgs/Pose -> Pose2D; NaN/inf or a zero quaternion is INVALID_REQUEST."""
    p, q = pose.position, pose.orientation
    for name, v in (("x", p.x), ("y", p.y), ("z", p.z), ("qx", q.x), ("qy", q.y), ("qz", q.z), ("qw", q.w)):
        if not math.isfinite(v):
            raise PlanningError(Status.INVALID_REQUEST, f"{what}: {name} is {v!r}, must be finite")
    try:
        yaw = frames.quaternion_to_yaw(q.x, q.y, q.z, q.w)
    except ValueError as exc:
        raise PlanningError(Status.INVALID_REQUEST, f"{what}: {exc}") from None
    return Pose2D(p.x, p.y, yaw)


def request_from_msg(req, resolver: FrameResolver, default_start: Pose2D, defaults: dict) -> MotionRequest:
    """A GenerateMotion request (service or action goal) -> MotionRequest, in the map frame.

    Only parses: poses and frames (which the planner cannot know) raise PlanningError
    (INVALID_REQUEST) here; the planner validates the request itself. ``defaults``: text,
    duration, num_candidates for the fields left at 0 / empty.
    """
    start = default_start
    if req.use_start:
        start = resolver.to_map(req.start.header.frame_id, pose_to_2d(req.start.pose, "start"), "start")
    goal = None
    kf_frame = resolver.map_frame
    if req.use_goal:
        goal = resolver.to_map(req.goal.header.frame_id, pose_to_2d(req.goal.pose, "goal"), "goal")
        kf_frame = req.goal.header.frame_id or resolver.map_frame
    keyframes = []
    for i, k in enumerate(req.keyframes):
        try:
            p = resolver.to_map(kf_frame, Pose2D(k.x, k.y, k.yaw if k.has_yaw else 0.0), f"keyframe {i}")
            keyframes.append(Keyframe(t=k.time_from_start, x=p.x, y=p.y, yaw=p.yaw if k.has_yaw else None))
        except PlanningError as exc:
            raise PlanningError(exc.status, f"keyframe {i}: {exc.message}") from None
    if goal is None and not keyframes:
        raise PlanningError(Status.INVALID_REQUEST, "the request has neither a goal (use_goal) nor keyframes")
    seed = None if int(req.seed) < 0 else int(req.seed)
    return MotionRequest(text=req.text or defaults["text"], start=start, goal=goal, keyframes=tuple(keyframes),
                         duration=float(req.duration) or float(defaults["duration"]),
                         num_candidates=int(req.num_candidates) or int(defaults["num_candidates"]), seed=seed,
                         use_goal_heading=bool(req.use_goal_heading) if req.use_goal else False)


def grid_from_msg(msg: OccupancyGridMsg) -> OccupancyGrid:
    """nav_msgs/OccupancyGrid -> the core's OccupancyGrid (validated there: sizes, values)."""
    info = msg.info
    origin = pose_to_2d(info.origin, "map origin")
    return OccupancyGrid(width=info.width, height=info.height, resolution=info.resolution, origin=origin,
                         data=np.asarray(msg.data, dtype=np.int8), frame_id=msg.header.frame_id or "map")


def grid_to_msg(grid: OccupancyGrid, stamp: Time) -> OccupancyGridMsg:
    msg = OccupancyGridMsg()
    msg.header.frame_id = grid.frame_id
    msg.header.stamp = stamp
    msg.info.map_load_time = stamp
    msg.info.width, msg.info.height, msg.info.resolution = grid.width, grid.height, float(grid.resolution)
    msg.info.origin = pose_from_2d(grid.origin)
    # array.array('b') goes into the message as it is (one copy of the cells, here); .tolist() took
    # seconds for big maps.
    data = array.array("b")
    data.frombytes(np.ascontiguousarray(grid.data, dtype=np.int8))
    msg.data = data
    return msg


def pose_from_2d(p: Pose2D, z: float = 0.0) -> Pose:
    qx, qy, qz, qw = frames.yaw_to_quaternion(p.yaw)
    return Pose(position=Point(x=float(p.x), y=float(p.y), z=float(z)),
                orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))


def duration_msg(seconds: float) -> Duration:
    sec = int(math.floor(seconds))
    return Duration(sec=sec, nanosec=int(round((seconds - sec) * 1e9)) % 1_000_000_000)


def _add_seconds(stamp: Time, seconds: float) -> Time:
    total = stamp.sec * 1_000_000_000 + stamp.nanosec + int(round(seconds * 1e9))
    return Time(sec=total // 1_000_000_000, nanosec=total % 1_000_000_000)


def path_from_result(result: MotionResult, frame_id: str, stamp: Time) -> Path:
    """The pelvis ground trajectory, one PoseStamped per frame stamped at start + i / 20 s."""
    path = Path()
    path.header.frame_id, path.header.stamp = frame_id, stamp
    for i, (x, y, yaw) in enumerate(np.asarray(result.root, dtype=np.float64)):
        ps = PoseStamped()
        ps.header.frame_id, ps.header.stamp = frame_id, _add_seconds(stamp, i / FPS)
        ps.pose = pose_from_2d(Pose2D(x, y, yaw), z=float(result.joints[i, 0, 2]) if len(result.joints) else 0.0)
        path.poses.append(ps)
    return path


def joints_from_result(result: MotionResult, frame_id: str, stamp: Time) -> MultiDOFJointTrajectory:
    """22 named joints; per frame, each joint's map-frame position and global rotation."""
    traj = MultiDOFJointTrajectory()
    traj.header.frame_id, traj.header.stamp = frame_id, stamp
    traj.joint_names = list(JOINT_NAMES)
    joints = np.asarray(result.joints, dtype=np.float64)
    rotations = np.asarray(result.rotations, dtype=np.float64).reshape(-1, len(JOINT_NAMES), 4)
    if len(rotations) != len(joints):
        raise ValueError(f"the result has {len(joints)} joint frames but {len(rotations)} rotation frames")
    quats = rotations[..., [1, 2, 3, 0]]  # the planner's wxyz -> ROS xyzw
    for i in range(len(joints)):
        pt = MultiDOFJointTrajectoryPoint()
        pt.time_from_start = duration_msg(i / FPS)
        for j in range(len(JOINT_NAMES)):
            t = Transform()
            t.translation.x, t.translation.y, t.translation.z = (float(v) for v in joints[i, j])
            t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w = (float(v) for v in quats[i, j])
            pt.transforms.append(t)
        traj.points.append(pt)
    return traj


def fill_plan(plan, result: MotionResult, frame_id: str, stamp: Time, request: Optional[MotionRequest]) -> None:
    """Fill a gmd_ros/MotionPlan message from a successful result."""
    goal = request.goal if request is not None else None
    plan.header.frame_id, plan.header.stamp = frame_id, stamp
    plan.text = result.text
    plan.fps = float(FPS)
    plan.path = path_from_result(result, frame_id, stamp)
    plan.joints = joints_from_result(result, frame_id, stamp)
    plan.planning_time = duration_msg(float(result.timings.get("total", 0.0)))
    plan.num_candidates = int(request.num_candidates) if request is not None else 1
    if goal is not None and len(result.root):
        end = result.root[-1]
        plan.goal_error = goal_error(result.root, goal)
        plan.heading_error = heading_error(float(end[2]), goal.yaw)
    else:
        plan.goal_error = plan.heading_error = -1.0
    plan.min_obstacle_distance = float(result.costs.get("min_clearance", math.inf))
    names = sorted(result.costs)
    plan.cost_names = names
    plan.cost_values = [float(result.costs[k]) for k in names]


def without_joints(plan):
    """A copy of a MotionPlan message without its joint sequence (the slim response)."""
    slim = type(plan)()
    for name in type(plan).get_fields_and_field_types():
        if name != "joints":
            setattr(slim, name, getattr(plan, name))
    slim.joints.header = plan.joints.header
    slim.joints.joint_names = plan.joints.joint_names
    return slim


# -- rviz markers ----------------------------------------------------------------------------------
_BONES = [(chain[i], chain[i + 1]) for chain in KINEMATIC_CHAIN for i in range(len(chain) - 1)]


def skeleton_marker(joints_frame: np.ndarray, frame_id: str, stamp: Time, ns: str, marker_id: int,
                    rgba=(0.1, 0.6, 1.0, 1.0), width: float = 0.03) -> Marker:
    """One pose (22, 3) as a LINE_LIST of bones."""
    m = Marker()
    m.header.frame_id, m.header.stamp = frame_id, stamp
    m.ns, m.id, m.type, m.action = ns, marker_id, Marker.LINE_LIST, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = width
    m.color.r, m.color.g, m.color.b, m.color.a = rgba
    for a, b in _BONES:
        m.points.append(Point(x=float(joints_frame[a, 0]), y=float(joints_frame[a, 1]), z=float(joints_frame[a, 2])))
        m.points.append(Point(x=float(joints_frame[b, 0]), y=float(joints_frame[b, 1]), z=float(joints_frame[b, 2])))
    return m


def ghost_markers(result: MotionResult, frame_id: str, stamp: Time, every: int = 10) -> MarkerArray:
    """A strip of translucent skeletons every ``every`` frames plus the pelvis path line."""
    arr = MarkerArray()
    clear = Marker()
    clear.action = Marker.DELETEALL
    arr.markers.append(clear)
    joints = np.asarray(result.joints)
    for k, i in enumerate(range(0, len(joints), every)):
        arr.markers.append(skeleton_marker(joints[i], frame_id, stamp, "gmd_ghost", k,
                                           rgba=(0.6, 0.6, 0.6, 0.35), width=0.02))
    line = Marker()
    line.header.frame_id, line.header.stamp = frame_id, stamp
    line.ns, line.id, line.type, line.action = "gmd_path", 0, Marker.LINE_STRIP, Marker.ADD
    line.pose.orientation.w = 1.0
    line.scale.x = 0.03
    line.color.r, line.color.g, line.color.b, line.color.a = 1.0, 0.5, 0.0, 1.0
    for x, y, _ in np.asarray(result.root):
        line.points.append(Point(x=float(x), y=float(y), z=0.02))
    arr.markers.append(line)
    return arr


# -- Nav2 ------------------------------------------------------------------------------------------
# The nav2_msgs/ComputePathToPose result code of each status (by constant name; a nav2_msgs without
# that constant gets its UNKNOWN).
NAV2_ERRORS = {Status.OK: "NONE", Status.START_OUTSIDE_MAP: "START_OUTSIDE_MAP",
               Status.GOAL_OUTSIDE_MAP: "GOAL_OUTSIDE_MAP", Status.START_OCCUPIED: "START_OCCUPIED",
               Status.GOAL_OCCUPIED: "GOAL_OCCUPIED", Status.TIMEOUT: "TIMEOUT",
               Status.NO_VALID_PLAN: "NO_VALID_PATH", Status.INVALID_REQUEST: "UNKNOWN", Status.NO_MAP: "UNKNOWN",
               Status.BUSY: "UNKNOWN", Status.CANCELED: "UNKNOWN", Status.MODEL_ERROR: "UNKNOWN",
               Status.UNKNOWN: "UNKNOWN"}


def fill_nav2_result(res, result: MotionResult, plan) -> None:
    """A nav2_msgs ComputePathToPose result: the pelvis path of ``plan`` (a MotionPlan, None when
    the plan failed), the planning time and the error code (and message, where the message has one)."""
    if plan is not None:
        res.path = plan.path
    res.planning_time = duration_msg(float(result.timings.get("total", 0.0)))
    res.error_code = int(getattr(type(res), NAV2_ERRORS.get(result.status, "UNKNOWN"), getattr(type(res), "UNKNOWN", 1)))
    if hasattr(res, "error_msg"):
        res.error_msg = "" if result.ok else result.message

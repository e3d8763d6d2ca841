"""The gmd_ros planner node: a thin ROS 2 shell over :class:`gmd_ros.planner.Planner`.

Topics (defaults; all relative names, so a namespace moves them):
  sub  map (nav_msgs/OccupancyGrid, reliable + transient local, depth 1, as map_server publishes)
  sub  goal_pose (geometry_msgs/PoseStamped, rviz "2D Goal Pose")
  sub  initialpose (geometry_msgs/PoseWithCovarianceStamped, rviz "2D Pose Estimate"): the next start
  pub  gmd/path (nav_msgs/Path), gmd/joints (trajectory_msgs/MultiDOFJointTrajectory),
       gmd/plan (gmd_ros/MotionPlan), gmd/markers (ghost strip + path), gmd/sdf (OccupancyGrid):
       transient local, so a late rviz still sees the last result
  pub  gmd/playback (visualization_msgs/MarkerArray): the skeleton replayed in real time at 20 Hz
  srv  generate_motion (gmd_ros/srv/GenerateMotion)
  act  plan_motion (gmd_ros/action/GenerateMotion): progress feedback, cancellable

Planning runs on one worker thread; at most ``max_queue`` requests wait behind the running one,
and any beyond that are answered BUSY at once.
"""
from __future__ import annotations

import dataclasses
import math
import threading
import time
from typing import Optional

import rclpy
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Path
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from gmd_ros.action import GenerateMotion as GenerateMotionAction
from gmd_ros.maps import SignedDistanceField
from gmd_ros.msg import MotionPlan
from gmd_ros.ros import convert
from gmd_ros.ros.joint_output import JointOutput
from gmd_ros.ros.worker import Busy, Job, PlanWorker
from gmd_ros.srv import GenerateMotion
from gmd_ros.types import MotionRequest, MotionResult, PlanningError, Pose2D, Status

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)

# Node parameters that are not planner settings: name -> default (types follow the defaults).
NODE_PARAMETERS = {
    "trajectory_model": "",          # '' = the embedded default (share/gmd_ros/models)
    "motion_model": "",
    "device": "cpu",
    "torch_threads": 1,              # intra-op threads; 2 threads on a 2-core box were ~70x slower (docs/benchmarks.md)
    "map_frame": "map",
    "static_frames": [""],           # "frame_id x y yaw" (the frame's pose in the map frame)
    "require_map": True,             # False: plan in open space until a map arrives
    "occupied_threshold": 65,
    "unknown_policy": "obstacle",    # 'obstacle' or 'free' for -1 cells
    "default_text": "a person walks forward",
    "default_duration": 6.0,
    "default_candidates": 4,
    "start_x": 0.0,
    "start_y": 0.0,
    "start_yaw": 0.0,
    "max_queue": 2,
    "plan_timeout": 60.0,            # seconds a service call waits for its plan
    "max_map_cells": 16_000_000,
    "max_text_length": 1000,
    "max_keyframes": 32,
    "publish_sdf": True,
    "playback": True,
    "robot": "none",                 # joint output: none, avatar, g1, h1 or a robot YAML path
}


# Planner settings the node sets through its own parameters instead (model paths, device).
_NOT_PARAMETERS = {"device", "model_dir", "trajectory_model_file", "motion_model_file"}


class GmdPlannerNode(Node):
    def __init__(self, planner=None, node_name: str = "gmd_planner", **kwargs):
        """``planner``: an object with ``plan(request, sdf, progress, should_cancel)``; by default the
        Planner is built from the model parameters (a bad checkpoint fails here, naming the file)."""
        super().__init__(node_name, **kwargs)
        from gmd_ros.planner import PlannerSettings

        for name, default in NODE_PARAMETERS.items():
            self.declare_parameter(name, default)
        # Every planner setting is a parameter "planner.<field>", default from the dataclass.
        self._settings_fields = []
        for f in dataclasses.fields(PlannerSettings):
            default = f.default if f.default is not dataclasses.MISSING else (
                f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
            if f.name in _NOT_PARAMETERS:
                continue
            if isinstance(default, (bool, int, float, str)):
                self.declare_parameter(f"planner.{f.name}", default)
                self._settings_fields.append(f.name)
        if int(self.p("torch_threads")) > 0:
            import torch

            torch.set_num_threads(int(self.p("torch_threads")))
        try:
            self._resolver = convert.FrameResolver(
                self.p("map_frame"), convert.parse_static_frames([e for e in self.p("static_frames") if e.strip()]))
            self._planner = planner if planner is not None else self._load_planner()
            self._joint_output = JointOutput(self, self.p("robot"), self._resolver.map_frame)
        except BaseException:
            # A half-built node stays registered with its context, whose shutdown would call
            # destroy_node() on it: release it now (bad checkpoint / static_frames at start-up).
            self._worker = None
            super().destroy_node()
            raise

        self._lock = threading.Lock()
        self._sdf: Optional[SignedDistanceField] = None
        self._map_error = "no map received yet"
        self._start = Pose2D(self.p("start_x"), self.p("start_y"), self.p("start_yaw"))
        self._last_result: Optional[MotionResult] = None
        self._playback_frame = 0
        self._worker = PlanWorker(max_queue=int(self.p("max_queue")))

        self._serve_group = ReentrantCallbackGroup()
        self._topic_group = MutuallyExclusiveCallbackGroup()
        self.pub_path = self.create_publisher(Path, "gmd/path", LATCHED)
        self.pub_joints = self.create_publisher(MultiDOFJointTrajectory, "gmd/joints", LATCHED)
        self.pub_plan = self.create_publisher(MotionPlan, "gmd/plan", LATCHED)
        self.pub_markers = self.create_publisher(MarkerArray, "gmd/markers", LATCHED)
        self.pub_sdf = self.create_publisher(OccupancyGridMsg, "gmd/sdf", LATCHED)
        self.pub_playback = self.create_publisher(MarkerArray, "gmd/playback", 10)
        self.create_subscription(OccupancyGridMsg, "map", self._on_map, LATCHED,
                                 callback_group=self._topic_group)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal_pose, 10,
                                 callback_group=self._serve_group)
        self.create_subscription(PoseWithCovarianceStamped, "initialpose", self._on_initial_pose, 10,
                                 callback_group=self._topic_group)
        self.create_service(GenerateMotion, "generate_motion", self._on_service, callback_group=self._serve_group)
        self._action = ActionServer(self, GenerateMotionAction, "plan_motion", execute_callback=self._on_action,
                                    goal_callback=lambda _goal: GoalResponse.ACCEPT,
                                    cancel_callback=lambda _handle: CancelResponse.ACCEPT,
                                    callback_group=self._serve_group)
        if self.p("playback"):
            self.create_timer(0.05, self._on_playback, callback_group=self._topic_group)
        self.get_logger().info("gmd_planner ready: service 'generate_motion', action 'plan_motion'")

    # -- parameters ------------------------------------------------------------------------------
    def p(self, name: str):
        return self.get_parameter(name).value

    def planner_settings(self):
        """The PlannerSettings these parameters describe."""
        from gmd_ros.planner import PlannerSettings

        values = {n: self.p(f"planner.{n}") for n in self._settings_fields}
        return PlannerSettings(device=self.p("device"), **values)

    def _load_planner(self):
        from gmd_ros.planner import Planner

        return Planner.from_files(self.p("trajectory_model") or None, self.p("motion_model") or None,
                                  settings=self.planner_settings())

    # -- map ---------------------------------------------------------------------------------------
    def _on_map(self, msg: OccupancyGridMsg) -> None:
        cells = int(msg.info.width) * int(msg.info.height)
        try:
            if cells > int(self.p("max_map_cells")):
                raise PlanningError(Status.NO_MAP, f"map of {msg.info.width}x{msg.info.height} cells exceeds "
                                                   f"max_map_cells={self.p('max_map_cells')}")
            if msg.header.frame_id not in ("", self._resolver.map_frame):
                raise PlanningError(Status.NO_MAP, f"map frame {msg.header.frame_id!r} is not the map_frame "
                                                   f"parameter {self._resolver.map_frame!r}")
            grid = convert.grid_from_msg(msg)
            t0 = time.perf_counter()
            sdf = SignedDistanceField.from_grid(
                grid, occupied_threshold=int(self.p("occupied_threshold")), unknown=self.p("unknown_policy"),
                inflation=float(self.p("planner.body_radius")) if "body_radius" in self._settings_fields else 0.0)
            dt = time.perf_counter() - t0
        except Exception as exc:  # noqa: BLE001 -- a bad map never takes the node down
            message = exc.message if isinstance(exc, PlanningError) else f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"map rejected, keeping the previous one: {message}")
            with self._lock:
                if self._sdf is None:
                    self._map_error = f"the last map was rejected: {message}"
            return
        with self._lock:  # a plan in progress keeps the SDF object it started with
            self._sdf, self._map_error = sdf, ""
        self.get_logger().info(f"map {grid.width}x{grid.height} @ {grid.resolution} m -> SDF in {dt * 1e3:.0f} ms")
        if self.p("publish_sdf"):
            self.pub_sdf.publish(convert.grid_to_msg(sdf.to_grid(), self.get_clock().now().to_msg()))

    def _on_initial_pose(self, msg: PoseWithCovarianceStamped) -> None:
        try:
            pose = convert.pose_to_2d(msg.pose.pose, "initialpose")
            pose = self._resolver.to_map(msg.header.frame_id, pose, "initialpose")
        except PlanningError as exc:
            self.get_logger().error(f"initialpose ignored: {exc.message}")
            return
        with self._lock:
            self._start = pose
        self.get_logger().info(f"start set to ({pose.x:.2f}, {pose.y:.2f}, {pose.yaw:.2f})")

    # -- planning ----------------------------------------------------------------------------------
    def _defaults(self) -> dict:
        return {"text": self.p("default_text"), "duration": self.p("default_duration"),
                "num_candidates": self.p("default_candidates")}

    def _check_limits(self, req: MotionRequest) -> None:
        if len(req.text) > int(self.p("max_text_length")):
            raise PlanningError(Status.INVALID_REQUEST, f"text has {len(req.text)} characters, more than "
                                                        f"max_text_length={self.p('max_text_length')}")
        if len(req.keyframes) > int(self.p("max_keyframes")):
            raise PlanningError(Status.INVALID_REQUEST, f"{len(req.keyframes)} keyframes, more than "
                                                        f"max_keyframes={self.p('max_keyframes')}")

    def _to_request(self, msg) -> MotionRequest:
        with self._lock:
            start = self._start
        req = convert.request_from_msg(msg, self._resolver, start, self._defaults())
        self._check_limits(req)
        return req

    def _run_plan(self, req: MotionRequest, job: Job, progress=None) -> MotionResult:
        """Runs on the worker thread; the SDF is the one current when the plan starts."""
        with self._lock:
            sdf, map_error = self._sdf, self._map_error
        if sdf is None and self.p("require_map"):
            raise PlanningError(Status.NO_MAP, f"no map to plan on ({map_error})")
        t0 = time.perf_counter()
        result = self._planner.plan(req, sdf=sdf, progress=progress, should_cancel=job.cancel_requested.is_set)
        result.timings.setdefault("total", time.perf_counter() - t0)
        if result.ok:
            # the response reuses the published message: converting the joints (IK + 22 x T
            # transforms) is the node's costliest step after planning; once per plan is enough
            result.plan_msg = self._publish(result, req)
        return result

    def _submit_and_wait(self, req: MotionRequest, progress=None, job_box: Optional[list] = None) -> MotionResult:
        """Plan on the worker; always returns a MotionResult (errors become a status)."""
        try:
            job = self._worker.submit(lambda j: self._run_plan(req, j, progress))
            if job_box is not None:
                job_box.append(job)
            try:
                return job.wait(timeout=float(self.p("plan_timeout")))
            except TimeoutError:
                job.cancel()
                return MotionResult(Status.TIMEOUT, f"no plan within plan_timeout={self.p('plan_timeout')} s")
        except Busy as exc:
            return MotionResult(Status.BUSY, str(exc))
        except PlanningError as exc:
            return MotionResult(exc.status, exc.message)
        except Exception as exc:  # noqa: BLE001 -- the node answers every request
            self.get_logger().error(f"planning failed: {type(exc).__name__}: {exc}")
            return MotionResult(Status.UNKNOWN, f"internal error: {type(exc).__name__}: {exc}")

    def _answer(self, msg, response):
        """Fill a service response / action result from a request message."""
        try:
            req = self._to_request(msg)
        except PlanningError as exc:
            result, req = MotionResult(exc.status, exc.message), None
        else:
            result = self._submit_and_wait(req)
        self._fill_response(response, result, req)
        return response

    def _fill_response(self, response, result: MotionResult, req: Optional[MotionRequest]) -> None:
        response.success = result.ok
        response.error_code = int(result.status)
        response.error_msg = result.message
        if result.ok:
            plan = getattr(result, "plan_msg", None)
            if plan is not None:
                response.plan = plan
            else:
                convert.fill_plan(response.plan, result, self._resolver.map_frame,
                                  self.get_clock().now().to_msg(), req)
        else:
            self.get_logger().warning(f"request failed: {result.status.name}: {result.message}")

    def _on_service(self, request, response):
        try:
            return self._answer(request, response)
        except Exception as exc:  # noqa: BLE001 -- never let an exception escape a callback
            response.success, response.error_code = False, int(Status.UNKNOWN)
            response.error_msg = f"internal error: {type(exc).__name__}: {exc}"
            return response

    def _on_action(self, goal_handle):
        result_msg = GenerateMotionAction.Result()
        try:
            req = self._to_request(goal_handle.request)
        except PlanningError as exc:
            self._fill_response(result_msg, MotionResult(exc.status, exc.message), None)
            goal_handle.abort()
            return result_msg

        def progress(fraction: float, stage: str = "") -> None:
            fb = GenerateMotionAction.Feedback(progress=float(fraction), stage=str(stage))
            goal_handle.publish_feedback(fb)

        jobs: list = []
        watcher_stop = threading.Event()

        def watch_cancel():  # forwards the client's cancel request to the running job
            while not watcher_stop.wait(0.02):
                if goal_handle.is_cancel_requested and jobs:
                    jobs[0].cancel()
                    return

        watcher = threading.Thread(target=watch_cancel, daemon=True)
        watcher.start()
        try:
            result = self._submit_and_wait(req, progress=progress, job_box=jobs)
        finally:
            watcher_stop.set()
        self._fill_response(result_msg, result, req)
        if result.status == Status.CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif result.ok:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result_msg

    def _on_goal_pose(self, msg: PoseStamped) -> None:
        """rviz's 2D Goal Pose: plan from the current start with the default text, publish the result."""
        try:
            goal = self._resolver.to_map(msg.header.frame_id, convert.pose_to_2d(msg.pose, "goal_pose"), "goal_pose")
            with self._lock:
                start = self._start
            req = MotionRequest(text=self.p("default_text"), start=start, goal=goal,
                                duration=float(self.p("default_duration")),
                                num_candidates=int(self.p("default_candidates")))
        except PlanningError as exc:
            self.get_logger().error(f"goal_pose ignored: {exc.message}")
            return
        result = self._submit_and_wait(req)
        if not result.ok:
            self.get_logger().error(f"goal_pose: {result.status.name}: {result.message}")

    # -- output ------------------------------------------------------------------------------------
    def _publish(self, result: MotionResult, req: MotionRequest) -> MotionPlan:
        stamp = self.get_clock().now().to_msg()
        frame = self._resolver.map_frame
        plan = MotionPlan()
        convert.fill_plan(plan, result, frame, stamp, req)
        self.pub_path.publish(plan.path)
        self.pub_joints.publish(plan.joints)
        self.pub_plan.publish(plan)
        self.pub_markers.publish(convert.ghost_markers(result, frame, stamp))
        self._joint_output.publish_plan(result, stamp)
        end = result.root[-1]
        with self._lock:
            self._start = Pose2D(float(end[0]), float(end[1]), float(end[2]))
            self._last_result, self._playback_frame = result, 0
        return plan

    def _on_playback(self) -> None:
        with self._lock:
            result = self._last_result
            if result is None or not len(result.joints):
                return
            i = self._playback_frame % len(result.joints)
            self._playback_frame += 1
        arr = MarkerArray()
        arr.markers.append(convert.skeleton_marker(result.joints[i], self._resolver.map_frame,
                                                   self.get_clock().now().to_msg(), "gmd_playback", 0))
        self.pub_playback.publish(arr)
        self._joint_output.on_playback_tick(i)

    def destroy_node(self):
        if getattr(self, "_worker", None) is not None:
            self._worker.shutdown()
        return super().destroy_node()


def main(args=None) -> int:
    rclpy.init(args=args)
    try:
        node = GmdPlannerNode()
    except Exception as exc:  # a missing/corrupt checkpoint: a clear start-up error
        print(f"gmd_planner: failed to start: {exc}", flush=True)
        rclpy.try_shutdown()
        return 1
    executor = MultiThreadedExecutor(num_threads=int(node.p("max_queue")) + 4)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # rclpy's SIGINT handler shuts the context down; if that lands while the executor builds
        # its wait set, rclpy raises RCLError ("context is not valid") instead of
        # ExternalShutdownException. After a shutdown that is a clean exit; otherwise a real error.
        if rclpy.ok():
            raise
    finally:
        # Cancel the running plan first: executor.shutdown() waits for every callback, and a
        # service callback waits for its plan (up to plan_timeout).
        node._worker.shutdown()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

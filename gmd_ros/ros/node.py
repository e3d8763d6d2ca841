"""The gmd_ros planner node: a thin ROS 2 shell over :class:`gmd_ros.planner.Planner`.

Topics (defaults; all relative names, so a namespace moves them):
  sub  map (nav_msgs/OccupancyGrid, reliable + transient local, depth 1, as map_server publishes)
  sub  goal_pose (geometry_msgs/PoseStamped, rviz "2D Goal Pose")
  sub  initialpose (geometry_msgs/PoseWithCovarianceStamped, rviz "2D Pose Estimate"): the next start
  pub  gmd/path (nav_msgs/Path), gmd/joints (trajectory_msgs/MultiDOFJointTrajectory),
       gmd/plan (gmd_ros/MotionPlan), gmd/markers (ghost strip + path), gmd/sdf (OccupancyGrid):
       transient local, so a late rviz still sees the last result
  pub  gmd/playback (visualization_msgs/MarkerArray): the motion being played, at 20 Hz, each frame
       stamped with the time it plays; after its last frame the body stays there
  pub  gmd/replan_status (std_msgs/String): why the node replanned by itself, and how that went
  srv  generate_motion (gmd_ros/srv/GenerateMotion)
  act  plan_motion (gmd_ros/action/GenerateMotion): progress + stage feedback, cancellable

Live replanning (:mod:`gmd_ros.planning.continuation`): a plan that continues the motion being
played (``continue_motion`` in a request; a goal_pose while the body moves) starts at the frame the
playback will have reached when the plan is ready, from that frame's whole body, and every output
switches there (the plan's stamp is the time of that frame).  The node replans by itself toward the
goal being walked to when a new map puts an obstacle in the way of the part not yet played, and
every 1 / ``replan_rate`` s when that is set; a replan that fails keeps the motion if it is still
clear, else stops the body before the obstacle.

Planning runs on one worker thread; at most ``max_queue`` requests wait behind the running one,
and any beyond that are answered BUSY at once (an action goal is rejected). Parameters
(gmd_ros.ros.params) are validated on every set; accepted changes are applied on the worker
thread between plans. SIGINT/SIGTERM cancel the running plan and answer every request before
the node exits.
"""
from __future__ import annotations

import dataclasses
import gc
import signal
import threading
import time
from dataclasses import replace
from typing import Optional

import rclpy
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.time import Time
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from gmd_ros.action import GenerateMotion as GenerateMotionAction
from gmd_ros.maps import MapSettings, SignedDistanceField, sdf_from_grid
from gmd_ros.msg import MotionPlan
from gmd_ros.planning import continuation as cont
from gmd_ros.ros import convert, params
from gmd_ros.ros.params import NODE_PARAMETERS, PREFIX, ParameterError
from gmd_ros.ros.joint_output import JointOutput
from gmd_ros.ros.worker import Busy, Job, JobSlot, PlanWorker
from gmd_ros.srv import GenerateMotion
from gmd_ros.types import FPS, MotionRequest, MotionResult, PlanningError, Pose2D, Status

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)

# Service QoS: keep every request and reply until it is taken. With the default (keep last 10) a
# burst of more than 10 unread samples drops the oldest without an error. Clients that share one
# process need the same on their side (bench/load.py, README "Under load").
SERVICE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_ALL)

SHUTDOWN_MESSAGE = "the planner node is shutting down"
PERIODIC_MIN_LEFT = 1.5  # s of motion a periodic replan must leave to the new plan
MAX_TEXT_LENGTH = 1000  # characters; a longer text is refused
MAX_KEYFRAMES = 32  # a request with more keyframes is refused


@dataclasses.dataclass(frozen=True)
class Applied:
    """What a parameter set changes in the running node; applied on the worker between plans."""

    planner: object
    resolver: convert.FrameResolver
    map_settings: MapSettings  # how a map becomes the SDF
    torch_threads: int


class GmdPlannerNode(Node):
    def __init__(self, planner=None, node_name: str = "gmd_planner", **kwargs):
        """``planner``: a Planner (or an object with ``plan(request, sdf, progress, should_cancel)``
        and ``settings``); by default it is loaded from the model parameters (a bad checkpoint
        fails here, naming the file). Bad parameter values fail here, naming the parameter."""
        super().__init__(node_name, **kwargs)
        self._worker = None
        try:
            template = self._declare_parameters(planner)
            values = self._values()
            changed = [n for n, v in values.items() if v != self._defaults[n]]
            settings, _ = params.check(values, template, changed)
            if planner is None:
                planner = self._load_planner(settings)
            # a planner without settings (a test double) keeps its own; sets of planner.* are refused
            rebuild = hasattr(planner, "settings") and planner.settings != settings
            applied = self._prepare(values, changed, planner, rebuild)
            self._joint_output = JointOutput(self, self.p("robot"), applied.resolver.map_frame)
        except BaseException:
            # A half-built node stays registered with its context, whose shutdown would call
            # destroy_node() on it: release it now (bad checkpoint / parameter at start-up).
            super().destroy_node()
            raise
        self._lock = threading.Lock()
        self._goal_slots: dict = {}  # running action goal -> where its job arrives (cancels reach it)
        self._map_lock = threading.RLock()  # one map conversion at a time
        self._applied = applied
        self._planner = applied.planner
        self._resolver = applied.resolver
        self._set_torch_threads(applied.torch_threads)
        self._grid = None  # the last accepted map, converted again when its settings change
        self._sdf: Optional[SignedDistanceField] = None
        self._map_error = "no map received yet"
        self._start = Pose2D(self.p("start_x"), self.p("start_y"), self.p("start_yaw"))
        self._schedule = cont.Schedule()  # the motions played, each from its start time
        self._next_goal: Optional[MotionRequest] = None  # a goal_pose waiting for the planner
        self._plan_times = cont.PlanTimes()
        self._shutting_down = threading.Event()
        self._active = 0  # service/action callbacks running (answered before a shutdown ends)
        self._worker = PlanWorker(max_queue=int(self.p("max_queue")))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self._warm_up()  # before the interfaces appear: a client never waits on the warm-up
        self._create_interfaces()
        self.get_logger().info("gmd_planner ready: service 'generate_motion', action 'plan_motion'")


    def _warm_up(self) -> None:
        """Load the text encoders and run one small plan before saying ready, so that the first
        request costs what later ones do. A warm-up plan that fails is logged, not fatal: the models
        loaded, and each request still gets its own status."""
        warmup = getattr(self._planner, "warmup", None)
        if warmup is None:  # a planner stand-in (tests)
            return
        t0 = time.perf_counter()
        try:
            warmup(text=str(self.p("default_text")), num_candidates=int(self.p("default_candidates")))
            self.get_logger().info(f"warm-up plan took {time.perf_counter() - t0:.2f} s")
        except PlanningError as e:
            self.get_logger().warning(f"warm-up plan failed ({e.status.name}): {e.message}")
    def _create_interfaces(self) -> None:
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
        self.create_service(GenerateMotion, "generate_motion", self._on_service, qos_profile=SERVICE_QOS,
                            callback_group=self._serve_group)
        self._action = ActionServer(self, GenerateMotionAction, "plan_motion", execute_callback=self._on_action,
                                    goal_callback=self._on_goal_request,
                                    cancel_callback=self._on_cancel,
                                    callback_group=self._serve_group)
        self.pub_replan = self.create_publisher(String, "gmd/replan_status", 10)
        self._nav2 = self._serve_nav2()
        self._playback_timer = None
        if self.p("playback"):
            # its own group: a long map conversion never holds the playback up
            self._playback_timer = self.create_timer(1.0 / FPS, self._on_playback,
                                                     callback_group=MutuallyExclusiveCallbackGroup())
        self._replan_timer = None
        self._set_replan_rate(float(self.p("replan_rate")))

    # -- parameters ------------------------------------------------------------------------------
    def p(self, name: str):
        return self.get_parameter(name).value

    def _declare_parameters(self, planner):
        """Declare the node's and the planner's parameters; returns the PlannerSettings whose
        values are the planner parameters' defaults: the given planner's own settings, else the
        planner_config file."""
        self._defaults = {}
        for name, param in NODE_PARAMETERS.items():
            self._defaults[name] = param.default
            self.declare_parameter(name, param.default, params.descriptor(name, param))
        template = getattr(planner, "settings", None) if planner is not None else None
        if template is None:  # the node loads the planner: the planner_config file on the device parameter
            template = params.file_settings(self.p("planner_config"), self.p("device"))
        self._template = template
        for name, param in params.planner_parameters(template).items():
            self._defaults[name] = param.default
            self.declare_parameter(name, param.default, params.descriptor(name, param))
        return template

    def _values(self) -> dict:
        return {name: self.p(name) for name in self._defaults}

    def planner_settings(self):
        """The PlannerSettings the current parameter values describe."""
        return params.check(self._values(), self._template, [])[0]

    def _load_planner(self, settings):
        from gmd_ros.planner import Planner

        return Planner.from_files(self.p("trajectory_model") or None, self.p("motion_model") or None,
                                  settings=settings)

    def _prepare(self, values: dict, names, planner, rebuild: bool) -> Applied:
        """The node state ``values`` describe; raises ParameterError naming the parameter (one of
        ``names``, those being set, where the planner refuses the combination)."""
        settings, static = params.check(values, self._template, names)
        if rebuild:
            try:  # the same models with other settings (schedules respaced, spaces rebuilt)
                planner = type(planner)(planner.traj_model, planner.motion_model, settings)
            except (AttributeError, TypeError, ValueError) as exc:
                named = [n for n in names if n.startswith(PREFIX + ".")]
                raise ParameterError(named or [PREFIX], f"the planner cannot take these settings: {exc}") from None
        map_settings = MapSettings(int(values["occupied_threshold"]), values["unknown_policy"],
                                   float(values["body_radius"]))
        return Applied(planner=planner, resolver=convert.FrameResolver(values["map_frame"], static),
                       map_settings=map_settings,
                       torch_threads=int(values["torch_threads"]))

    def _on_set_parameters(self, changes) -> SetParametersResult:
        """Validate a ``ros2 param set``: the whole candidate configuration, refused with a reason
        naming the parameter. Accepted changes reach the planner between plans."""
        values = self._values()
        for prm in changes:
            values[prm.name] = prm.value
        names = [prm.name for prm in changes]
        try:
            rebuild = any(n.startswith(PREFIX + ".") for n in names)
            self._pending = self._prepare(values, names, self._applied.planner, rebuild)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, changes) -> None:
        applied = self._pending
        try:
            self._worker.run_between(lambda _job: self._apply(applied))
        except Busy:  # shutting down: nothing left to apply to
            pass
        for prm in changes:
            if prm.name == "replan_rate":
                self._set_replan_rate(float(prm.value))
        self.get_logger().info("parameters set: " + ", ".join(f"{p.name}={p.value!r}" for p in changes))

    def _set_replan_rate(self, rate: float) -> None:
        if self._replan_timer is not None:
            self.destroy_timer(self._replan_timer)
            self._replan_timer = None
        if rate > 0:
            self._replan_timer = self.create_timer(1.0 / rate, self._on_replan_timer, callback_group=self._topic_group)

    def _apply(self, applied: Applied) -> None:
        """On the worker thread, between plans."""
        previous, self._applied = self._applied, applied
        self._planner, self._resolver = applied.planner, applied.resolver
        if applied.torch_threads != previous.torch_threads:
            self._set_torch_threads(applied.torch_threads)
        if applied.map_settings != previous.map_settings:
            with self._map_lock:  # the latest map: one arriving now waits, then uses the new settings
                with self._lock:
                    grid = self._grid
                if grid is not None:
                    self._convert_map(grid)

    @staticmethod
    def _set_torch_threads(n: int) -> None:
        if n > 0:
            import torch

            torch.set_num_threads(n)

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
        except Exception as exc:  # noqa: BLE001 -- a bad map never takes the node down
            self._map_rejected(exc)
            return
        self._convert_map(grid)

    def _convert_map(self, grid) -> None:
        """The SDF of ``grid`` with the applied map settings; a plan in progress keeps its own.
        Conversions take turns, so a map and a settings change never overwrite each other's SDF."""
        with self._map_lock:
            try:
                t0 = time.perf_counter()
                with self._lock:
                    previous = self._sdf
                sdf = sdf_from_grid(grid, self._applied.map_settings, previous)
                dt = time.perf_counter() - t0
            except Exception as exc:  # noqa: BLE001
                self._map_rejected(exc)
                return
            with self._lock:
                self._grid, self._sdf, self._map_error = grid, sdf, ""
        how = "SDF" if sdf.previous is None else f"SDF updated around {sdf.changed_cells} changed cells"
        self.get_logger().info(f"map {grid.width}x{grid.height} @ {grid.resolution:.4g} m -> {how} in "
                               f"{dt * 1e3:.0f} ms")
        blocked = self._blocked_frame(sdf)
        if blocked is not None:
            self._replan(f"the new map blocks the motion being played at its frame {blocked}")
        if self.p("publish_sdf"):
            self.pub_sdf.publish(convert.grid_to_msg(sdf.to_grid(), self.get_clock().now().to_msg()))

    def _map_rejected(self, exc: Exception) -> None:
        message = exc.message if isinstance(exc, PlanningError) else f"{type(exc).__name__}: {exc}"
        self.get_logger().error(f"map rejected, keeping the previous one: {message}")
        with self._lock:
            if self._sdf is None:
                self._map_error = f"the last map was rejected: {message}"

    def _on_initial_pose(self, msg: PoseWithCovarianceStamped) -> None:
        try:
            pose = convert.pose_to_2d(msg.pose.pose, "initialpose")
            pose = self._resolver.to_map(msg.header.frame_id, pose, "initialpose")
        except PlanningError as exc:
            self.get_logger().error(f"initialpose ignored: {exc.message}")
            return
        with self._lock:
            self._start = pose
            self._schedule.clear()  # the body stands there now: nothing to continue
        self.get_logger().info(f"start set to ({pose.x:.2f}, {pose.y:.2f}, {pose.yaw:.2f})")

    # -- planning ----------------------------------------------------------------------------------
    def _defaults_for_requests(self) -> dict:
        return {"text": self.p("default_text"), "duration": self.p("default_duration"),
                "num_candidates": self.p("default_candidates")}

    def _check_limits(self, req: MotionRequest) -> None:
        """The node's own limits (the planner validates the rest of the request)."""
        if len(req.text) > MAX_TEXT_LENGTH:
            raise PlanningError(Status.INVALID_REQUEST, f"text has {len(req.text)} characters, more than "
                                                        f"{MAX_TEXT_LENGTH}")
        if len(req.keyframes) > MAX_KEYFRAMES:
            raise PlanningError(Status.INVALID_REQUEST, f"{len(req.keyframes)} keyframes, more than {MAX_KEYFRAMES}")

    def _to_request(self, msg) -> MotionRequest:
        if msg.use_start and msg.continue_motion:
            raise PlanningError(Status.INVALID_REQUEST, "use_start and continue_motion exclude each other: a plan "
                                                        "that continues the motion being played starts on it")
        with self._lock:
            start = self._start
        req = convert.request_from_msg(msg, self._resolver, start, self._defaults_for_requests())
        self._check_limits(req)
        return req

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _run_plan(self, req: MotionRequest, job: Job, progress=None, continue_motion: bool = False,
                  route_duration: bool = False, before: Optional[int] = None):
        """On the worker thread: ``(result, plan message or None)``; the SDF and the planner are
        the ones current when the plan starts.  ``continue_motion``: start on the motion being
        played where it will be when the plan is expected to be ready (the quickest of the recent
        planning times, :class:`~gmd_ros.planning.continuation.PlanTimes`), and switch to it there; a
        plan ready too late for that is made once more from where the body is then.
        ``route_duration``: then last as long as the route needs, not ``req.duration``.
        ``before``: the frame of the motion being played the switch must come before (an obstacle
        is there); a plan that would switch later is answered TIMEOUT."""
        with self._lock:
            sdf, map_error = self._sdf, self._map_error
        if sdf is None and self.p("require_map"):
            raise PlanningError(Status.NO_MAP, f"no map to plan on ({map_error})")
        expected = None
        for _attempt in range(2):  # the second expects what the first took
            t = time.perf_counter()
            result, plan, again = self._plan_once(req, job, sdf, progress, continue_motion, route_duration,
                                                  before, expected)
            if not again:
                break
            expected = time.perf_counter() - t
        return result, plan

    def _plan_once(self, req, job, sdf, progress, continue_motion, route_duration, before, expected=None):
        """One plan of :meth:`_run_plan`: ``(result, plan message or None, whether to try again)``;
        ``expected``: the seconds it will take (default: :class:`~gmd_ros.planning.continuation.PlanTimes`)."""
        with self._lock:
            playing = self._schedule.newest() if continue_motion else None
        planner, frame = self._planner, self._resolver.map_frame
        t0 = time.perf_counter()
        k = None
        if playing is not None:
            last = playing.frames - 1
            if expected is None:
                expected = self._plan_times.expect(req.num_candidates)
            k = cont.switch_frame(playing, self._now() + expected)
            if k is None:  # the motion ends before the plan is ready: it goes on from its last frame
                k = last
            req = cont.continued_request(req, playing, k)
            if route_duration:  # as short as the planner allows: it lengthens it to what the route needs
                req = replace(req, duration=self._shortest_duration())
        result = planner.plan(req, sdf=sdf, progress=progress, should_cancel=job.cancel_requested.is_set)
        result.timings.setdefault("total", time.perf_counter() - t0)
        start_time = self._now()
        if result.ok:  # per segment: a replan is mostly one
            self._plan_times.record(req.num_candidates, (time.perf_counter() - t0) / result.costs.get("segments", 1))
        at = None
        if result.ok and k is not None:
            at = last if k == last else max(k, playing.frame_at(self._now()) + cont.SWITCH_SLACK)
            if before is not None and at >= before:
                return MotionResult(Status.TIMEOUT, f"the plan was ready too late to switch before the obstacle "
                                                    f"(at frame {at}, the obstacle at {before})",
                                    timings=result.timings), None, False
            if at - k > cont.MAX_LATE:  # taken later, the two motions have parted: plan again from there
                self.get_logger().info(f"plan ready {at - k} frames too late to take over the motion being played: "
                                       f"planning again from where the body is")
                return MotionResult(Status.TIMEOUT, f"the plan was ready {at - k} frames too late to take over the "
                                                    f"motion being played", timings=result.timings), None, True
            try:
                spliced = cont.splice(playing, k, result, at)
            except ValueError:
                return MotionResult(Status.TIMEOUT, f"the plan was ready too late to take over the motion being "
                                                    f"played (made for its frame {k}, which has played)",
                                    timings=result.timings), None, True
            blocked = self._motion_blocked(spliced, sdf)
            if blocked is not None:  # the fade onto the new plan passes an obstacle: not published
                return MotionResult(Status.NO_VALID_PLAN, f"the join onto the new plan touches an obstacle at its "
                                                          f"frame {blocked}", timings=result.timings), None, True
            late = f", {at - k} frames later than planned" if at > k else ""
            spliced.message += f"; goes on from the last frame of the motion before it" if at == last else \
                f"; takes over the motion being played at its frame {at}{late}"
            result, start_time = spliced, max(playing.time_of(at), self._now() if at == last else 0.0)
        if not result.ok:
            return result, None, False
        stop = lambda: job.cancel_requested.is_set() or self._shutting_down.is_set()  # noqa: E731
        prior = (playing, at) if at is not None else None
        return result, self._publish(result, req, frame, stop, start_time, prior), False

    def _motion_blocked(self, result: MotionResult, sdf, start: int = 0) -> Optional[int]:
        """The first frame from ``start`` of ``result`` that ``sdf`` blocks by the plan's own rule
        (a motion being played on a newer map; a spliced one, whose fade the planner never saw),
        or None."""
        settings = getattr(self._planner, "settings", None)
        if sdf is None or settings is None:
            return None
        sel = settings.selection
        return cont.first_blocked_frame(result, sdf, sel.collision_margin,
                                        sel.body_margin if sel.whole_body else -float("inf"), start)

    def _shortest_duration(self) -> float:
        limits = getattr(getattr(self._planner, "settings", None), "limits", None)
        return limits.min_frames / FPS if limits is not None and limits.long_goals != "reject" \
            else float(self.p("default_duration"))

    def _submit_and_wait(self, req: MotionRequest, progress=None, job_box: Optional[list] = None,
                         continue_motion: bool = False, route_duration: bool = False):
        """Plan on the worker: ``(result, plan message or None)``; errors become a status."""
        t0 = time.perf_counter()
        try:
            job = self._worker.submit(lambda j: self._run_plan(req, j, progress, continue_motion, route_duration))
            if job_box is not None:
                job_box.append(job)
            try:
                return job.wait(timeout=float(self.p("plan_timeout")))
            except TimeoutError:
                job.cancel()
                result = MotionResult(Status.TIMEOUT, f"no plan within plan_timeout={self.p('plan_timeout')} s")
        except Busy as exc:
            result = MotionResult(Status.BUSY, str(exc))
        except PlanningError as exc:
            result = MotionResult(exc.status, exc.message)
        except Exception as exc:  # noqa: BLE001 -- the node answers every request
            self.get_logger().error(f"planning failed: {type(exc).__name__}: {exc}")
            result = MotionResult(Status.UNKNOWN, f"internal error: {type(exc).__name__}: {exc}")
        result.timings["total"] = time.perf_counter() - t0
        return result, None

    def _plan_message(self, msg, on_progress=None, job_box=None):
        """Parse and plan a request message: ``(result, plan message or None)``."""
        t0 = time.perf_counter()
        with self._lock:
            self._active += 1
        try:
            req = self._to_request(msg)
        except PlanningError as exc:
            return MotionResult(exc.status, exc.message, timings={"total": time.perf_counter() - t0}), None
        else:
            result, plan = self._submit_and_wait(req, on_progress, job_box, bool(msg.continue_motion))
            if self._shutting_down.is_set() and not result.ok:
                result.message = f"{SHUTDOWN_MESSAGE}: {result.message}"
            return result, plan
        finally:
            with self._lock:
                self._active -= 1

    def _fill_response(self, response, result: MotionResult, plan: Optional[MotionPlan], slim: bool) -> None:
        response.success = result.ok
        response.error_code = int(result.status)
        response.error_msg = result.message
        if plan is not None:
            response.plan = convert.without_joints(plan) if slim else plan
        else:
            response.plan.planning_time = convert.duration_msg(float(result.timings.get("total", 0.0)))
        if not result.ok:
            self.get_logger().warning(f"request failed: {result.status.name}: {result.message}")

    def _on_service(self, request, response):
        try:
            result, plan = self._plan_message(request)
            self._fill_response(response, result, plan, bool(request.omit_joints))
        except Exception as exc:  # noqa: BLE001 -- never let an exception escape a callback
            response.success, response.error_code = False, int(Status.UNKNOWN)
            response.error_msg = f"internal error: {type(exc).__name__}: {exc}"
        return response

    def _on_goal_request(self, _goal) -> GoalResponse:
        """Refuse a goal at once when the queue is full or the node is stopping (a goal accepted
        here can still be answered BUSY if other requests fill the queue before it runs)."""
        if self._shutting_down.is_set() or not self._worker.has_room():
            self.get_logger().warning("plan_motion goal rejected: the planner is busy or shutting down")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _goal_slot(self, goal_handle) -> JobSlot:
        with self._lock:
            return self._goal_slots.setdefault(bytes(goal_handle.goal_id.uuid), JobSlot())

    def _on_cancel(self, goal_handle) -> CancelResponse:
        """A client cancels an action goal: its job is cancelled at once (the sampler stops at its
        next step), or when it is queued if it is not yet."""
        self._goal_slot(goal_handle).cancel()
        return CancelResponse.ACCEPT

    def _on_action(self, goal_handle):
        def progress(fraction: float, stage: str = "") -> None:
            if self._shutting_down.is_set():
                return  # the feedback publisher may be gone already
            goal_handle.publish_feedback(GenerateMotionAction.Feedback(progress=float(fraction), stage=str(stage)))

        slot = self._goal_slot(goal_handle)
        try:
            result, plan = self._plan_message(goal_handle.request, progress, slot)
            result_msg = GenerateMotionAction.Result()
            self._fill_response(result_msg, result, plan, bool(goal_handle.request.omit_joints))
            if result.status == Status.CANCELED and slot.canceled:
                # the goal turns CANCELING once the cancel callback has returned
                end = time.monotonic() + 1.0
                while not goal_handle.is_cancel_requested and time.monotonic() < end:
                    time.sleep(0.005)
            if result.status == Status.CANCELED and goal_handle.is_cancel_requested:
                goal_handle.canceled()
            elif result.ok:
                goal_handle.succeed()
            else:
                goal_handle.abort()
        finally:
            with self._lock:
                self._goal_slots.pop(bytes(goal_handle.goal_id.uuid), None)
        return result_msg

    def _on_goal_pose(self, msg: PoseStamped) -> None:
        """rviz's 2D Goal Pose: plan to the clicked pose and heading with the default text, from
        the motion being played while the body moves (as long as the route needs), else from the
        current start; the result is published."""
        try:
            goal = self._resolver.to_map(msg.header.frame_id, convert.pose_to_2d(msg.pose, "goal_pose"), "goal_pose")
            with self._lock:
                start = self._start
            req = MotionRequest(text=self.p("default_text"), start=start, goal=goal,
                                duration=float(self.p("default_duration")),
                                num_candidates=int(self.p("default_candidates")), use_goal_heading=True)
        except PlanningError as exc:
            self.get_logger().error(f"goal_pose ignored: {exc.message}")
            return
        with self._lock:  # one goal job waits at a time, and plans the newest goal when it runs
            waiting, self._next_goal = self._next_goal is not None, req
        if waiting:
            self.get_logger().info("goal_pose: replaces the goal still waiting to be planned")
            return
        try:
            self._worker.submit(self._run_goal_pose)
        except Busy as exc:
            with self._lock:
                self._next_goal = None
            self.get_logger().error(f"goal_pose: BUSY: {exc}")

    def _run_goal_pose(self, job: Job) -> None:
        """On the worker: the newest goal_pose; nobody waits on it, so the outcome is logged."""
        with self._lock:
            req, self._next_goal = self._next_goal, None
        try:
            result, _plan = self._run_plan(req, job, continue_motion=True, route_duration=True)
        except PlanningError as exc:
            result = MotionResult(exc.status, exc.message)
        except Exception as exc:  # noqa: BLE001 -- logged, never lost
            result = MotionResult(Status.UNKNOWN, f"internal error: {type(exc).__name__}: {exc}")
        if not result.ok:
            self.get_logger().error(f"goal_pose: {result.status.name}: {result.message}")

    # -- Nav2 ---------------------------------------------------------------------------------------
    def _serve_nav2(self):
        """``compute_path_to_pose`` (nav2_msgs/action/ComputePathToPose) where nav2_msgs is
        installed, so a Nav2 behaviour tree can use this planner; None (and a log line) where not."""
        try:
            from nav2_msgs.action import ComputePathToPose
        except ImportError:
            self.get_logger().info("nav2_msgs is not installed: compute_path_to_pose (Nav2's ComputePathToPose) "
                                   "is not served")
            return None
        self._nav2_type = ComputePathToPose
        return ActionServer(self, ComputePathToPose, "compute_path_to_pose", execute_callback=self._on_nav2_goal,
                            goal_callback=self._on_goal_request, cancel_callback=lambda _h: CancelResponse.ACCEPT,
                            callback_group=self._serve_group)

    def _on_nav2_goal(self, goal_handle):
        """Nav2's ComputePathToPose: a plan to ``goal`` with the default text, from ``start`` when
        ``use_start``, else from the motion being played (or the current start); the result is the
        pelvis path, and the whole plan is published as for any request.  ``planner_id`` must be
        empty or "gmd"."""
        g = goal_handle.request
        result_msg = self._nav2_type.Result()
        try:
            if g.planner_id not in ("", "gmd"):
                raise PlanningError(Status.INVALID_REQUEST, f"planner_id {g.planner_id!r}: this server has "
                                                            f"only the planner 'gmd'")
            if len(getattr(g, "viapoints", ())):  # newer nav2_msgs only
                raise PlanningError(Status.INVALID_REQUEST, "viapoints are not supported (send them as "
                                                            "keyframes to generate_motion)")
            with self._lock:
                start = self._start
            if g.use_start:
                start = self._resolver.to_map(g.start.header.frame_id, convert.pose_to_2d(g.start.pose, "start"), "start")
            goal = self._resolver.to_map(g.goal.header.frame_id, convert.pose_to_2d(g.goal.pose, "goal"), "goal")
            req = MotionRequest(text=self.p("default_text"), start=start, goal=goal,
                                duration=float(self.p("default_duration")),
                                num_candidates=int(self.p("default_candidates")), use_goal_heading=True)
        except PlanningError as exc:
            result, plan = MotionResult(exc.status, exc.message), None
        else:
            result, plan = self._submit_and_wait(req, continue_motion=not g.use_start, route_duration=not g.use_start)
        convert.fill_nav2_result(result_msg, result, plan)
        if result.ok:
            goal_handle.succeed()
        else:
            self.get_logger().warning(f"compute_path_to_pose failed: {result.status.name}: {result.message}")
            goal_handle.abort()
        return result_msg

    # -- replanning --------------------------------------------------------------------------------
    def _blocked_frame(self, sdf) -> Optional[int]:
        """The first frame of the motion being played, from the one playing now, that ``sdf``
        blocks by the plan's own collision rule; None when clear (or nothing moves)."""
        with self._lock:
            now = self._schedule.at(self._now())
        settings = getattr(self._planner, "settings", None)
        if now is None or settings is None or not now[0].moving(self._now()):
            return None
        playing, frame = now
        return self._motion_blocked(playing.result, sdf, frame)

    def _on_replan_timer(self) -> None:
        """A periodic replan, when the planner is idle and the motion being played has more than
        :data:`PERIODIC_MIN_LEFT` s left after the frame a plan would switch at (a walk about to
        arrive is not planned again)."""
        with self._lock:
            playing = self._schedule.newest()
        if playing is None or not self._worker.idle():
            return
        k = cont.switch_frame(playing, self._now() + self._plan_times.expect(playing.request.num_candidates))
        if k is not None and (playing.frames - 1 - k) / FPS > PERIODIC_MIN_LEFT:
            self._replan("periodic replan (replan_rate)", quiet=True)

    def _replan(self, reason: str, quiet: bool = False) -> None:
        """Queue a replan toward the goal of the motion being played (nothing without one)."""
        with self._lock:
            playing = self._schedule.newest()
        if playing is None or playing.request.goal is None or not playing.moving(self._now()) \
                or self._shutting_down.is_set():
            return
        req = replace(playing.request, keyframes=(), lead_in=None, seed=None)
        try:
            self._worker.submit(lambda job: self._run_replan(req, job, reason, quiet))
        except Busy as exc:
            self._replan_status(f"{reason}: not replanned ({exc})", error=True)

    def _run_replan(self, req: MotionRequest, job: Job, reason: str, quiet: bool) -> None:
        """On the worker: the replan, else keep the motion if it is still clear, else stop before
        the obstacle, else hold the body at the last clear frame.  Nobody waits on this job:
        whatever goes wrong is logged here."""
        try:
            self._replan_steps(req, job, reason, quiet)
        except Exception as exc:  # noqa: BLE001 -- logged, never lost
            self._replan_status(f"{reason}: replan failed: internal error: {type(exc).__name__}: {exc}", error=True)

    def _attempt(self, req: MotionRequest, job: Job, before: Optional[int]) -> MotionResult:
        try:
            return self._run_plan(req, job, continue_motion=True, route_duration=True, before=before)[0]
        except PlanningError as exc:
            return MotionResult(exc.status, exc.message)

    def _replan_steps(self, req: MotionRequest, job: Job, reason: str, quiet: bool) -> None:
        with self._lock:
            sdf, playing = self._sdf, self._schedule.newest()
        blocked = self._blocked_frame(sdf)
        k = cont.switch_frame(playing, self._now() + self._plan_times.expect(req.num_candidates))
        if blocked is not None and (k is None or k >= blocked):  # a new route would start past the obstacle
            result = MotionResult(Status.NO_VALID_PLAN, "the obstacle is nearer than a plan takes")
        else:
            result = self._attempt(req, job, blocked)
        if result.ok:
            if not quiet:
                self._replan_status(f"{reason}: replanned ({result.message})")
            return
        blocked = self._blocked_frame(sdf)
        if blocked is None:
            self._replan_status(f"{reason}: replan failed ({result.status.name}: {result.message}); "
                                f"the motion being played is clear and goes on", error=not quiet)
            return
        with self._lock:
            playing = self._schedule.newest()
        # a stop is one candidate: the quickest plan there is
        first = cont.switch_frame(playing, self._now() + self._plan_times.expect(1))
        stop = cont.stop_goal(playing, blocked, first) if first is not None else None
        if stop is not None:
            stopped = self._attempt(replace(req, goal=stop, use_goal_heading=True, num_candidates=1), job, blocked)
            if stopped.ok:
                self._replan_status(f"{reason}: no way on ({result.message}); the body stops "
                                    f"{cont.STOP_DISTANCE:g} m before the obstacle", error=True)
                return
        at = playing.frame_at(self._now()) + cont.SWITCH_SLACK
        last = max(blocked - 1, at + 1)
        slowed = cont.brake(playing, at, last)
        self._publish(slowed, playing.request, self._resolver.map_frame, None, playing.time_of(at), (playing, at))
        self._replan_status(f"{reason}: no way on ({result.message}) and no time to plan a stop; the "
                            f"motion slows down along its path to a stop at its frame {last}, before the obstacle",
                            error=True)

    def _replan_status(self, text: str, error: bool = False) -> None:
        # one call site per severity: rclpy refuses a call site whose severity changes
        if error:
            self.get_logger().error(text)
        else:
            self.get_logger().info(text)
        if not self._shutting_down.is_set():
            self.pub_replan.publish(String(data=text))

    # -- output ------------------------------------------------------------------------------------
    def _publish(self, result: MotionResult, req: MotionRequest, frame: str, should_cancel=None,
                 start_time: Optional[float] = None, prior=None) -> MotionPlan:
        """Publish a plan on every output topic, stamped with ``start_time`` (when its first frame
        plays; default now), and play it from then on; returns its MotionPlan (built once per
        plan).  ``prior``: ``(playing, frame)`` when it takes over ``playing`` at that frame.  The
        joint output runs first, so its figures are in the plan's costs; where it fails (or is
        cancelled by ``should_cancel``) the result's message says why."""
        start_time = self._now() if start_time is None else start_time
        stamp = _time_msg(start_time)
        prior_seq = (prior[0].joint_sequence, prior[1]) if prior is not None else None
        seq, failed = self._joint_output.publish_plan(result, stamp, should_cancel, prior_seq)
        if failed:
            if self._shutting_down.is_set():
                failed = f"{failed} ({SHUTDOWN_MESSAGE})"
            result.message = f"{result.message}; {failed}"
        plan = MotionPlan()
        convert.fill_plan(plan, result, frame, stamp, req)
        self.pub_path.publish(plan.path)
        self.pub_joints.publish(plan.joints)
        self.pub_plan.publish(plan)
        self.pub_markers.publish(convert.ghost_markers(result, frame, stamp))
        end = result.root[-1]
        with self._lock:
            self._start = Pose2D(float(end[0]), float(end[1]), float(end[2]))
            self._schedule.add(cont.Playing(result, start_time, req, seq), self._now())
        return plan

    def _on_playback(self) -> None:
        """The frame playing now, stamped with the time it plays (now, once the motion is over)."""
        now = self._now()
        with self._lock:
            current = self._schedule.at(now)
        if current is None:
            return
        playing, i = current
        stamp = _time_msg(min(playing.time_of(i), now) if playing.moving(now) else now)
        arr = MarkerArray()
        arr.markers.append(convert.skeleton_marker(playing.result.joints[i], self._resolver.map_frame,
                                                   stamp, "gmd_playback", 0))
        self.pub_playback.publish(arr)
        self._joint_output.publish_state(playing.joint_sequence, i, stamp)

    # -- shutdown ----------------------------------------------------------------------------------
    def begin_shutdown(self) -> None:
        """Stop planning: the running plan is cancelled and queued ones are answered, each with a
        shutdown message, while the node can still send them."""
        self._shutting_down.set()
        if getattr(self, "_playback_timer", None) is not None:
            self._playback_timer.cancel()
        if self._worker is not None:
            self._worker.shutdown()

    def shutting_down(self) -> bool:
        """Whether :meth:`begin_shutdown` has been called."""
        return self._shutting_down.is_set()

    def active_requests(self) -> int:
        """Service and action callbacks still running."""
        with self._lock:
            return self._active

    def destroy_node(self):
        if getattr(self, "_worker", None) is not None:
            self._worker.shutdown()
        return super().destroy_node()


def _time_msg(seconds: float):
    return Time(nanoseconds=int(round(seconds * 1e9))).to_msg()


def _spin_until_signal(node: GmdPlannerNode, executor) -> None:
    """Spin until SIGINT/SIGTERM, then answer the running requests before the context goes."""
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_a: stop.set())
    while not stop.is_set() and rclpy.ok(context=executor.context):
        executor.spin_once(timeout_sec=0.1)
    node.get_logger().info("shutting down")
    node.begin_shutdown()
    end = time.monotonic() + 3.0  # the cancelled plan's response or action result goes out
    while time.monotonic() < end and node.active_requests():
        executor.spin_once(timeout_sec=0.05)
    end = min(end, time.monotonic() + 0.3)  # an action result waits for the client's get_result
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)


def main(args=None) -> int:
    # The node handles SIGINT itself: rclpy's handler would shut the context down at once, and a
    # running action could then neither publish nor report its result.
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)  # parses --params-file
        node = GmdPlannerNode()
    except Exception as exc:  # a bad params file, checkpoint or parameter: a [FATAL] line, exit code 1
        rclpy.logging.get_logger("gmd_planner").fatal(f"failed to start: {exc}")
        rclpy.try_shutdown()
        return 1
    gc.freeze()  # what start-up built (models, modules) is never scanned again: no long collector pauses
    executor = MultiThreadedExecutor(num_threads=int(node.p("max_queue")) + 4)
    executor.add_node(node)
    try:
        _spin_until_signal(node, executor)
    except ExternalShutdownException:
        pass
    finally:
        node.begin_shutdown()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def exit_process(code: int) -> None:
    """End the process with ``code`` once the exit handlers have run (rclpy's logging among them),
    without the interpreter's teardown: freeing the models' memory object by object takes seconds on
    a busy machine, which launch would answer with SIGTERM."""
    import atexit
    import os
    import sys

    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    exit_process(main())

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
(:mod:`gmd_ros.ros.configuration`) are validated on every set; accepted changes are applied on the
worker thread between plans. Outputs are :mod:`gmd_ros.ros.outputs`; the process (start-up,
SIGINT/SIGTERM: the running plan is cancelled and every request answered before it exits) is
:mod:`gmd_ros.ros.lifecycle`.
"""
from __future__ import annotations

import threading
import time
from dataclasses import replace
from typing import Optional

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time

from gmd_ros.action import GenerateMotion as GenerateMotionAction
from gmd_ros.maps import SignedDistanceField, sdf_from_grid
from gmd_ros.msg import MotionPlan
from gmd_ros.planning import continuation as cont
from gmd_ros.ros import convert
from gmd_ros.ros.configuration import Applied, NodeParameters
from gmd_ros.ros.nav2 import Nav2Planner
from gmd_ros.ros.outputs import LATCHED, PlanOutputs
from gmd_ros.ros.replanning import Replanner
from gmd_ros.ros.worker import Busy, Job, JobSlot, PlanWorker
from gmd_ros.srv import GenerateMotion
from gmd_ros.types import FPS, MotionRequest, MotionResult, PlanningError, Pose2D, Status

# Service QoS: keep every request and reply until it is taken. With the default (keep last 10) a
# burst of more than 10 unread samples drops the oldest without an error. Clients that share one
# process need the same on their side (bench/load.py, README "Under load").
SERVICE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_ALL)

SHUTDOWN_MESSAGE = "the planner node is shutting down"
MAX_TEXT_LENGTH = 1000  # characters; a longer text is refused
MAX_KEYFRAMES = 32  # a request with more keyframes is refused


class GmdPlannerNode(Node):
    def __init__(self, planner=None, node_name: str = "gmd_planner", **kwargs):
        """``planner``: a Planner (or an object with ``plan(request, sdf, progress, should_cancel)``,
        which also takes ``on_segment`` for a plan that continues the motion being played, and
        ``settings``); by default it is loaded from the model parameters (a bad checkpoint
        fails here, naming the file). Bad parameter values fail here, naming the parameter."""
        super().__init__(node_name, **kwargs)
        self._worker = None
        try:
            self._config = NodeParameters(self, planner)
            applied = self._config.initial
            self.outputs = PlanOutputs(self, self.p("robot"), applied.resolver.map_frame)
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
        self._config.listen(self._on_parameters_set)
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
        self._nav2 = Nav2Planner(self, self._serve_group)
        self._playback_timer = None
        if self.p("playback"):
            # its own group: a long map conversion never holds the playback up
            self._playback_timer = self.create_timer(1.0 / FPS, self._on_playback,
                                                     callback_group=MutuallyExclusiveCallbackGroup())
        self._replanner = Replanner(self, self._topic_group)
        self._replanner.set_rate(float(self.p("replan_rate")))

    # -- parameters ------------------------------------------------------------------------------
    def p(self, name: str):
        return self.get_parameter(name).value

    def planner_settings(self):
        """The PlannerSettings the current parameter values describe."""
        return self._config.planner_settings()

    def _on_parameters_set(self, applied: Applied, changes) -> None:
        try:
            self._worker.run_between(lambda _job: self._apply(applied))
        except Busy:  # shutting down: nothing left to apply to
            pass
        for prm in changes:
            if prm.name == "replan_rate":
                self._replanner.set_rate(float(prm.value))
        self.get_logger().info("parameters set: " + ", ".join(f"{p.name}={p.value!r}" for p in changes))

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
        self._replanner.on_new_map(sdf)
        if self.p("publish_sdf"):
            self.outputs.publish_sdf(sdf, self.get_clock().now().to_msg())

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

    # -- requests ----------------------------------------------------------------------------------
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

    def goal_request(self, goal: Pose2D, start: Optional[Pose2D] = None) -> MotionRequest:
        """A request to ``goal`` and its heading with the default text, duration and candidates,
        from ``start`` (default: the current start)."""
        if start is None:
            with self._lock:
                start = self._start
        return MotionRequest(text=self.p("default_text"), start=start, goal=goal,
                             duration=float(self.p("default_duration")),
                             num_candidates=int(self.p("default_candidates")), use_goal_heading=True)

    def to_map_pose(self, stamped, what: str) -> Pose2D:
        """A geometry_msgs/PoseStamped as a pose in the map frame (PlanningError naming ``what``)."""
        return self._resolver.to_map(stamped.header.frame_id, convert.pose_to_2d(stamped.pose, what), what)

    # -- state the planning parts share (replanning, Nav2) ------------------------------------------
    def now_s(self) -> float:
        """The node clock's time, in seconds."""
        return self.get_clock().now().nanoseconds * 1e-9

    def current_sdf(self) -> Optional[SignedDistanceField]:
        with self._lock:
            return self._sdf

    def playing_at(self, t: float) -> Optional[tuple]:
        """``(playing, frame)`` of the motion playing at time ``t``, or None."""
        with self._lock:
            return self._schedule.at(t)

    def newest_playing(self) -> Optional[cont.Playing]:
        """The motion a plan that continues the body would continue, or None."""
        with self._lock:
            return self._schedule.newest()

    def expected_plan_time(self, num_candidates: int) -> float:
        return self._plan_times.expect(num_candidates)

    def worker_idle(self) -> bool:
        return self._worker.idle()

    def submit_job(self, fn) -> Job:
        """Queue ``fn(job)`` on the planning thread (Busy when the queue is full)."""
        return self._worker.submit(fn)

    # -- planning ---------------------------------------------------------------------------------

    def plan_on_worker(self, req: MotionRequest, job: Job, progress=None, continue_motion: bool = False,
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
        """One plan of :meth:`plan_on_worker`: ``(result, plan message or None, whether to try again)``;
        ``expected``: the seconds it will take (default: :class:`~gmd_ros.planning.continuation.PlanTimes`)."""
        playing = self.newest_playing() if continue_motion else None
        planner, frame = self._planner, self._resolver.map_frame
        t0 = time.perf_counter()
        if playing is not None:
            if expected is None:
                expected = self._plan_times.expect(req.num_candidates)
            k = cont.start_frame(playing, self.now_s() + expected)
            if before is not None and k >= before:  # it would start at the obstacle, or past it
                return MotionResult(Status.TIMEOUT, f"no time left to plan a switch before the obstacle (at frame "
                                                    f"{before}; a plan now would start at frame {k})"), None, False
            req = cont.continued_request(req, playing, k)
            if route_duration:  # as short as the planner allows: it lengthens it to what the route needs
                req = replace(req, duration=self._shortest_duration())
        stop = lambda: job.cancel_requested.is_set() or self._shutting_down.is_set()  # noqa: E731
        streamed = {}  # the switch made on the first segments of a plan in segments
        should_cancel = job.cancel_requested.is_set
        on_segment = None
        if playing is not None:  # a plan that can no longer take over in time stops at once
            should_cancel = lambda: job.cancel_requested.is_set() or (not streamed and cont.too_late(  # noqa: E731
                playing, k, self.now_s(), before))

            def on_segment(so_far):  # the switch need not wait for the segments after the first
                if streamed:
                    return
                taken = cont.take_over(playing, k, so_far, self.now_s(), before, lambda m: self.motion_blocked(m, sdf))
                if taken.frame is not None:
                    streamed.update(frame=taken.frame, start=taken.start_time)
                    self.publish(taken.result, req, stop, taken.start_time, (playing, taken.frame), frame)
        kwargs = {"on_segment": on_segment} if on_segment is not None else {}
        result = planner.plan(req, sdf=sdf, progress=progress, should_cancel=should_cancel, **kwargs)
        result.timings.setdefault("total", time.perf_counter() - t0)
        if result.ok:  # per segment: a replan is mostly one
            self._plan_times.record(req.num_candidates, (time.perf_counter() - t0) / result.costs.get("segments", 1))
        if streamed:
            return (*self._after_streamed(result, req, playing, k, streamed, stop, frame, sdf), False)
        start_time, prior = self.now_s(), None
        stopped_late = result.status == Status.CANCELED and not job.cancel_requested.is_set()
        if playing is not None and (result.ok or stopped_late):  # take_over says why a late one is not taken
            taken = cont.take_over(playing, k, result, self.now_s(), before, lambda m: self.motion_blocked(m, sdf))
            if taken.frame is None:
                if taken.again:
                    self.get_logger().info(f"{taken.result.message}: planning again from where the body is")
                return taken.result, None, taken.again
            result, start_time, prior = taken.result, taken.start_time, (playing, taken.frame)
        if not result.ok:
            return result, None, False
        return result, self.publish(result, req, stop, start_time, prior, frame), False

    def _after_streamed(self, result, req, playing, k, streamed, stop, frame, sdf):
        """A plan in segments whose first segments already took over ``playing`` at ``streamed``'s
        frame: the whole motion goes on from the same frame (its first frames are those already
        playing); if the later segments failed (or a join between them meets an obstacle), the
        body plays the segments it has and comes to a stop at their end
        (:func:`~gmd_ros.planning.continuation.brake`).  ``(result, plan)``."""
        if result.ok:
            whole = cont.splice(playing, k, result, streamed["frame"])
            hit = self.motion_blocked(whole, sdf)
            if hit is None:
                return whole, self.publish(whole, req, stop, streamed["start"], (playing, streamed["frame"]), frame)
            result = MotionResult(Status.NO_VALID_PLAN, f"the joins of the whole motion touch an obstacle at its frame "
                                                        f"{hit}", timings=result.timings)
        first = self.newest_playing()  # the first segments, playing
        at = cont.start_frame(first, self.now_s())
        if at < first.frames - 1:
            self.publish(cont.brake(first, at, first.frames - 1), req, stop, first.time_of(at), (first, at), frame)
        result.message += "; the segments planned before it play and stop at their end"
        self.get_logger().warning(f"goal not reached: {result.message}")
        return result, None

    def motion_blocked(self, result: MotionResult, sdf, start: int = 0) -> Optional[int]:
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

    def submit_and_wait(self, req: MotionRequest, progress=None, job_box: Optional[list] = None,
                         continue_motion: bool = False, route_duration: bool = False):
        """Plan on the worker: ``(result, plan message or None)``; errors become a status."""
        t0 = time.perf_counter()
        try:
            job = self._worker.submit(lambda j: self.plan_on_worker(req, j, progress, continue_motion, route_duration))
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
            result, plan = self.submit_and_wait(req, on_progress, job_box, bool(msg.continue_motion))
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
            req = self.goal_request(self.to_map_pose(msg, "goal_pose"))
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
            result, _plan = self.plan_on_worker(req, job, continue_motion=True, route_duration=True)
        except PlanningError as exc:
            result = MotionResult(exc.status, exc.message)
        except Exception as exc:  # noqa: BLE001 -- logged, never lost
            result = MotionResult(Status.UNKNOWN, f"internal error: {type(exc).__name__}: {exc}")
        if not result.ok:
            self.get_logger().error(f"goal_pose: {result.status.name}: {result.message}")

    # -- output ------------------------------------------------------------------------------------
    def publish(self, result: MotionResult, req: MotionRequest, should_cancel=None,
                start_time: Optional[float] = None, prior=None, frame: Optional[str] = None) -> MotionPlan:
        """Publish a plan on every output topic, stamped with ``start_time`` (when its first frame
        plays; default now), and play it from then on; returns its MotionPlan (built once per
        plan).  ``prior``: ``(playing, frame)`` when it takes over ``playing`` at that frame.  The
        joint output runs first, so its figures are in the plan's costs; where it fails (or is
        cancelled by ``should_cancel``) the result's message says why."""
        start_time = self.now_s() if start_time is None else start_time
        frame = self._resolver.map_frame if frame is None else frame
        stamp = _time_msg(start_time)
        prior_seq = (prior[0].joint_sequence, prior[1]) if prior is not None else None
        plan, seq, failed = self.outputs.publish_plan(result, req, frame, stamp, should_cancel, prior_seq)
        if failed:
            if self._shutting_down.is_set():
                failed = f"{failed} ({SHUTDOWN_MESSAGE})"
            result.message = f"{result.message}; {failed}"
        end = result.root[-1]
        with self._lock:
            self._start = Pose2D(float(end[0]), float(end[1]), float(end[2]))
            self._schedule.add(cont.Playing(result, start_time, req, seq), self.now_s())
        return plan

    def _on_playback(self) -> None:
        """The frame playing now, stamped with the time it plays (now, once the motion is over)."""
        now = self.now_s()
        current = self.playing_at(now)
        if current is None:
            return
        playing, i = current
        stamp = _time_msg(min(playing.time_of(i), now) if playing.moving(now) else now)
        self.outputs.publish_frame(playing.result, playing.joint_sequence, i, self._resolver.map_frame, stamp)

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

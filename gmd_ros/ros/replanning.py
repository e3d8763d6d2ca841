"""The planner node replanning by itself (:mod:`gmd_ros.planning.continuation` does the
continuing): when a new map blocks the part of the motion not yet played, and every
1 / ``replan_rate`` s.  A replan that fails keeps the motion if it is still clear, else stops the
body before the obstacle (a one-candidate plan), else slows the motion to a stop along its own
path.  Each outcome goes to the log and to gmd/replan_status."""
from __future__ import annotations

from dataclasses import replace
from typing import Optional

from gmd_ros.planning import continuation as cont
from gmd_ros.ros.worker import Busy, Job
from gmd_ros.types import FPS, MotionRequest, MotionResult, PlanningError, Status

PERIODIC_MIN_LEFT = 1.5  # s of motion a periodic replan must leave to the new plan


class Replanner:
    """Replanning for ``node`` (a :class:`~gmd_ros.ros.node.GmdPlannerNode`): its schedule of
    motions, its worker, its planning and publishing."""

    def __init__(self, node, callback_group):
        self._node = node
        self._group = callback_group
        self._timer = None

    def set_rate(self, rate: float) -> None:
        """Replan every 1 / ``rate`` s (0: never)."""
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None
        if rate > 0:
            self._timer = self._node.create_timer(1.0 / rate, self._on_timer, callback_group=self._group)

    def blocked_frame(self, sdf) -> Optional[int]:
        """The first frame of the motion being played, from the one playing now, that ``sdf``
        blocks by the plan's own collision rule; None when clear (or nothing moves)."""
        node = self._node
        now = node.now_s()
        current = node.playing_at(now)
        if current is None or not current[0].moving(now):
            return None
        playing, frame = current
        return node.motion_blocked(playing.result, sdf, frame)

    def on_new_map(self, sdf) -> None:
        blocked = self.blocked_frame(sdf)
        if blocked is not None:
            self.replan(f"the new map blocks the motion being played at its frame {blocked}")

    def _on_timer(self) -> None:
        """A periodic replan, when the planner is idle and the motion being played has more than
        :data:`PERIODIC_MIN_LEFT` s left after the frame a plan would switch at (a walk about to
        arrive is not planned again)."""
        node = self._node
        playing = node.newest_playing()
        if playing is None or not node.worker_idle():
            return
        k = cont.switch_frame(playing, node.now_s() + node.expected_plan_time(playing.request.num_candidates))
        if k is not None and (playing.frames - 1 - k) / FPS > PERIODIC_MIN_LEFT:
            self.replan("periodic replan (replan_rate)", quiet=True)

    def replan(self, reason: str, quiet: bool = False) -> None:
        """Queue a replan toward the goal of the motion being played (nothing without one)."""
        node = self._node
        playing = node.newest_playing()
        if playing is None or playing.request.goal is None or not playing.moving(node.now_s()) \
                or node.shutting_down():
            return
        req = replace(playing.request, keyframes=(), lead_in=None, seed=None)
        try:
            node.submit_job(lambda job: self._run(req, job, reason, quiet))
        except Busy as exc:
            self.status(f"{reason}: not replanned ({exc})", error=True)

    def _run(self, req: MotionRequest, job: Job, reason: str, quiet: bool) -> None:
        """On the worker.  Nobody waits on this job: whatever goes wrong is logged here."""
        try:
            self._steps(req, job, reason, quiet)
        except Exception as exc:  # noqa: BLE001 -- logged, never lost
            self.status(f"{reason}: replan failed: internal error: {type(exc).__name__}: {exc}", error=True)

    def _attempt(self, req: MotionRequest, job: Job, before: Optional[int]) -> MotionResult:
        try:
            return self._node.plan_on_worker(req, job, continue_motion=True, route_duration=True, before=before)[0]
        except PlanningError as exc:
            return MotionResult(exc.status, exc.message)

    def _steps(self, req: MotionRequest, job: Job, reason: str, quiet: bool) -> None:
        """The replan, else keep the motion if it is still clear, else a stop before the
        obstacle, else the motion slowed to a stop before it."""
        node = self._node
        sdf, playing = node.current_sdf(), node.newest_playing()
        blocked = self.blocked_frame(sdf)
        k = cont.switch_frame(playing, node.now_s() + node.expected_plan_time(req.num_candidates))
        if blocked is not None and (k is None or k >= blocked):  # a new route would start past the obstacle
            result = MotionResult(Status.NO_VALID_PLAN, "the obstacle is nearer than a plan takes")
        else:
            result = self._attempt(req, job, blocked)
        if result.ok:
            if not quiet:
                self.status(f"{reason}: replanned ({result.message})")
            return
        blocked = self.blocked_frame(sdf)
        if blocked is None:
            self.status(f"{reason}: replan failed ({result.status.name}: {result.message}); "
                        f"the motion being played is clear and goes on", error=not quiet)
            return
        playing = node.newest_playing()
        # a stop is one candidate: the quickest plan there is
        first = cont.switch_frame(playing, node.now_s() + node.expected_plan_time(1))
        stop = cont.stop_goal(playing, blocked, first) if first is not None else None
        if stop is not None:
            stopped = self._attempt(replace(req, goal=stop, use_goal_heading=True, num_candidates=1), job, blocked)
            if stopped.ok:
                self.status(f"{reason}: no way on ({result.message}); the body stops "
                            f"{cont.STOP_DISTANCE:g} m before the obstacle", error=True)
                return
        at = playing.frame_at(node.now_s()) + cont.SWITCH_SLACK
        last = max(blocked - 1, at + 1)
        node.publish(cont.brake(playing, at, last), playing.request, start_time=playing.time_of(at),
                     prior=(playing, at))
        self.status(f"{reason}: no way on ({result.message}) and no time to plan a stop; the motion slows "
                    f"down along its path to a stop at its frame {last}, before the obstacle", error=True)

    def status(self, text: str, error: bool = False) -> None:
        node = self._node
        # one call site per severity: rclpy refuses a call site whose severity changes
        if error:
            node.get_logger().error(text)
        else:
            node.get_logger().info(text)
        if not node.shutting_down():
            node.outputs.publish_status(text)

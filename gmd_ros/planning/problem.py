"""A request made ready for Algorithm 1, once: frames, keyframes in both frames, heading targets,
the noise generator, its route, and the goal terms and p2p reference built from them."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch

from .. import frames
from ..maps import DistanceMap
from ..goals import BodyObstacleGoal, HeadingGoal, KeyframeGoal, ObstacleGoal, TrajectoryGoal, WeightedSum, point_to_point
from ..motion.representation import yaw_to_heading
from ..route import RAMP_SECONDS, Route, coast_steps, ramp_profile
from ..types import FPS, MotionRequest, PlanningError, Pose2D, Status
from .settings import GoalSettings
from .turns import hold_frames, route_turns

__all__ = ["PlanProblem", "check_on_map"]


@dataclass
class PlanProblem:
    """One plan's targets.  ``kf_frames`` are the keyframe frames with the goal as a keyframe at
    the last frame; ``kf_xz`` (K, 2) float32 their points in the start's canonical frame and
    ``kf_xy`` (K, 2) float64 the map-frame points of those float32 targets (the route's anchors); ``head_frames``/``head_yaw`` the heading targets (local
    yaw, radians); ``generator`` seeds every draw of the plan."""

    request: MotionRequest
    start: Pose2D
    num_frames: int
    num_candidates: int
    kf_frames: list
    kf_xy: np.ndarray
    kf_xz: torch.Tensor
    head_frames: list
    head_yaw: list
    generator: torch.Generator
    route: Optional[Route] = None
    ramps: tuple = (True, True)
    follow_route: bool = False  # impute the reference at every step (the repair of a colliding batch)
    # without the shortcuts for speed: each candidate samples its own stage-1 path, and stage 2 has
    # classifier-free guidance at every step (a batch tried again after the quick one collided)
    careful: bool = False

    @property
    def free_end(self) -> bool:
        """Whether nothing holds the path's end: no goal, no route, no keyframe at the last frame."""
        return (self.request.goal is None and self.route is None
                and self.num_frames - 1 not in self.kf_frames)

    @property
    def quick(self) -> bool:
        """Whether the stages may take their shortcuts for speed (not a second try or a repair)."""
        return not (self.careful or self.follow_route)
    coast: Optional[float] = None  # after the last keyframe: None stands there; else metres it may coast on
    lead_in: Optional[np.ndarray] = None  # (n, 263) canonical features of the motion this plan continues, frames 0..n-1
    holds: tuple = (0, 0)  # frames the reference stands to turn on the spot at its start and end (planning.turns)

    @classmethod
    def from_request(cls, request: MotionRequest, route: Optional[Route] = None,
                     ramps: tuple = (True, True), coast: Optional[float] = None,
                     lead_in: Optional[np.ndarray] = None) -> "PlanProblem":
        start, T = request.start, request.num_frames
        kf_frames, kf_xy, head_frames, head_yaw = [], [], [], []
        for kf in request.keyframes:
            f = min(max(kf.frame(), 1), T - 1)
            kf_frames.append(f)
            kf_xy.append((kf.x, kf.y))
            if kf.yaw is not None:
                head_frames.append(f)
                head_yaw.append(float(frames.yaw_map_to_canonical(kf.yaw, start)))
        if request.goal is not None:
            if kf_frames and kf_frames[-1] == T - 1:
                kf_frames.pop(), kf_xy.pop()
            kf_frames.append(T - 1)
            kf_xy.append((request.goal.x, request.goal.y))
            if request.use_goal_heading:
                head_frames.append(T - 1)
                head_yaw.append(float(frames.yaw_map_to_canonical(request.goal.yaw, start)))
        xz = torch.as_tensor(frames.map_to_canonical(np.asarray(kf_xy, np.float64).reshape(-1, 2), start),
                             dtype=torch.float32)
        xy = frames.canonical_to_map(xz.double().numpy(), start)  # the targets as the sampler sees them
        g = torch.Generator()
        g.manual_seed(int(request.seed) if request.seed is not None else int(torch.seed() % (2 ** 63)))
        prob = cls(request, start, T, int(request.num_candidates), kf_frames, xy, xz, head_frames, head_yaw, g,
                   route, tuple(ramps), coast=coast, lead_in=lead_in)
        if prob.route_led:
            prob.holds = hold_frames(route_turns(request, route), prob.ramps, T)
        return prob

    @property
    def route_led(self) -> bool:
        """Whether a route leads the plan: a goal without keyframes of its own (its route on the map,
        else the straight line)."""
        return self.route is not None and not self.request.keyframes

    def goal(self, weights: GoalSettings, sdf: Optional[DistanceMap] = None, keyframes: bool = True,
             trajectory: Optional[torch.Tensor] = None, body: bool = False) -> Optional[WeightedSum]:
        """The weighted goal ``G(xz, heading[, joints])``: the stage-1 ``trajectory`` (stage 2), the
        keyframes (Eq. 12, unless ``keyframes=False``), the obstacles (Eq. 13; with ``body`` on every
        joint too) and the headings; None if empty."""
        w = weights
        terms = []
        if trajectory is not None and w.trajectory_weight:
            terms.append((w.trajectory_weight, TrajectoryGoal(trajectory)))
        if keyframes and self.kf_frames and w.keyframe_weight:
            terms.append((w.keyframe_weight, KeyframeGoal(self.kf_frames, self.kf_xz)))
        if sdf is not None and w.obstacle_weight:
            terms.append((w.obstacle_weight, ObstacleGoal(sdf, self.start, w.safe_distance)))
        if body and sdf is not None and w.body_obstacle_weight:
            terms.append((w.body_obstacle_weight, BodyObstacleGoal(sdf, self.start, w.body_safe_distance)))
        if self.head_frames and w.heading_weight:
            terms.append((w.heading_weight, HeadingGoal(self.head_yaw, self.head_frames)))
        return WeightedSum(terms) if terms else None

    def keyframe_error(self, xz: torch.Tensor) -> torch.Tensor:
        """(B,) the largest distance (m) of a candidate's root to its keyframes (0 without any)."""
        if not self.kf_frames:
            return torch.zeros(xz.shape[0])
        return KeyframeGoal(self.kf_frames, self.kf_xz).per_keyframe(xz).max(-1).values

    @property
    def ramp_frames(self) -> int:
        """Frames over which the walk speeds up at the start and slows down at the end."""
        return min(int(round(0.5 * RAMP_SECONDS * FPS)), self.num_frames // 4)

    @property
    def last_keyframe(self) -> Optional[int]:
        """The frame of the latest keyframe, when frames follow it (None: none does, or no keyframe)."""
        f = max(self.kf_frames) if self.kf_frames else None
        return f if f is not None and f < self.num_frames - 1 else None

    def reference(self) -> torch.Tensor:
        """The point-to-point trajectory (Sec. 5.2) through the start and the keyframes, (T, 2) canonical.

        Without a route it is the straight line. With one (the global route, :mod:`gmd_ros.route`)
        each leg follows the route between its keyframe times; where the whole walk starts (ends)
        it speeds up (slows down) over :attr:`ramp_frames`, elsewhere it keeps a constant pace.
        After the last keyframe it stands there (the published line) or, with :attr:`coast`, walks
        on along its last leg at that leg's pace and comes to rest at the end
        (:meth:`coast_frames`), as a walk to a goal beyond it would.  A walk to a goal stands
        :attr:`holds` frames at its start and end to turn on the spot (:mod:`gmd_ros.planning.turns`).
        """
        stop = self.coast_frames()
        line = self._legs(ramp_out=self.ramps[1] and stop is None)
        if stop is not None:
            f = self.last_keyframe
            s = torch.as_tensor(coast_steps(self.num_frames - f, stop, self.ramp_frames), dtype=line.dtype)
            line[f:] = line[f] + self._coast_step(line) * s[:, None]
        return line

    def _coast_step(self, line: torch.Tensor) -> torch.Tensor:
        """(2,) canonical metres per frame: the last leg's pace along the route's end direction."""
        f = self.last_keyframe
        end = self.route.points[-1]
        d = frames.map_to_canonical(np.stack([end, end + self.route.end_direction()]), self.start)
        return torch.as_tensor(d[1] - d[0], dtype=line.dtype) * (line[f] - line[f - 1]).norm()

    def coast_frames(self) -> Optional[int]:
        """Frames after the last keyframe until the coast is at rest: all of them, or fewer where
        :attr:`coast` metres do not suffice at the last leg's pace; None without a coast (or
        room for one step of it)."""
        f = self.last_keyframe
        if self.coast is None or f is None or self.route is None:
            return None
        speed = float(self._coast_step(self._legs(ramp_out=False)).norm())
        if speed <= 1e-6:  # the last leg does not move: nothing to coast on
            return None
        rest = self.num_frames - 1 - f
        for stop in range(rest, 0, -1):  # the longest coast that the free metres hold
            if speed * coast_steps(rest + 1, stop, self.ramp_frames)[-1] <= self.coast:
                return stop
        return None

    def _legs(self, ramp_out: bool) -> torch.Tensor:
        """The reference up to the last keyframe (constant after it); ``ramp_out``: the last leg
        slows down into it."""
        line = point_to_point(self.kf_frames, self.kf_xz, self.num_frames)
        route = self.route
        if route is None or len(route.anchors) != len(self.kf_frames) + 1:
            return line
        arc = route.arclength[list(route.anchors)]
        prev, n = 0, len(self.kf_frames)
        for k, f in enumerate(self.kf_frames):
            if f > prev:
                u = ramp_profile(f - prev + 1, self.ramps[0] and k == 0, ramp_out and k == n - 1,
                                 self.ramp_frames, (self.holds[0] if k == 0 else 0, self.holds[1] if k == n - 1 else 0))
                pts = frames.map_to_canonical(route.at(arc[k] + u * (arc[k + 1] - arc[k])), self.start)
                if k == 0:  # a piece's route starts at the cut, the plan where the last one ended: fade out
                    pts = pts - pts[:1] * (1.0 - u)[:, None]
                line[prev:f + 1] = torch.as_tensor(pts, dtype=line.dtype)
            prev = f
        return line

    def goal_heading(self, near) -> Optional[torch.Tensor]:
        """The model's heading value r (B,) for the goal yaw, or None without a goal heading.

        r and r + pi face the same way (yaw = -2 r): the one nearest to ``near`` (B,) is taken, so
        that an imputed goal heading continues the candidate's own turning instead of a spin.
        """
        if self.request.goal is None or not self.request.use_goal_heading or not self.head_frames \
                or self.head_frames[-1] != self.num_frames - 1:
            return None
        r = float(yaw_to_heading(np.float64(self.head_yaw[-1])))
        near = torch.as_tensor(near, dtype=torch.float32)
        return r + math.pi * torch.round((near - r) / math.pi)


def _check_point(sdf: DistanceMap, p, outside: Status, occupied: Status, what: str) -> None:
    xy = np.array([p.x, p.y], np.float64)
    if not bool(sdf.contains(xy)):
        raise PlanningError(outside, f"{what} ({p.x:.2f}, {p.y:.2f}) is outside the map")
    with torch.no_grad():
        d = float(sdf.query(torch.tensor(xy, dtype=torch.float32)))
    if d <= 0.0:
        unknown = bool(sdf.on_unknown_cell(xy))
        state = "on an unknown map cell (unknown cells count as obstacles)" if unknown else "occupied"
        raise PlanningError(occupied, f"{what} ({p.x:.2f}, {p.y:.2f}) is {state} "
                                      f"(inflated clearance {d:.2f} m)")


def check_on_map(request: MotionRequest, sdf: DistanceMap) -> None:
    """The start, goal and keyframes lie inside the map and outside the inflated obstacles."""
    _check_point(sdf, request.start, Status.START_OUTSIDE_MAP, Status.START_OCCUPIED, "start")
    if request.goal is not None:
        _check_point(sdf, request.goal, Status.GOAL_OUTSIDE_MAP, Status.GOAL_OCCUPIED, "goal")
    for k, kf in enumerate(request.keyframes):
        _check_point(sdf, kf, Status.GOAL_OUTSIDE_MAP, Status.GOAL_OCCUPIED, f"keyframe {k}")

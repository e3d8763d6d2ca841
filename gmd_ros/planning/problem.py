"""A request made ready for Algorithm 1, once: frames, keyframes in both frames, heading targets,
the noise generator, and the goal terms and p2p route built from them."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch

from .. import frames
from ..goals import HeadingGoal, KeyframeGoal, ObstacleGoal, TrajectoryGoal, WeightedSum, point_to_point
from ..types import MotionRequest, PlanningError, Pose2D, Status
from .settings import GoalSettings

__all__ = ["PlanProblem", "check_on_map"]


@dataclass
class PlanProblem:
    """One plan's targets.  ``kf_frames`` are the keyframe frames with the goal as a keyframe at
    the last frame; ``kf_xz`` (K, 2) float32 their points in the start's canonical frame and
    ``kf_xy`` (K, 2) float64 the map-frame points of those float32 targets (the route's anchors); ``head_frames``/``head_yaw`` the heading targets (local
    yaw, radians); ``generator`` seeds every draw of the plan."""

    request: MotionRequest
    start: Pose2D
    T: int
    B: int
    kf_frames: list
    kf_xy: np.ndarray
    kf_xz: torch.Tensor
    head_frames: list
    head_yaw: list
    generator: torch.Generator

    @classmethod
    def from_request(cls, request: MotionRequest) -> "PlanProblem":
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
        return cls(request, start, T, int(request.num_candidates), kf_frames, xy, xz, head_frames, head_yaw, g)

    def goal(self, weights: GoalSettings, sdf=None, keyframes: bool = True,
             trajectory: Optional[torch.Tensor] = None) -> Optional[WeightedSum]:
        """The weighted goal ``G(xz, heading)``: the stage-1 ``trajectory`` (stage 2), the keyframes
        (Eq. 12, unless ``keyframes=False``), the obstacles (Eq. 13) and the headings; None if empty."""
        w = weights
        terms = []
        if trajectory is not None and w.trajectory_weight:
            terms.append((w.trajectory_weight, TrajectoryGoal(trajectory)))
        if keyframes and self.kf_frames and w.keyframe_weight:
            terms.append((w.keyframe_weight, KeyframeGoal(self.kf_frames, self.kf_xz)))
        if sdf is not None and w.obstacle_weight:
            terms.append((w.obstacle_weight, ObstacleGoal(sdf, self.start, w.safe_distance)))
        if self.head_frames and w.heading_weight:
            terms.append((w.heading_weight, HeadingGoal(self.head_yaw, self.head_frames)))
        return WeightedSum(terms) if terms else None

    def keyframe_error(self, xz: torch.Tensor) -> torch.Tensor:
        """(B,) the largest distance (m) of a candidate's root to its keyframes (0 without any)."""
        if not self.kf_frames:
            return torch.zeros(xz.shape[0])
        return KeyframeGoal(self.kf_frames, self.kf_xz).per_keyframe(xz).max(-1).values

    def route(self, sdf=None) -> torch.Tensor:
        """The point-to-point trajectory (Sec. 5.2) through the start and the keyframes, (T, 2) canonical.

        Without a map it is the straight line. With a map each leg follows the shortest collision-free
        route on the inflated SDF (``SignedDistanceField.shortest_path``), walked at constant speed
        between the keyframe times. An unreachable keyframe is NO_VALID_PLAN.
        """
        line = point_to_point(self.kf_frames, self.kf_xz, self.T)
        if sdf is None or not hasattr(sdf, "shortest_path"):
            return line
        anchors = np.concatenate([[[self.start.x, self.start.y]], self.kf_xy])
        prev = 0
        for k, f in enumerate(self.kf_frames):
            poly = sdf.shortest_path(anchors[k], anchors[k + 1])
            if poly is None:
                raise PlanningError(Status.NO_VALID_PLAN,
                                    f"no collision-free route on the map from ({anchors[k][0]:.2f}, {anchors[k][1]:.2f}) "
                                    f"to ({anchors[k + 1][0]:.2f}, {anchors[k + 1][1]:.2f})")
            poly = frames.map_to_canonical(poly, self.start)
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly, axis=0), axis=1))])
            if f > prev and arc[-1] > 0:
                s = (np.arange(prev, f + 1) - prev) / (f - prev) * arc[-1]
                seg = np.stack([np.interp(s, arc, poly[:, 0]), np.interp(s, arc, poly[:, 1])], -1)
                line[prev:f + 1] = torch.as_tensor(seg, dtype=line.dtype)
            prev = f
        return line


def _check_point(sdf, p, outside: Status, occupied: Status, what: str) -> None:
    xy = np.array([p.x, p.y], np.float64)
    if hasattr(sdf, "contains") and not bool(sdf.contains(xy)):
        raise PlanningError(outside, f"{what} ({p.x:.2f}, {p.y:.2f}) is outside the map")
    with torch.no_grad():
        d = float(sdf(torch.tensor(xy, dtype=torch.float32)))
    if d <= 0.0:
        raise PlanningError(occupied, f"{what} ({p.x:.2f}, {p.y:.2f}) is occupied "
                                      f"(inflated clearance {d:.2f} m)")


def check_on_map(request: MotionRequest, sdf) -> None:
    """The start, goal and keyframes lie inside the map and outside the inflated obstacles."""
    _check_point(sdf, request.start, Status.START_OUTSIDE_MAP, Status.START_OCCUPIED, "start")
    if request.goal is not None:
        _check_point(sdf, request.goal, Status.GOAL_OUTSIDE_MAP, Status.GOAL_OCCUPIED, "goal")
    for k, kf in enumerate(request.keyframes):
        _check_point(sdf, kf, Status.GOAL_OUTSIDE_MAP, Status.GOAL_OCCUPIED, f"keyframe {k}")

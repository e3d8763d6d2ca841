"""Long goals: a human walks at most ~``max_speed`` m/s (a bare goal) and runs at most
~``max_keyframe_speed`` m/s (timed keyframes, which are the caller's schedule).  When the
straight-line distance through the keyframes/goal needs more time than ``duration`` gives at that
pace, the duration is extended (up to ``max_duration``); when even that is not enough, or the goal
lies beyond the model's reach, a bare goal is planned in segments: straight-line waypoints at the
reachable distance, each segment starting at the previous one's final pose, results concatenated
(``features`` are then per segment, each in its own canonical frame).

The reach: the model that places the root clamps x0 to ``clip_x0`` normalised units (+-6 as
published), so on each canonical ground axis it can put the root within the data mean +- that many
root stds (less 10 %)."""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Optional

import numpy as np

from .. import frames
from ..diffusion.sampling import ModelSpace
from ..types import MotionRequest, MotionResult, PlanningError, Pose2D, Status
from .settings import LimitSettings

__all__ = ["Reach", "split_request", "merge_segments"]


class Reach:
    """Where the root can be placed: ``bounds`` ``[(mean, half_width)]`` (m) per canonical ground
    axis (x, z), or None for a model without an x0 clamp (unbounded)."""

    def __init__(self, model, space: ModelSpace):
        clip = getattr(getattr(model, "config", None), "clip_x0", None)
        self.bounds = [(float(space.mean[c]), 0.9 * clip * float(space.std[c])) for c in space.ch_xz] \
            if clip else None

    def radius(self) -> float:
        """How far (m) from the start the root can be placed in every direction."""
        b = self.bounds
        return float("inf") if b is None else min(w - 0.9 * abs(mu) for mu, w in b)

    def contains(self, start: Pose2D, pts) -> bool:
        """Whether every point (map frame) lies within the bounds on each axis of the start's
        canonical frame (the data mean lies ahead, so the model reaches farther forward than
        backwards; :meth:`radius` is what holds in every direction)."""
        if self.bounds is None or not pts:
            return True
        xz = frames.map_to_canonical(np.asarray(pts, dtype=np.float64), start)
        return all(bool(np.all(np.abs(xz[:, i] - mu) <= w)) for i, (mu, w) in enumerate(self.bounds))


def _path_length(request: MotionRequest) -> float:
    pts = [(request.start.x, request.start.y)] + [(k.x, k.y) for k in request.keyframes]
    if request.goal is not None:
        pts.append((request.goal.x, request.goal.y))
    return float(sum(math.dist(a, b) for a, b in zip(pts[:-1], pts[1:])))


def _extended(request: MotionRequest, need: float, limits: LimitSettings) -> MotionRequest:
    if not request.keyframes:
        return replace(request, duration=float(min(limits.max_duration, math.ceil(need * 2) / 2)))
    scale = need / request.duration
    return replace(request, duration=float(need), keyframes=tuple(replace(k, t=k.t * scale) for k in request.keyframes))


def _segments(request: MotionRequest, dist: float, radius: float, limits: LimitSettings) -> list:
    """Equal segments along the straight line start -> goal."""
    seg_len = min(limits.max_speed * limits.max_duration * 0.9, radius)
    n = int(math.ceil(dist / seg_len))
    if n > limits.max_segments:
        raise PlanningError(Status.INVALID_REQUEST,
                            f"goal {dist:.1f} m away needs {n} segments (limit {limits.max_segments})")
    sx, sy, gx, gy = request.start.x, request.start.y, request.goal.x, request.goal.y
    heading = math.atan2(gy - sy, gx - sx)
    seg_dur = min(limits.max_duration, max(request.duration / n, math.ceil(dist / n / limits.max_speed * 2) / 2))
    segs = []
    for k in range(1, n + 1):
        f = k / n
        g = request.goal if k == n else Pose2D(sx + f * (gx - sx), sy + f * (gy - sy), heading)
        segs.append(replace(request, goal=g, duration=float(seg_dur),
                            use_goal_heading=request.use_goal_heading if k == n else False,
                            seed=None if request.seed is None else request.seed + k))
    return segs


def split_request(request: MotionRequest, limits: LimitSettings, reach: Optional[Reach] = None) -> list:
    """The requests to plan one after the other: ``[request]`` when it fits, ``[retimed request]``
    when a longer duration makes it fit, else segments (a bare goal only)."""
    dist = _path_length(request)
    pts = [(k.x, k.y) for k in request.keyframes] + \
        ([(request.goal.x, request.goal.y)] if request.goal is not None else [])
    far = max([math.dist((request.start.x, request.start.y), p) for p in pts], default=0.0)
    if not (math.isfinite(dist) and math.isfinite(far)):  # e.g. start -1e308, goal +1e308
        raise PlanningError(Status.INVALID_REQUEST, "the goal/keyframes are too far from the start "
                                                    "(the distance overflows)")
    radius = reach.radius() if reach is not None else float("inf")
    in_reach = far <= radius or reach is None or reach.contains(request.start, pts)
    cap = limits.max_keyframe_speed if request.keyframes else limits.max_speed
    need = dist / cap
    if (need <= request.duration and in_reach) or request.goal is None and not request.keyframes:
        return [request]
    if limits.long_goals == "reject":
        raise PlanningError(Status.INVALID_REQUEST,
                            f"goal needs {need:.1f} s at {cap} m/s (duration {request.duration} s) "
                            f"or is beyond the model's reach {radius:.1f} m")
    if in_reach and need <= limits.max_duration and limits.long_goals == "extend":
        return [_extended(request, need, limits)]
    if request.keyframes:
        raise PlanningError(Status.INVALID_REQUEST,
                            "keyframes too far for one plan (duration limit or model reach); "
                            "send them as separate requests")
    return _segments(request, dist, radius, limits)


def merge_segments(parts: list, text: str) -> MotionResult:
    """Concatenated segment results; timings add up, costs take the worst segment's value
    (the least clearance), the goal error is the last segment's."""
    out = MotionResult(Status.OK, f"planned in {len(parts)} segments", text=text)
    for name in ("joints", "root", "rotations", "features"):
        setattr(out, name, np.concatenate([getattr(p, name) for p in parts]))
    for p in parts:
        for key, v in p.timings.items():
            out.timings[key] = out.timings.get(key, 0.0) + v
        for key, v in p.costs.items():
            out.costs[key] = max(out.costs.get(key, -np.inf), v) if key != "min_clearance" else \
                min(out.costs.get(key, np.inf), v)
    out.costs["goal_error"] = parts[-1].costs.get("goal_error", 0.0)
    return out

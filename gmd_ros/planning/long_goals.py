"""Route first: how long a plan takes, and how a long goal is cut into plans.

Every request with a goal or keyframes gets its route before any sampling
(:func:`gmd_ros.route.plan_route` on the map, else the straight polyline).  The route decides the
duration: its length at the pace the text asks for (:func:`gmd_ros.route.pace_for_text`) plus the time
to speed up and slow down, or the keyframes' own schedule up to running pace.  A request whose duration
is long enough is kept; a shorter one is extended (up to ``max_duration``); a route longer than one plan
(the duration limit or the model's reach) is cut where it is straight and open, and each piece is a plan
that starts where the previous one ends, keeping its pace at the join.

The reach: the model that places the root clamps x0 to ``clip_x0`` normalised units (+-6 as
published), so on each canonical ground axis it can put the root within the data mean +- that many
root stds (less 10 %)."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from .. import frames
from ..diffusion.sampling import ModelSpace
from ..maps import DistanceMap
from ..route import RAMP_SECONDS, Route, pace_for_text, plan_route
from ..types import FPS, MotionRequest, MotionResult, PlanningError, Pose2D, Status
from ..motion import plausibility
from ..motion.body import blend_join
from .best_of import global_rotations
from .settings import LimitSettings
from .turns import route_turns

__all__ = ["Reach", "PlanPiece", "request_route", "split_request", "merge_segments"]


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
        if self.bounds is None or len(pts) == 0:
            return True
        xz = frames.map_to_canonical(np.asarray(pts, dtype=np.float64), start)
        return all(bool(np.all(np.abs(xz[:, i] - mu) <= w)) for i, (mu, w) in enumerate(self.bounds))


@dataclass(frozen=True)
class PlanPiece:
    """One plan of a request: the (maybe retimed) request, its route (None without goal or
    keyframes) and whether the walk speeds up at its start and slows down at its end (``ramps``;
    False where a piece meets the next one)."""

    request: MotionRequest
    route: Optional[Route] = None
    ramps: tuple = (True, True)


def request_route(request: MotionRequest, sdf: Optional[DistanceMap] = None) -> Optional[Route]:
    """The route through the start, the keyframes and the goal: on the map when there is one
    (NO_VALID_PLAN naming the point no route reaches), else the straight polyline."""
    pts = [(request.start.x, request.start.y)] + [(k.x, k.y) for k in request.keyframes]
    if request.goal is not None:
        pts.append((request.goal.x, request.goal.y))
    if len(pts) == 1:
        return None
    if sdf is not None:
        return plan_route(sdf, pts, has_goal=request.goal is not None)
    return Route(np.asarray(pts, np.float64), tuple(range(len(pts))))


def _extended(request: MotionRequest, need: float, limits: LimitSettings) -> MotionRequest:
    if not request.keyframes:
        return replace(request, duration=float(min(limits.max_duration, math.ceil(need * 2) / 2)))
    scale = need / request.duration
    return replace(request, duration=float(need), keyframes=tuple(replace(k, t=k.t * scale) for k in request.keyframes))


def _segments(request: MotionRequest, route: Route, sdf: Optional[DistanceMap], pace: float, radius: float, limits: LimitSettings) -> list:
    """Plans of at most one window each along the route, cut where it is straight and open; an
    inner cut is a goal facing along the route, reached at the walk's pace."""
    seg_len = min(pace * (limits.max_duration - RAMP_SECONDS) * 0.9, radius)
    cuts = route.cut_points(seg_len, sdf)
    n = len(cuts) + 1
    if n > limits.max_segments:
        raise PlanningError(Status.INVALID_REQUEST, f"the route to the goal is {route.length:.1f} m long and "
                                                    f"needs {n} segments (limit {limits.max_segments})")
    bounds = [0.0] + cuts + [route.length]
    turns = route_turns(request, route)
    pieces = []
    for k in range(n):
        a, b = bounds[k], bounds[k + 1]
        last = k == n - 1
        ramps = (k == 0, last)
        walk = (b - a) / pace + 0.5 * RAMP_SECONDS * sum(ramps) + turns[0] * ramps[0] + turns[1] * ramps[1]
        dur = min(limits.max_duration, math.ceil(walk * FPS) / FPS)
        goal = request.goal if last else Pose2D(*map(float, route.at(b)), float(route.heading_at(b)))
        seg = replace(request, goal=goal, duration=float(dur),
                      use_goal_heading=request.use_goal_heading if last else True,
                      seed=None if request.seed is None else request.seed + k + 1)
        pieces.append(PlanPiece(seg, route.piece(a, b), ramps))
    return pieces


def split_request(request: MotionRequest, limits: LimitSettings, reach: Optional[Reach] = None,
                  sdf: Optional[DistanceMap] = None) -> list:
    """The plans to make one after the other (:class:`PlanPiece`): the request when its duration
    suffices for its route, else the request with a longer duration, else pieces of the route (a
    bare goal only)."""
    route = request_route(request, sdf)
    if route is None:
        return [PlanPiece(request)]
    dist = route.length
    if not math.isfinite(dist):  # e.g. start -1e308, goal +1e308
        raise PlanningError(Status.INVALID_REQUEST, "the goal/keyframes are too far from the start "
                                                    "(the distance overflows)")
    radius = reach.radius() if reach is not None else float("inf")
    in_reach = reach is None or reach.contains(request.start, route.at(np.append(np.arange(0.0, dist, 0.25), dist)))
    if request.keyframes:  # timed keyframes are the caller's schedule, honoured up to running pace
        pace, need = limits.max_keyframe_speed, dist / limits.max_keyframe_speed
    else:  # the walk's length at its pace, its start and stop, and its turns on the spot
        pace = min(pace_for_text(request.text), limits.max_keyframe_speed)
        need = dist / pace + RAMP_SECONDS + sum(route_turns(request, route))
    if need <= request.duration + 1e-9 and in_reach:
        return [PlanPiece(request, route)]
    if limits.long_goals == "reject":
        raise PlanningError(Status.INVALID_REQUEST,
                            f"the route ({dist:.1f} m) needs {need:.1f} s at {pace:.1f} m/s "
                            f"(duration {request.duration} s) or leaves the model's reach {radius:.1f} m")
    if in_reach and need <= limits.max_duration and limits.long_goals == "extend":
        return [PlanPiece(_extended(request, need, limits), route)]
    if request.keyframes:
        raise PlanningError(Status.INVALID_REQUEST,
                            "keyframes too far for one plan (duration limit or model reach); "
                            "send them as separate requests")
    return _segments(request, route, sdf, pace, radius, limits)


def merge_segments(parts: list, text: str) -> MotionResult:
    """Concatenated segment results (the frame two pieces share appears once; each piece's joints
    fade onto its predecessor's last frame, :func:`gmd_ros.motion.body.blend_join`); timings add up,
    costs take the worst segment's value (the least clearance, the largest of the rest), the goal
    error is the last segment's, the body figures are those of the whole motion, and
    ``costs["segments"]`` counts the pieces."""
    out = MotionResult(Status.OK, f"planned in {len(parts)} segments along the route", text=text)
    joints = [np.asarray(parts[0].joints, np.float64)]
    for p in parts[1:]:
        joints.append(blend_join(joints[-1], p.joints))
    rotations = [parts[0].rotations] + [global_rotations(j).astype(np.float32) for j in joints[1:]]
    out.joints = np.concatenate([j[1 if k else 0:] for k, j in enumerate(joints)]).astype(np.float32)
    out.rotations = np.concatenate([r[1 if k else 0:] for k, r in enumerate(rotations)])
    for name in ("root", "features"):  # each piece starts on its predecessor's last frame
        setattr(out, name, np.concatenate([getattr(p, name)[1 if k else 0:] for k, p in enumerate(parts)]))
    for p in parts:
        for key, v in p.timings.items():
            out.timings[key] = out.timings.get(key, 0.0) + v
        for key, v in p.costs.items():
            out.costs[key] = min(out.costs.get(key, np.inf), v) if "clearance" in key else \
                max(out.costs.get(key, -np.inf), v)
    out.costs["goal_error"] = parts[-1].costs.get("goal_error", 0.0)
    out.costs["segments"] = float(len(parts))
    out.costs.update(plausibility.figures(frames.ros_to_hml(np.asarray(out.joints, np.float64))))
    return out

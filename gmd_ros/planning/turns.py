"""Turning on the spot where a walk to a goal starts or ends facing away from its route.

A person whose start yaw points away from the route turns first and then walks off; one who must
end facing another way than they arrive turns after they stop.  A walk absorbs up to
:data:`FREE_TURN` of such a turn while it speeds up or slows down; the rest takes
:data:`TURN_RATE`.  The route's reference then stands still that long at its start and end
(:meth:`~gmd_ros.planning.problem.PlanProblem.reference`), the duration grows by as much
(:func:`~gmd_ros.planning.long_goals.split_request`), and stage 2's heading turns there at no more
than :data:`~gmd_ros.planning.facing.MAX_TURN_RATE` (:func:`~gmd_ros.planning.facing.limit_turn_rate`).

The body's facing relative to its travel depends on the text (walking backwards faces away from
the route, a sidestep across it): :func:`facing_offsets` gives the offsets a text allows.
"""
from __future__ import annotations

import math
from .. import frames
from ..types import FPS, MotionRequest

__all__ = ["TURN_RATE", "FREE_TURN", "TURN_BACK", "facing_offsets", "turn_seconds", "route_turns", "hold_frames"]

TURN_RATE = 1.5  # rad/s: a turn on the spot (the procedural data turns in place at up to 2)
FREE_TURN = math.radians(45.0)  # what a walk turns while it speeds up or slows down
TURN_BACK = math.radians(120.0)  # a walking body whose new route turns farther stops to turn; less, it curves on


def facing_offsets(text: str) -> tuple:
    """The body's yaw minus its direction of travel that ``text`` asks for (radians): backwards
    faces away, a sidestep across (either side), anything else forward."""
    t = (text or "").lower()
    if "backward" in t:
        return (math.pi,)
    if "sidestep" in t or "sideways" in t or "side step" in t:
        return (math.pi / 2, -math.pi / 2)
    return (0.0,)


def turn_seconds(angle: float) -> float:
    """Seconds a turn of ``angle`` (radians) takes on the spot, beyond what a start or stop absorbs."""
    return max(0.0, abs(float(frames.wrap_angle(angle))) - FREE_TURN) / TURN_RATE


def route_turns(request: MotionRequest, route) -> tuple:
    """(seconds before walking off, seconds after arriving) that a walk along ``route`` (map frame)
    turns on the spot: from the start yaw to the route's first direction, and from the route's
    last direction to the goal yaw when the request asks for it (0 without a route or goal)."""
    if route is None or request.goal is None or route.length < 1e-6:
        return 0.0, 0.0
    offsets = facing_offsets(request.text)
    first = float(route.heading_at(0.0))
    d = route.end_direction()
    last = math.atan2(d[1], d[0])
    start = min(turn_seconds(first + o - request.start.yaw) for o in offsets)
    end = min(turn_seconds(request.goal.yaw - last - o) for o in offsets) if request.use_goal_heading else 0.0
    return start, end


def hold_frames(turns: tuple, ramps: tuple, T: int) -> tuple:
    """Frames the reference stands at its start and at its end for ``turns`` (seconds) where the
    walk starts (``ramps[0]``) and stops (``ramps[1]``), together at most half of the ``T`` frames."""
    h = [int(round(s * FPS)) if r else 0 for s, r in zip(turns, ramps)]
    cap = (T - 1) // 2
    if sum(h) > cap:
        k = cap / sum(h)
        h = [int(math.floor(x * k)) for x in h]
    return tuple(h)

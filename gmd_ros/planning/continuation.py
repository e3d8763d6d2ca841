"""Taking over a motion while it plays: where a new plan starts, and the motion after the switch.

A :class:`Playing` motion is a planned result and the time its first frame plays.  A plan that
continues it starts at a frame the playback has not reached yet (:func:`switch_frame`: now plus
the expected planning time), from that frame's root pose and whole body, and the body over the
:data:`OVERLAP` frames after it (:func:`continued_request`: ``MotionRequest.lead_in``, imputed
into the new plan's first frames).  When the plan is ready, :func:`take_over` decides whether and
where it switches (:func:`too_late` says when a plan being made no longer can): :func:`splice`
joins it on at that frame, or at most :data:`MAX_LATE` frames later when the plan came late (the
new motion is then taken from the same instant on; the caller plans again when it is later
still), fading the offset between the two bodies out over
:data:`~gmd_ros.motion.body.JOIN_FRAMES` frames, more for a large one (:func:`blend_frames`); :func:`switch_figures`
measures the switch.  :func:`first_blocked_frame` finds where a motion meets an obstacle of a
newer map, and :func:`stop_goal` a pose to stop at before it.

Times are seconds on the caller's clock (the node's); frames are at :data:`~gmd_ros.types.FPS`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable, Optional

import numpy as np
import torch

from .. import frames
from ..maps import DistanceMap, least_clearance
from ..motion import plausibility
from ..motion.body import JOIN_FRAMES, LEGS, blend_join, fade_weights, planted, rigid_projection
from ..types import FPS, MotionRequest, MotionResult, Pose2D, Status
from .best_of import global_rotations

__all__ = ["Playing", "Schedule", "PlanTimes", "TakeOver", "switch_frame", "start_frame", "continued_request", "splice",
           "take_over", "too_late", "switch_figures", "first_blocked_frame", "stop_goal", "brake", "blend_frames", "SWITCH_SLACK", "MAX_LATE", "BLEND_SPEED", "STOP_DISTANCE", "STANCE_SPEED"]

SWITCH_SLACK = 2  # frames between a plan being ready and the frame it switches at (publishing, the tick)
MAX_LATE = 20  # frames a plan may switch after the frame it was made for (more: plan again)
BLEND_SPEED = 0.5  # m/s: the most a join's fade adds to the pelvis speed
STOP_DISTANCE = 0.5  # metres of route a stop before an obstacle keeps from the first blocked frame
WINDOW = 20  # frames on each side of a switch that switch_figures looks at
OVERLAP = 6  # frames after the switch a continued plan keeps of the motion it takes over (its step phase)
STANCE_SPEED = 0.12  # m/s: a foot on the floor slower than this is at rest (switch_figures' stance; the fastest
# at which every stance of the CMU clips in data_real/cmu stays within 2 cm, test_continuation)


@dataclass(frozen=True)
class Playing:
    """``result`` being played: frame ``k`` plays at ``t0 + k / FPS``; after the last frame the body
    stays on it.  ``request`` is what it was planned for (its goal and text, for a replan);
    ``joint_sequence`` the caller's joint-space form of it (a robot's), if any."""

    result: MotionResult
    t0: float
    request: MotionRequest
    joint_sequence: object = None

    @property
    def frames(self) -> int:
        return len(self.result.joints)

    def frame_at(self, t: float) -> int:
        """The frame playing at time ``t`` (the first before ``t0``, the last after the end)."""
        return int(min(max(math.floor((t - self.t0) * FPS + 1e-9), 0), self.frames - 1))

    def time_of(self, k: int) -> float:
        return self.t0 + k / FPS

    def moving(self, t: float) -> bool:
        """Whether frames remain to be played after the one playing at ``t``."""
        return self.frame_at(t) < self.frames - 1

    def pose(self, k: int) -> Pose2D:
        r = self.result.root[k]
        return Pose2D(float(r[0]), float(r[1]), float(r[2]))


def switch_frame(playing: Playing, ready: float) -> Optional[int]:
    """The frame a plan ready at time ``ready`` switches at: :data:`SWITCH_SLACK` frames after the
    one playing then; None when the motion ends before (the next plan starts at its last frame)."""
    k = playing.frame_at(ready) + SWITCH_SLACK
    return k if k < playing.frames - 1 else None


def start_frame(playing: Playing, ready: float) -> int:
    """The frame of ``playing`` a plan ready at time ``ready`` starts on: :func:`switch_frame`, or
    the motion's last frame when it ends before (the body stays there)."""
    k = switch_frame(playing, ready)
    return playing.frames - 1 if k is None else k


def continued_request(request: MotionRequest, playing: Playing, k: int) -> MotionRequest:
    """``request`` starting at frame ``k`` of ``playing``: its root pose, and its whole body and
    velocity there and over the :data:`OVERLAP` frames after it (``lead_in``: frames k-1 to
    k + OVERLAP, fewer at the motion's end), so the new plan starts in the step the body is in."""
    j = np.asarray(playing.result.joints, np.float64)
    before = j[k - 1:k] if k > 0 else j[:1]
    return replace(request, start=playing.pose(k), lead_in=np.concatenate([before, j[k:k + 1 + OVERLAP]]))


def _unwrap_onto(yaw: np.ndarray, ref: float) -> np.ndarray:
    y = np.unwrap(np.asarray(yaw, np.float64))
    return y + 2 * math.pi * round((ref - y[0]) / (2 * math.pi))


def splice(playing: Playing, k: int, new: MotionResult, at: Optional[int] = None) -> MotionResult:
    """The motion from the switch on: ``new`` was planned to start at frame ``k`` of ``playing``;
    it takes over at frame ``at`` (>= k; default k), from its own frame ``at - k``, the offset of
    its body and root to the played frame ``at`` faded out (:func:`~gmd_ros.motion.body.blend_join`).
    Frame 0 of the result is played frame ``at``.  Its costs are ``new``'s, the body figures of
    the result, :func:`switch_figures` as ``switch.<name>`` and ``switch.late_frames`` (at - k)."""
    at = k if at is None else int(at)
    skip = at - k
    if not new.ok or skip < 0 or skip >= len(new.joints) - 1 or at >= playing.frames:
        raise ValueError(f"cannot switch at frame {at} to a plan of {len(new.joints)} frames made for frame {k}")
    old = playing.result
    before = np.asarray(old.joints[:at + 1], np.float64)
    root = np.asarray(new.root[skip:], np.float64).copy()
    gap = float(np.linalg.norm(np.asarray(old.root[at, :2], np.float64) - root[0, :2]))
    n = blend_frames(gap)
    joints = blend_join(before, np.asarray(new.joints[skip:], np.float64), n)
    w = fade_weights(len(root), n)
    root[:, :2] += w[:, None] * (np.asarray(old.root[at, :2], np.float64) - root[0, :2])
    yaw = _unwrap_onto(root[:, 2], float(old.root[at, 2]))
    yaw += w * (float(old.root[at, 2]) - yaw[0])
    root[:, 2] = frames.wrap_angle(yaw)
    out = MotionResult(Status.OK, new.message, joints=joints.astype(np.float32), root=root.astype(np.float32),
                       rotations=global_rotations(joints).astype(np.float32),
                       features=np.asarray(new.features[skip:]), timings=dict(new.timings),
                       costs=dict(new.costs), text=new.text)
    out.costs.update(plausibility.figures(frames.ros_to_hml(joints)))
    out.costs.update({f"switch.{n}": v for n, v in switch_figures(before, joints).items()})
    out.costs["switch.late_frames"] = float(skip)
    return out


def _switch_at(playing: Playing, k: int, now: float) -> int:
    """The frame a plan made for frame ``k`` of ``playing`` and ready at ``now`` switches at."""
    last = playing.frames - 1
    return last if k == last else max(k, playing.frame_at(now) + SWITCH_SLACK)


def too_late(playing: Playing, k: int, now: float, before: Optional[int] = None) -> bool:
    """Whether a plan made for frame ``k`` of ``playing`` can no longer take it over if it were
    ready at ``now``: it would switch at or after ``before`` or more than :data:`MAX_LATE`
    frames late (:func:`take_over` refuses it then).  A plan being made can stop there."""
    at = _switch_at(playing, k, now)
    return (before is not None and at >= before) or at - k > MAX_LATE


@dataclass(frozen=True)
class TakeOver:
    """What became of a plan made to take over a motion being played (:func:`take_over`)."""

    result: MotionResult  # the motion from the switch on, or why there is none
    frame: Optional[int]  # the frame of the played motion the new one starts at; None: not taken
    start_time: float  # when the result's first frame plays
    again: bool  # whether to plan once more, from where the body is by then


def take_over(playing: Playing, k: int, new: MotionResult, now: float, before: Optional[int] = None,
              blocked: Optional[Callable[[MotionResult], Optional[int]]] = None) -> TakeOver:
    """Switch from ``playing`` to ``new``, planned at time ``now`` for its frame ``k``
    (:func:`start_frame`).  It switches :data:`SWITCH_SLACK` frames after the frame playing now,
    and not before ``k`` (at the motion's last frame when ``k`` is that frame).  Not taken, and
    answered TIMEOUT: a switch at or after ``before`` (an obstacle is there); one more than
    :data:`MAX_LATE` frames late, or made for a frame that has played (``again``).  A spliced
    motion that ``blocked`` finds a blocked frame in is NO_VALID_PLAN (``again``)."""
    last = playing.frames - 1
    at = _switch_at(playing, k, now)

    def refused(status: Status, message: str, again: bool) -> TakeOver:
        return TakeOver(MotionResult(status, message, timings=new.timings), None, now, again)

    if before is not None and at >= before:
        return refused(Status.TIMEOUT, f"the plan was ready too late to switch before the obstacle (at frame {at}, "
                                       f"the obstacle at {before})", False)
    if at - k > MAX_LATE:  # taken later, the two motions have parted
        return refused(Status.TIMEOUT, f"the plan was ready {at - k} frames too late to take over the motion being "
                                       f"played", True)
    try:
        spliced = splice(playing, k, new, at)
    except ValueError:
        return refused(Status.TIMEOUT, f"the plan was ready too late to take over the motion being played (made for "
                                       f"its frame {k}, which has played)", True)
    hit = blocked(spliced) if blocked is not None else None
    if hit is not None:  # the fade onto the new plan passes an obstacle
        return refused(Status.NO_VALID_PLAN, f"the join onto the new plan touches an obstacle at its frame {hit}", True)
    if at == last:
        spliced.message += "; goes on from the last frame of the motion before it"
    else:
        late = f", {at - k} frames later than planned" if at > k else ""
        spliced.message += f"; takes over the motion being played at its frame {at}{late}"
    return TakeOver(spliced, at, max(playing.time_of(at), now if at == last else 0.0), False)


def blend_frames(gap: float) -> int:
    """Frames over which a join fades a root offset of ``gap`` metres: :data:`JOIN_FRAMES`, or more
    so that the fade adds at most :data:`BLEND_SPEED` to the pelvis (a smoothstep's steepest slope
    is 1.5 times its mean)."""
    return max(JOIN_FRAMES, int(math.ceil(1.5 * gap * FPS / BLEND_SPEED)))


def switch_figures(before, after, fps: float = FPS) -> dict:
    """How a switch looks to the body: ``before`` (T1, 22, 3) the played frames up to the switch,
    ``after`` (T2, 22, 3) the frames from it (``after[0]`` is ``before[-1]``), map frame.  Over
    :data:`WINDOW` frames each side: ``fastest_joint`` (m/s), ``peak_yaw_rate`` (rad/s, the hip
    line's, :mod:`gmd_ros.motion.plausibility`), ``foot_slide`` (m: how far the foot standing at
    the switch moves while it stays on the floor slower than :data:`STANCE_SPEED`, a foot at rest, not
    landing or rolling off: the stances of the CMU clips pass the plausible-body 2 cm at every frame
    by this rule) and ``root_jump`` (m: the largest pelvis ground
    step less the median one, a step in the path)."""
    b, a = np.asarray(before, np.float64), np.asarray(after, np.float64)
    j = np.concatenate([b[-WINDOW - 1:], a[1:WINDOW + 1]])
    s = min(WINDOW, len(b) - 1)  # the switch frame's index in j
    hml = frames.ros_to_hml(j)
    steps = np.linalg.norm(np.diff(j[:, 0, :2], axis=0), axis=-1)
    return {"fastest_joint": float(plausibility.joint_speed(hml, fps).max()) if len(j) > 1 else 0.0,
            "peak_yaw_rate": float(np.abs(plausibility.yaw_rate(hml, fps)).max()) if len(j) > 1 else 0.0,
            "foot_slide": _stance_slide(j, s, fps),
            "root_jump": float(steps.max() - np.median(steps)) if len(steps) else 0.0}


def _stance_slide(j: np.ndarray, s: int, fps: float, speed: float = STANCE_SPEED) -> float:
    """The largest ground distance a foot on the floor at frame ``s`` (slower than ``speed``) moves
    from where it stands there, over the frames around ``s`` it stays so (0 when no foot is)."""
    slide = 0.0
    for *_leg, joint in LEGS:
        on = planted(j, joint, fps, speed)
        if not on[s]:
            continue
        lo, hi = s, s
        while lo > 0 and on[lo - 1]:
            lo -= 1
        while hi < len(j) - 1 and on[hi + 1]:
            hi += 1
        d = np.linalg.norm(j[lo:hi + 1, joint, :2] - j[s, joint, :2], axis=-1)
        slide = max(slide, float(d.max()))
    return slide


def first_blocked_frame(result: MotionResult, sdf: Optional[DistanceMap], collision_margin: float, body_margin: float,
                        start: int = 0) -> Optional[int]:
    """The first frame at or after ``start`` where ``result`` collides on ``sdf`` by the plan's
    own rule (:func:`gmd_ros.planning.best_of.to_result`): the root within ``collision_margin`` of
    the inflated obstacles, or a joint within ``body_margin`` of an occupied cell; None if clear."""
    if sdf is None or start >= len(result.joints):
        return None
    with torch.no_grad():
        root = torch.as_tensor(np.asarray(result.root[start:, :2], np.float64), dtype=torch.float32)
        joints = torch.as_tensor(np.asarray(result.joints[start:, :, :2], np.float64), dtype=torch.float32)
        bad = (sdf.query(root) <= collision_margin) | (least_clearance(sdf, joints, body=True) <= body_margin)
    hit = np.flatnonzero(bad.numpy())
    return int(start + hit[0]) if len(hit) else None


def stop_goal(playing: Playing, blocked: int, first: int) -> Optional[Pose2D]:
    """Where to stop before the obstacle met at frame ``blocked``: the played root pose
    :data:`STOP_DISTANCE` of path before it, or None when that lies before frame ``first`` (the
    earliest a new plan can take over: too close to stop in front of it)."""
    xy = np.asarray(playing.result.root[:blocked + 1, :2], np.float64)
    if blocked <= first:
        return None
    back = np.cumsum(np.linalg.norm(np.diff(xy[::-1], axis=0), axis=-1))  # path length back from blocked
    far = np.flatnonzero(back >= STOP_DISTANCE)
    if not len(far):
        return None
    k = blocked - 1 - int(far[0])
    return playing.pose(k) if k > first else None


class Schedule:
    """The motions to play, each from its ``t0`` until the next one's: what plays at a time
    (:meth:`at`) and the newest motion, the one a new plan continues (:meth:`newest`)."""

    def __init__(self):
        self._items: list = []

    def add(self, playing: Playing, now: float) -> None:
        """Play ``playing`` from its ``t0`` on; motions that would start after it are dropped, and
        those over by ``now`` forgotten."""
        items = [p for p in self._items if p.t0 < playing.t0] + [playing]
        while len(items) > 1 and items[1].t0 <= now:
            items.pop(0)
        self._items = items

    def at(self, t: float) -> Optional[tuple]:
        """``(playing, frame)`` playing at time ``t`` (the first motion before its start), or None."""
        if not self._items:
            return None
        cur = self._items[0]
        for p in self._items[1:]:
            if p.t0 <= t:
                cur = p
        return cur, cur.frame_at(t)

    def newest(self) -> Optional[Playing]:
        return self._items[-1] if self._items else None

    def clear(self) -> None:
        self._items = []


class PlanTimes:
    """How long plans take here: the expected time of the next plan with ``n`` candidates is the
    shortest of the last :attr:`KEEP` with as many (``first`` before there is any).  A plan that
    takes longer switches a few frames late, from the same instant of both motions
    (:func:`splice`, up to :data:`MAX_LATE`); one that is quicker would wait for its frame.  The
    shortest keeps the switch nearest the moment the plan is ready."""

    KEEP = 5

    def __init__(self, first: float = 1.5):
        self.first = float(first)
        self._times: dict = {}

    def record(self, n: int, seconds: float) -> None:
        self._times.setdefault(int(n), []).append(float(seconds))
        del self._times[int(n)][:-self.KEEP]

    def expect(self, n: int) -> float:
        t = self._times.get(int(n))
        return float(min(t)) if t else self.first


def brake(playing: Playing, at: int, last: int) -> MotionResult:
    """The motion being played from frame ``at`` on, slowed down along its own path to a stop at
    frame ``last`` (> at): played ever slower, its rate falling linearly from full speed to
    zero, so the body covers the frames in between in twice their time and then stays there.
    The fallback when there is no time to plan a stop; the poses are the motion's own (linearly
    interpolated between frames, bones kept)."""
    r = playing.result
    span = last - at
    if span < 1:
        raise ValueError(f"no frames between {at} and {last} to brake over")
    n = 2 * span  # frames of the slow-down: its rate falls from 1 to 0, covering span frames
    rate = 1.0 - (np.arange(n) + 0.5) / n
    u = at + np.concatenate([[0.0], np.cumsum(rate)])
    u = np.minimum(u, last)
    i0 = np.floor(u).astype(int)
    i1 = np.minimum(i0 + 1, last)
    f = (u - i0)[:, None]
    joints = np.asarray(r.joints, np.float64)
    j = joints[i0] * (1 - f[..., None]) + joints[i1] * f[..., None]
    root = np.asarray(r.root, np.float64)
    yaw = np.unwrap(root[:last + 1, 2])
    ro = np.concatenate([root[i0, :2] * (1 - f) + root[i1, :2] * f, (yaw[i0] * (1 - f[:, 0]) + yaw[i1] * f[:, 0])[:, None]], -1)
    ro[:, 2] = frames.wrap_angle(ro[:, 2])
    j = rigid_projection(j)
    out = MotionResult(Status.OK, f"the motion being played, slowed to a stop at its frame {last}",
                       joints=j.astype(np.float32), root=ro.astype(np.float32),
                       rotations=global_rotations(j).astype(np.float32),
                       features=np.asarray(r.features)[i0], costs=dict(r.costs), text=r.text)
    out.costs.update(plausibility.figures(frames.ros_to_hml(j)))
    return out

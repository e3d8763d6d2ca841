"""Core request/result types shared by the planner, the CLI and the ROS shell (no ROS import).

Everything a user sees is in the ROS map frame: metres, z up, x forward, y left, yaw about z
(REP-103).  The numbers of :class:`Status` are the ones in ``srv/GenerateMotion.srv`` and
``action/GenerateMotion.action``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Optional

import numpy as np

FPS = 20  # HumanML3D frame rate; every time in seconds becomes a frame index once, here.
MAX_OVERLAP = 10  # frames of a motion being continued that a plan may keep (MotionRequest.lead_in)


class Status(IntEnum):
    """Result codes, in the spirit of Nav2's ComputePathToPose error codes."""

    OK = 0
    UNKNOWN = 1
    INVALID_REQUEST = 2
    NO_MAP = 3
    START_OUTSIDE_MAP = 4
    GOAL_OUTSIDE_MAP = 5
    START_OCCUPIED = 6
    GOAL_OCCUPIED = 7
    NO_VALID_PLAN = 8  # every candidate collides or misses the goal
    TIMEOUT = 9
    CANCELED = 10
    BUSY = 11
    MODEL_ERROR = 12


class PlanningError(Exception):
    """An error with a :class:`Status` code; the ROS shell turns it into a response."""

    def __init__(self, status: Status, message: str):
        super().__init__(message)
        self.status = Status(status)
        self.message = message


class ModelError(PlanningError):
    """A fault of a model or its checkpoint (load, forward pass, non-finite output): MODEL_ERROR."""

    def __init__(self, message: str):
        super().__init__(Status.MODEL_ERROR, message)


def _check_finite(name: str, *values: float) -> None:
    for v in values:
        if not math.isfinite(v):
            raise PlanningError(Status.INVALID_REQUEST, f"{name} must be finite, got {v!r}")


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: position in metres and yaw in radians (about z, counter-clockwise)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def __post_init__(self):
        _check_finite("pose", self.x, self.y, self.yaw)


@dataclass(frozen=True)
class Keyframe:
    """A location (map frame) to reach at time ``t`` seconds after the start; optional heading."""

    t: float
    x: float
    y: float
    yaw: Optional[float] = None

    def __post_init__(self):
        _check_finite("keyframe", self.t, self.x, self.y)
        if self.yaw is not None:
            _check_finite("keyframe yaw", self.yaw)

    def frame(self, fps: int = FPS) -> int:
        """Frame index of this keyframe (the one place seconds become frames)."""
        return int(round(self.t * fps))


@dataclass(frozen=True)
class MotionRequest:
    text: str = "a person walks forward"
    start: Pose2D = field(default_factory=Pose2D)
    goal: Optional[Pose2D] = None  # reached at the end of the motion; its yaw is the goal heading
    keyframes: tuple[Keyframe, ...] = ()
    duration: float = 6.0  # seconds
    num_candidates: int = 1
    seed: Optional[int] = None
    use_goal_heading: bool = True
    # The motion this plan continues (a plan taking over a motion being played, or the next segment
    # of a long goal): its joints (n, 22, 3), n >= 2, map frame, from the frame before the plan's
    # first one: lead_in[1] is at ``start`` and lead_in[1 + i] is what that motion plays i frames
    # later (an overlap, at most MAX_OVERLAP frames).  The plan's first n - 1 frames take those whole
    # bodies and their velocities; None starts at rest.
    lead_in: Optional[np.ndarray] = field(default=None, compare=False, repr=False)

    @property
    def num_frames(self) -> int:
        return int(round(self.duration * FPS))

    def validate(self, limits) -> None:
        """Raise PlanningError(INVALID_REQUEST) naming what is wrong; ``limits`` has
        ``max_duration`` (s), ``min_frames`` and ``max_candidates``
        (:class:`gmd_ros.planning.settings.LimitSettings`).  Map checks are the planner's."""
        def bad(message: str) -> PlanningError:
            return PlanningError(Status.INVALID_REQUEST, message)

        if not math.isfinite(self.duration) or self.duration <= 0:
            raise bad(f"duration must be > 0 s, got {self.duration}")
        if self.duration > limits.max_duration + 1e-9:
            raise bad(f"duration {self.duration} s exceeds the limit {limits.max_duration} s")
        if self.num_frames < limits.min_frames:
            raise bad(f"duration {self.duration} s gives fewer than {limits.min_frames} frames")
        if not 1 <= int(self.num_candidates) <= limits.max_candidates:
            raise bad(f"num_candidates must be in 1..{limits.max_candidates}, got {self.num_candidates}")
        prev = 0.0
        for k, kf in enumerate(self.keyframes):
            if kf.t <= prev:
                raise bad(f"keyframe {k} at t={kf.t} s is not after {prev} s (keyframes must be in order)")
            if kf.t > self.duration + 1e-9:
                raise bad(f"keyframe {k} at t={kf.t} s is past the duration {self.duration} s")
            prev = kf.t
        if self.lead_in is not None:
            j = np.asarray(self.lead_in)
            if j.ndim != 3 or not 2 <= len(j) <= MAX_OVERLAP + 2 or j.shape[1:] != (22, 3) \
                    or not np.isfinite(j).all():
                raise bad(f"lead_in must be 2 to {MAX_OVERLAP + 2} finite frames of 22 joints (n, 22, 3), "
                          f"got shape {j.shape}")
            if len(j) - 1 > self.num_frames:
                raise bad(f"lead_in overlaps {len(j) - 1} frames, more than the plan's {self.num_frames}")


@dataclass
class MotionResult:
    status: Status
    message: str
    joints: np.ndarray = field(default_factory=lambda: np.zeros((0, 22, 3), np.float32))  # map frame, z up
    root: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))  # x, y, yaw (map frame)
    # (T, 22, 4) wxyz global joint rotations, map frame (of the rest pose facing +x)
    rotations: np.ndarray = field(default_factory=lambda: np.zeros((0, 22, 4), np.float32))
    features: np.ndarray = field(default_factory=lambda: np.zeros((0, 263), np.float32))  # model frame
    timings: dict[str, float] = field(default_factory=dict)  # seconds per stage
    costs: dict[str, float] = field(default_factory=dict)  # goal terms of the chosen candidate
    text: str = ""

    @property
    def ok(self) -> bool:
        return self.status == Status.OK

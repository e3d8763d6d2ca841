"""Differentiable goal functions G_z on ground trajectories (paper Sec. 5, Eq. 11-13).

Every goal takes canonical ground positions ``xz`` of shape ``(B, T, 2)`` in metres (HumanML3D
canonical frame of the plan's start pose, ``(x, z)``) and optionally the HumanML3D root angle
``heading`` of shape ``(B, T)`` (dim 0 of the absolute-root features), and returns ``(B,)``
costs (lower is better, 0 when satisfied where that is possible).  Each goal has a ``name`` used
as key in :attr:`gmd_ros.types.MotionResult.costs`.  All are plain torch, so the planner can take
gradients through them (and through the denoiser: dense signal propagation, Eq. 7).
"""
from __future__ import annotations

from typing import Optional, Sequence

import torch

from . import frames
from .maps import DistanceMap, obstacle_distance
from .types import Pose2D

_EPS = 1e-8


def _dist(a: torch.Tensor, b: torch.Tensor, p: float = 2.0) -> torch.Tensor:
    """Per-point ||a - b||_p over the last axis, smooth at 0 for p = 2 (finite gradients)."""
    d = a - b
    if p == 2:
        return torch.sqrt((d * d).sum(-1) + _EPS)
    if p == 1:
        return d.abs().sum(-1)
    return (d.abs() ** p + _EPS).sum(-1) ** (1.0 / p)


def _check_xz(xz: torch.Tensor) -> None:
    if xz.ndim != 3 or xz.shape[-1] != 2:
        raise ValueError(f"goal input must be (B, T, 2) ground positions, got {tuple(xz.shape)}")


class Goal:
    """Base class: ``goal(xz, heading=None) -> (B,)``."""

    name = "goal"
    needs_heading = False

    def __call__(self, xz: torch.Tensor, heading: Optional[torch.Tensor] = None) -> torch.Tensor:
        raise NotImplementedError

    def terms(self, xz, heading=None) -> dict:
        """``{name: (B,) cost}`` (a weighted sum returns one entry per term)."""
        return {self.name: self(xz, heading)}

    def __add__(self, other: "Goal") -> "WeightedSum":
        return WeightedSum([(1.0, self), (1.0, other)])

    def __mul__(self, w: float) -> "WeightedSum":
        return WeightedSum([(float(w), self)])

    __rmul__ = __mul__


class KeyframeGoal(Goal):
    """Eq. 12: ``G_z(z) = sum_i || M_y^z (z - y) ||_p`` over keyframes ``(frame_k, y_k)``.

    ``frames``: (K,) frame indices; ``targets``: (K, 2) or (B, K, 2) canonical (x, z) metres.
    Frames past the end of the trajectory raise ``ValueError``.
    """

    name = "keyframe"

    def __init__(self, frames_idx: Sequence[int], targets, p: float = 2.0, name: str = "keyframe"):
        self.frames = torch.as_tensor(list(frames_idx), dtype=torch.long)
        self.targets = torch.as_tensor(targets, dtype=torch.float32)
        if self.targets.shape[-1] != 2 or self.targets.shape[-2] != len(self.frames):
            raise ValueError(f"keyframe targets must be (K, 2) with K={len(self.frames)}, "
                             f"got {tuple(self.targets.shape)}")
        self.p = p
        self.name = name

    def mask(self, T: int) -> torch.Tensor:
        """``M_y^z``: (T,) bool, True at keyframes."""
        m = torch.zeros(T, dtype=torch.bool)
        m[self.frames] = True
        return m

    def per_keyframe(self, xz: torch.Tensor) -> torch.Tensor:
        """(B, K) distances in metres."""
        _check_xz(xz)
        if len(self.frames) and int(self.frames.max()) >= xz.shape[1]:
            raise ValueError(f"keyframe frame {int(self.frames.max())} past trajectory length {xz.shape[1]}")
        pred = xz[:, self.frames.to(xz.device)]
        return _dist(pred, self.targets.to(xz), self.p)

    def __call__(self, xz, heading=None):
        return self.per_keyframe(xz).sum(-1)


class TrajectoryGoal(Goal):
    """Eq. 11: ``G(z) = || z* - z ||_p``, summed per frame (optionally masked) over a target path.

    ``target``: (T, 2) or (B, T, 2) canonical metres; ``mask``: optional (T,) bool.
    """

    name = "trajectory"

    def __init__(self, target, mask=None, p: float = 2.0, name: str = "trajectory"):
        self.target = torch.as_tensor(target, dtype=torch.float32)
        self.mask = None if mask is None else torch.as_tensor(mask, dtype=torch.bool)
        self.p = p
        self.name = name

    def __call__(self, xz, heading=None):
        _check_xz(xz)
        T = xz.shape[1]
        tgt = self.target.to(xz)
        if tgt.shape[-2] != T:
            raise ValueError(f"trajectory target has {tgt.shape[-2]} frames, motion has {T}")
        d = _dist(xz, tgt, self.p)
        if self.mask is not None:
            d = d * self.mask.to(xz.device).to(xz.dtype)
        return d.sum(-1)


class ObstacleGoal(Goal):
    """Eq. 13: ``G^obs(z) = sum_i -clipmax(SDF(z_i), c)`` with safe distance ``c``.

    Implemented as ``sum_i relu(c - SDF(z_i))``, which equals Eq. 13 plus the constant ``T c``
    (same gradient) and is 0 for a path that keeps ``c`` metres from every obstacle.  ``sdf`` is a
    :class:`gmd_ros.maps.SignedDistanceField` (already inflated by the body radius) or any callable
    on map-frame points ``(..., 2)``; canonical points go to the map frame with
    :func:`gmd_ros.frames.canonical_to_map` (differentiable).
    """

    name = "obstacle"

    def __init__(self, sdf: DistanceMap, start: Pose2D, safe_distance: float = 0.0, name: str = "obstacle",
                 frames_mask=None):
        self.sdf = sdf
        self.start = start
        self.c = float(safe_distance)
        self.name = name
        self.frames_mask = None if frames_mask is None else torch.as_tensor(frames_mask, dtype=torch.bool)

    def sdf_values(self, xz: torch.Tensor) -> torch.Tensor:
        """(B, T) SDF (metres, inflated) along the path."""
        _check_xz(xz)
        return self.sdf.query(frames.canonical_to_map(xz, self.start))

    def __call__(self, xz, heading=None):
        pen = torch.relu(self.c - self.sdf_values(xz))
        if self.frames_mask is not None:
            pen = pen * self.frames_mask.to(xz.device).to(xz.dtype)
        return pen.sum(-1)


class BodyObstacleGoal(Goal):
    """Eq. 13 on every joint: ``sum_{i,j} relu(c - d(p_ij))`` over the horizontal positions ``p_ij``
    of all joints ``j`` of frame ``i``, with ``d`` the *raw* distance to the occupied cells (the
    inflated SDF plus its inflation).  It reads the joints (``needs_joints``): the sampler passes
    them as ``joints`` (``(B, T, J, 3)`` canonical, y up); without them the cost is 0.
    """

    name = "body_obstacle"
    needs_joints = True

    def __init__(self, sdf: DistanceMap, start: Pose2D, safe_distance: float = 0.05, name: str = "body_obstacle"):
        self.sdf = sdf
        self.start = start
        self.c = float(safe_distance)
        self.name = name

    def __call__(self, xz, heading=None, joints=None):
        if joints is None:
            return xz.new_zeros(xz.shape[0])
        B = joints.shape[0]
        ground = joints[..., [0, 2]].reshape(B, -1, 2)
        d = obstacle_distance(self.sdf, frames.canonical_to_map(ground, self.start))
        return torch.relu(self.c - d).sum(-1)


class HeadingGoal(Goal):
    """Final (or given-frame) heading: ``1 - cos(yaw(heading[:, f]) - yaw_goal)`` per frame.

    ``yaw`` is the *local* ROS yaw of the start's frame (``frames.yaw_map_to_canonical``); the
    model's heading angle ``r`` becomes a yaw with ``motion.representation.heading_to_yaw``.
    """

    name = "heading"
    needs_heading = True

    def __init__(self, yaw_local, frame_idx: Sequence[int] = (-1,), name: str = "heading"):
        self.yaw = torch.as_tensor(yaw_local, dtype=torch.float32).reshape(-1)
        self.frames = torch.as_tensor(list(frame_idx), dtype=torch.long)
        if self.yaw.numel() not in (1, len(self.frames)):
            raise ValueError("one goal yaw, or one per heading frame")
        self.name = name

    def __call__(self, xz, heading=None):
        if heading is None:
            raise ValueError("HeadingGoal needs the heading (B, T)")
        from .motion.representation import heading_to_yaw

        r = heading[:, self.frames.to(heading.device)]
        yaw = heading_to_yaw(r)
        return (1.0 - torch.cos(yaw - self.yaw.to(r))).sum(-1)


class WeightedSum(Goal):
    """``G = sum_k w_k G_k`` (Sec. 5.3: goals combine additively)."""

    name = "total"

    def __init__(self, terms: Sequence[tuple[float, Goal]]):
        self.items: list[tuple[float, Goal]] = []
        for w, g in terms:
            if isinstance(g, WeightedSum):
                self.items.extend((w * w2, g2) for w2, g2 in g.items)
            else:
                self.items.append((float(w), g))

    @property
    def needs_heading(self):  # type: ignore[override]
        return any(g.needs_heading for _, g in self.items)

    @property
    def needs_joints(self):
        return any(getattr(g, "needs_joints", False) for _, g in self.items)

    def __call__(self, xz, heading=None, joints=None):
        total = xz.new_zeros(xz.shape[0])
        for w, g in self.items:
            if w != 0.0:
                total = total + w * (g(xz, heading, joints) if getattr(g, "needs_joints", False) else g(xz, heading))
        return total

    def terms(self, xz, heading=None, joints=None) -> dict:
        out = {}
        for _, g in self.items:
            out.update({g.name: g(xz, heading, joints)} if getattr(g, "needs_joints", False) else g.terms(xz, heading))
        return out

    def __add__(self, other):
        return WeightedSum(list(self.items) + ([(1.0, other)] if not isinstance(other, WeightedSum)
                                                else list(other.items)))


def point_to_point(frames_idx: Sequence[int], points, T: int, start=(0.0, 0.0)) -> torch.Tensor:
    """Straight point-to-point trajectory (Sec. 5.2) through ``start`` (frame 0) and the keyframes.

    Linear interpolation between consecutive keyframes; constant after the last one.  Returns
    (T, 2) (or (B, T, 2) for (B, K, 2) points).
    """
    pts = torch.as_tensor(points, dtype=torch.float32)
    batched = pts.ndim == 3
    if not batched:
        pts = pts[None]
    B = pts.shape[0]
    f = [0] + [int(v) for v in frames_idx]
    s = torch.as_tensor(start, dtype=torch.float32).reshape(1, 1, 2).expand(B, 1, 2)
    allp = torch.cat([s, pts], 1)
    order = sorted(range(len(f)), key=lambda k: f[k])
    f = [f[k] for k in order]
    allp = allp[:, order]
    t = torch.arange(T, dtype=torch.float32)
    out = allp[:, -1:].expand(B, T, 2).clone()
    for k in range(len(f) - 1):
        a, b = f[k], f[k + 1]
        if b <= a:
            continue
        sel = (t >= a) & (t <= b)
        w = ((t[sel] - a) / (b - a))[None, :, None]
        out[:, sel] = allp[:, k:k + 1] * (1 - w) + allp[:, k + 1:k + 2] * w
    if f[0] > 0:
        out[:, : f[0]] = allp[:, :1]
    return out if batched else out[0]


__all__ = ["Goal", "KeyframeGoal", "TrajectoryGoal", "ObstacleGoal", "HeadingGoal", "WeightedSum",
           "point_to_point"]

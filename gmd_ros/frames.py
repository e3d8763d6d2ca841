"""The only place that converts axes and planar frames.

HumanML3D's canonical frame is y up, and a motion starts at the origin facing +z.  ROS (REP-103)
is z up, x forward, y left.  A person standing in HumanML3D's frame facing +z has +x on their
left, so the proper rotation (a cyclic permutation, determinant +1) is

    ROS (x, y, z) = HumanML3D (z, x, y)

A plan from start pose S is made in S's canonical frame; "local" below means the planar ROS
frame attached to S (x forward along S's yaw, y left).  All functions accept numpy arrays or
torch tensors (differentiable) with the coordinates in the last axis.
"""
from __future__ import annotations

import math

import numpy as np

try:  # torch is a hard dependency of the core, but keep this module importable without it
    import torch
except ImportError:  # pragma: no cover
    torch = None


def _is_torch(a) -> bool:
    return torch is not None and isinstance(a, torch.Tensor)


def _stack(parts, like):
    if _is_torch(like):
        return torch.stack(parts, dim=-1)
    return np.stack(parts, axis=-1)


def _cos_sin(yaw, like):
    if _is_torch(like):
        yaw_t = torch.as_tensor(yaw, dtype=like.dtype, device=like.device)
        return torch.cos(yaw_t), torch.sin(yaw_t)
    return np.cos(yaw), np.sin(yaw)


def hml_to_ros(p):
    """(..., 3) HumanML3D (x, y-up, z) -> ROS (x forward, y left, z up)."""
    return _stack([p[..., 2], p[..., 0], p[..., 1]], p)


def ros_to_hml(p):
    """(..., 3) ROS (x, y, z-up) -> HumanML3D (x, y-up, z)."""
    return _stack([p[..., 1], p[..., 2], p[..., 0]], p)


def ground_hml_to_ros(xz):
    """(..., 2) HumanML3D ground point (x, z) -> ROS ground point (x, y)."""
    return _stack([xz[..., 1], xz[..., 0]], xz)


def ground_ros_to_hml(xy):
    """(..., 2) ROS ground point (x, y) -> HumanML3D ground point (x, z)."""
    return _stack([xy[..., 1], xy[..., 0]], xy)


def wrap_angle(a):
    """Wrap radians to [-pi, pi)."""
    if _is_torch(a):
        return torch.remainder(a + math.pi, 2 * math.pi) - math.pi
    return np.mod(np.asarray(a) + np.pi, 2 * np.pi) - np.pi


def map_to_local(xy, origin_x: float, origin_y: float, origin_yaw: float):
    """(..., 2) points in the map frame -> the planar frame of pose (origin_x, origin_y, origin_yaw)."""
    c, s = _cos_sin(origin_yaw, xy)
    dx, dy = xy[..., 0] - origin_x, xy[..., 1] - origin_y
    return _stack([c * dx + s * dy, -s * dx + c * dy], xy)


def local_to_map(xy, origin_x: float, origin_y: float, origin_yaw: float):
    """(..., 2) points in the planar frame of a pose -> the map frame (inverse of map_to_local)."""
    c, s = _cos_sin(origin_yaw, xy)
    u, v = xy[..., 0], xy[..., 1]
    return _stack([c * u - s * v + origin_x, s * u + c * v + origin_y], xy)


def map_to_canonical(xy, start):
    """(..., 2) map-frame points -> HumanML3D canonical ground (x, z) of a plan starting at ``start``."""
    return ground_ros_to_hml(map_to_local(xy, start.x, start.y, start.yaw))


def canonical_to_map(xz, start):
    """(..., 2) canonical ground (x, z) -> map-frame points (differentiable for torch input)."""
    return local_to_map(ground_hml_to_ros(xz), start.x, start.y, start.yaw)


def yaw_map_to_canonical(yaw, start):
    """A map-frame yaw -> the yaw of the same heading in the start's local ROS frame."""
    return wrap_angle(yaw - start.yaw)


def yaw_canonical_to_map(yaw, start):
    return wrap_angle(yaw + start.yaw)


def canonical_points_to_map(p, start):
    """(..., 3) HumanML3D canonical points (joints) -> (..., 3) map-frame ROS points, z up."""
    ros = hml_to_ros(p)
    xy = local_to_map(ros[..., :2], start.x, start.y, start.yaw)
    return _stack([xy[..., 0], xy[..., 1], ros[..., 2]], ros)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw (about z) of a quaternion; the quaternion need not be normalised (but must be non-zero)."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError(f"quaternion ({x}, {y}, {z}, {w}) has no orientation (norm {n})")
    x, y, z, w = x / n, y / n, z / n, w / n
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def map_points_to_canonical(p, start):
    """(..., 3) map-frame ROS points, z up -> HumanML3D canonical points of a plan starting at ``start``
    (inverse of :func:`canonical_points_to_map`)."""
    xy = map_to_local(p[..., :2], start.x, start.y, start.yaw)
    return ros_to_hml(_stack([xy[..., 0], xy[..., 1], p[..., 2]], p))

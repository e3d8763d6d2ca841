"""Checks of a delivered plan against the raw occupancy grid (no ROS import).

These measure what a user of the plan cares about, independently of the planner's own inflated SDF:

* :func:`body_collisions`  frames in which any joint's horizontal position lies in an occupied or
                           unknown cell (or outside the map);
* :func:`root_clearance`   the root's distance (m) to the nearest occupied/unknown cell edge;
* :func:`speed_burst`      the maximum root speed over the 90th-percentile speed (a burst at the
                           ends shows as a ratio well above 1);
* :func:`goal_error`       the distance of the last root point to the goal (the heading error is
                           :func:`gmd_ros.motion.metrics.heading_error`).
"""
from __future__ import annotations

import numpy as np

from . import frames
from .maps import OccupancyGrid, SignedDistanceField
from .types import FPS, Pose2D

__all__ = ["obstacle_cells", "body_collisions", "root_clearance", "root_speeds", "speed_burst",
           "goal_error"]


def obstacle_cells(grid: OccupancyGrid, occupied_threshold: int = 65) -> np.ndarray:
    """Boolean (height, width): occupied (>= threshold) or unknown (-1) cells."""
    a = grid.as_array()
    return (a >= occupied_threshold) | (a < 0)


def body_collisions(joints: np.ndarray, grid: OccupancyGrid, occupied_threshold: int = 65) -> np.ndarray:
    """Boolean (frames, joints): the joint's (x, y) is in an obstacle cell or outside the map.

    ``joints`` is ``(frames, joints, 3)`` in the grid's frame (z up); only x and y are looked at.
    """
    j = np.asarray(joints, np.float64)
    if j.ndim != 3 or j.shape[-1] != 3:
        raise ValueError(f"joints must be (frames, joints, 3), got shape {j.shape}")
    xy = j[..., :2].reshape(-1, 2)
    inside = grid.contains(xy)
    hit = ~inside
    cells = grid.cell_of(xy[inside])  # (n, 2) as (col i, row j)
    hit[inside] = obstacle_cells(grid, occupied_threshold)[cells[:, 1], cells[:, 0]]
    return hit.reshape(j.shape[:2])


def root_clearance(root_xy: np.ndarray, grid: OccupancyGrid, occupied_threshold: int = 65,
                   sdf: SignedDistanceField | None = None) -> np.ndarray:
    """Distance (m) of each root point to the nearest obstacle cell edge (negative inside one).

    ``sdf`` may pass a precomputed ``SignedDistanceField.from_grid(grid, inflation=0)``.
    """
    if sdf is None:
        sdf = SignedDistanceField.from_grid(grid, occupied_threshold=occupied_threshold, unknown="obstacle")
    if sdf.inflation != 0.0:
        raise ValueError("root_clearance needs the raw (uninflated) distance field")
    return sdf.query_np(np.asarray(root_xy, np.float64)[..., :2])


def root_speeds(root_xy: np.ndarray, fps: int = FPS) -> np.ndarray:
    """Horizontal root speed (m/s) between adjacent frames, ``(frames - 1,)``."""
    xy = np.asarray(root_xy, np.float64)[:, :2]
    return np.linalg.norm(np.diff(xy, axis=0), axis=1) * fps


def speed_burst(root_xy: np.ndarray, fps: int = FPS) -> float:
    """max speed / 90th-percentile speed over the whole plan (first and last frames included).

    A plan standing still (p90 below 5 cm/s) has no burst by definition (returns 1.0 unless its
    maximum exceeds 5 cm/s, where the ratio to 5 cm/s is returned).
    """
    v = root_speeds(root_xy, fps)
    if v.size == 0:
        return 1.0
    p90 = max(float(np.percentile(v, 90)), 0.05)
    return max(float(v.max()) / p90, 1.0) if v.max() > 0.05 else 1.0


def goal_error(root: np.ndarray, goal: Pose2D) -> float:
    """Distance (m) of a plan's last root point ``root[-1, :2]`` (map frame) to the goal."""
    end = np.asarray(root, np.float64)[-1, :2]
    return float(np.linalg.norm(end - [goal.x, goal.y]))

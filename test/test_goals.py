"""Goal functions (Eq. 11-13), heading, weighted sums."""
import math

import numpy as np
import pytest
import torch
from harness import grid_4x2

from gmd_ros import frames
from gmd_ros.goals import (HeadingGoal, KeyframeGoal, ObstacleGoal, TrajectoryGoal, WeightedSum,
                           point_to_point)
from gmd_ros.maps import OccupancyGrid, SignedDistanceField
from gmd_ros.types import Pose2D


def line(B=2, T=10, vx=0.0, vz=0.1):
    t = torch.arange(T, dtype=torch.float32)
    xz = torch.stack([vx * t, vz * t], -1)
    return xz.expand(B, T, 2).clone()


def test_keyframe_goal_eq12():
    xz = line()
    g = KeyframeGoal([3, 9], [[0.0, 0.3], [0.0, 0.9]])
    c = g(xz)
    assert c.shape == (2,) and torch.allclose(c, torch.zeros(2), atol=1e-3)
    g2 = KeyframeGoal([9], [[0.3, 0.5]])
    assert g2(xz)[0].item() == pytest.approx(0.5, abs=1e-4)  # |(0.3, 0.4)| = 0.5
    assert g2.mask(10).tolist() == [False] * 9 + [True]
    with pytest.raises(ValueError):
        KeyframeGoal([12], [[0, 0]])(xz)
    # gradient only at keyframes, pointing from target to prediction
    x = xz.clone().requires_grad_(True)
    g2(x).sum().backward()
    assert x.grad[:, :9].abs().max() == 0
    assert torch.allclose(x.grad[0, 9], torch.tensor([-0.6, 0.8]), atol=1e-3)


def test_keyframe_goal_zero_distance_gradient_is_finite():
    xz = line().requires_grad_(True)
    KeyframeGoal([3], [[0.0, 0.3]])(xz).sum().backward()
    assert torch.isfinite(xz.grad).all()


def test_trajectory_goal_eq11():
    xz = line(T=5)
    tgt = xz[0] + torch.tensor([0.1, 0.0])
    assert TrajectoryGoal(tgt)(xz)[0].item() == pytest.approx(0.5, abs=1e-4)
    m = torch.tensor([True, False, False, False, True])
    assert TrajectoryGoal(tgt, mask=m)(xz)[0].item() == pytest.approx(0.2, abs=1e-4)
    with pytest.raises(ValueError):
        TrajectoryGoal(tgt[:3])(xz)


def square_sdf():
    a = np.zeros((100, 100), np.int8)
    a[40:60, 40:60] = 100  # 1 m square centred at (2.5, 2.5), res 0.05
    return SignedDistanceField.from_grid(OccupancyGrid.from_array(a, 0.05), outside="clamp")


def test_obstacle_goal_eq13_uses_map_frame():
    sdf = square_sdf()
    start = Pose2D(1.0, 2.5, 0.0)  # facing +x (map) toward the square
    # canonical z forward = map x: points 0.5 .. 3.0 m ahead pass through the square
    T = 6
    xz = torch.zeros(1, T, 2)
    xz[0, :, 1] = torch.linspace(0.0, 3.0, T)
    goal = ObstacleGoal(sdf, start, safe_distance=0.2)
    mp = frames.canonical_to_map(xz, start)
    assert torch.allclose(mp[0, :, 1], torch.full((T,), 2.5))
    vals = goal.sdf_values(xz)
    expect = torch.relu(0.2 - vals).sum(-1)
    assert goal(xz).item() == pytest.approx(expect.item())
    assert goal(xz).item() > 0.5
    # a path that stays 1 m away has zero cost
    away = torch.zeros(1, T, 2)
    away[0, :, 0] = 1.8  # canonical x = map +y (left)
    away[0, :, 1] = torch.linspace(0.0, 0.8, T)
    assert goal(away).item() == 0.0
    # gradient flows back to the canonical points
    x = xz.clone().requires_grad_(True)
    goal(x).sum().backward()
    assert x.grad.abs().sum() > 0


def test_heading_goal():
    from gmd_ros.motion import representation as rep
    yaw = 0.7
    r = rep.yaw_to_heading(torch.tensor(yaw))
    heading = torch.full((2, 8), float(r))
    g = HeadingGoal(yaw)
    xz = line(T=8)
    assert torch.allclose(g(xz, heading), torch.zeros(2), atol=1e-5)
    g2 = HeadingGoal(yaw + math.pi)
    assert g2(xz, heading)[0].item() == pytest.approx(2.0, abs=1e-4)
    with pytest.raises(ValueError):
        g(xz)


def test_weighted_sum_and_terms():
    xz = line()
    a = KeyframeGoal([9], [[0.3, 0.5]])
    b = TrajectoryGoal(xz[0] + torch.tensor([0.1, 0.0]), name="traj")
    s = 2.0 * a + b
    assert isinstance(s, WeightedSum)
    tot = s(xz)
    assert tot[0].item() == pytest.approx(2 * 0.5 + 1.0, abs=1e-3)
    terms = s.terms(xz)
    assert set(terms) == {"keyframe", "traj"}
    assert terms["keyframe"][0].item() == pytest.approx(0.5, abs=1e-4)


def test_point_to_point():
    p = point_to_point([10, 20], [[1.0, 0.0], [1.0, 1.0]], T=30)
    assert p.shape == (30, 2)
    assert torch.allclose(p[0], torch.zeros(2)) and torch.allclose(p[5], torch.tensor([0.5, 0.0]))
    assert torch.allclose(p[15], torch.tensor([1.0, 0.5])) and torch.allclose(p[29], torch.tensor([1.0, 1.0]))


def test_obstacle_goal_frame_mask_counts_only_its_frames():
    sdf = SignedDistanceField.from_grid(grid_4x2(), inflation=0.0)  # free: SDF = distance to the edge
    start = Pose2D(2.0, 1.0, 0.0)  # the map's centre: 1 m from the nearest edge
    xz = torch.zeros(2, 5, 2)
    full = ObstacleGoal(sdf, start, safe_distance=1.5)
    per_frame = torch.relu(1.5 - full.sdf_values(xz))  # (2, 5), 0.5 each
    assert full(xz).tolist() == pytest.approx(per_frame.sum(-1).tolist())
    mask = [True, False, False, True, False]
    masked = ObstacleGoal(sdf, start, safe_distance=1.5, frames_mask=mask)
    assert masked(xz).tolist() == pytest.approx((per_frame[:, [0, 3]].sum(-1)).tolist())
    assert masked(xz).dtype == xz.dtype and masked(xz).shape == (2,)


def test_heading_goal_without_a_heading_says_so():
    from gmd_ros.goals import HeadingGoal

    with pytest.raises(ValueError, match=r"^HeadingGoal needs the heading \(B, T\)$"):
        HeadingGoal(0.5)(torch.zeros(1, 4, 2))


@pytest.mark.parametrize("p,want", [(1.0, 7.0), (2.0, 5.0), (3.0, (27 + 64) ** (1 / 3))])
def test_keyframe_goal_norms(p, want):
    from gmd_ros.goals import KeyframeGoal

    xz = torch.zeros(2, 4, 2)
    g = KeyframeGoal([1, 3], [[3.0, 4.0], [0.0, 0.0]], p=p)
    assert g.per_keyframe(xz)[:, 0].tolist() == pytest.approx([want, want], abs=1e-3)
    assert g(xz).tolist() == pytest.approx([want, want], abs=0.01)  # the second is met (eps^(1/p) left)
    with pytest.raises(ValueError, match=r"^keyframe frame 4 past trajectory length 4$"):
        KeyframeGoal([4], [[0.0, 0.0]], p=p)(xz)

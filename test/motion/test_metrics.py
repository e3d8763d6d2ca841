"""Metric cases with known answers (gmd_ros.motion.metrics)."""
import math

import numpy as np
import pytest
import torch

from gmd_ros.maps import SignedDistanceField
from gmd_ros.motion import metrics as M
from gmd_ros.motion import skeleton as sk


def standing(T=40, foot_height=0.02) -> np.ndarray:
    pose = sk.rest_pose()
    pose[:, 1] += foot_height - pose[10, 1]  # toes (joints 10, 11) at foot_height
    return np.broadcast_to(pose, (T, 22, 3)).copy()


def test_skating_sliding_foot_is_one_standing_is_zero():
    j = standing()
    assert M.foot_skating_ratio(j) == 0.0
    slide = j.copy()
    slide[:, 10, 2] += 1.0 * np.arange(40) / 20.0  # left foot slides at 1 m/s while in contact
    assert M.foot_skating_ratio(slide) == 1.0
    # the same slide above the 5 cm contact height is not skating
    lifted = slide.copy()
    lifted[:, 10, 1] = 0.08
    assert M.foot_skating_ratio(lifted) == 0.0
    # sliding slower than 0.5 m/s is not skating
    slow = j.copy()
    slow[:, 11, 0] += 0.3 * np.arange(40) / 20.0
    assert M.foot_skating_ratio(slow) == 0.0
    # half of the frames sliding -> about half
    half = j.copy()
    half[20:, 10, 2] += 1.0 * np.arange(20) / 20.0
    assert abs(M.foot_skating_ratio(half) - 19 / 39) < 0.06
    # batched and torch
    out = M.foot_skating_ratio(torch.tensor(np.stack([j, slide])))
    np.testing.assert_allclose(out, [0.0, 1.0])


def test_contact_shares_tell_standing_from_sliding_and_floating():
    j = standing()
    assert M.foot_contact_shares(j) == dict(per_foot=1.0, support=1.0, double=1.0)
    slide = j.copy()
    slide[:, 10, 2] += 1.0 * np.arange(40) / 20.0  # left foot slides: the right one still stands
    assert M.foot_contact_shares(slide) == dict(per_foot=0.5, support=1.0, double=0.0)
    floating = j.copy()
    floating[:, [10, 11], 1] = 0.08  # both toes 8 cm up: skating 0, but nothing stands
    assert M.foot_skating_ratio(floating) == 0.0
    assert M.foot_contact_shares(floating) == dict(per_foot=0.0, support=0.0, double=0.0)
    with pytest.raises(ValueError, match="at least 2 frames"):
        M.foot_contact_shares(j[:1])


def test_stride_amplitude_is_the_toes_swing_about_the_pelvis():
    j = standing()
    glide = j + np.array([0.0, 0.0, 1.0])[None, None] * (np.arange(40) / 20.0)[:, None, None]
    assert M.stride_amplitude(j) < 1e-12 and M.stride_amplitude(glide) < 1e-12  # legs held under the body
    swing = j.copy()
    swing[:, 10, 2] += 0.3 * np.sin(np.linspace(0, 4 * np.pi, 40, endpoint=False))  # left toe +-0.3 m along z
    # std of a sine of amplitude 0.3 is 0.3 / sqrt(2); one of 2 toes x 2 axes moves: a quarter of it
    assert M.stride_amplitude(swing) == pytest.approx(0.3 / math.sqrt(2) / 4, rel=1e-9)


def test_keyframe_errors_all_30cm_off():
    T = 120
    pred = np.stack([np.linspace(0, 5, T), np.zeros(T)], -1)
    frames = np.array([10, 30, 60, 90, 119])
    target = pred[frames] + np.array([0.0, 0.3])
    e = M.keyframe_errors(pred, target, frames)
    assert e.loc_err[0.2] == 1.0 and e.loc_err[0.5] == 0.0
    assert e.traj_err[0.2] == 1.0 and e.traj_err[0.5] == 0.0
    assert abs(e.avg_err - 0.30) < 1e-9
    # two samples: one perfect, one with a single keyframe 1 m off
    pred2 = np.stack([pred, pred])
    tgt2 = np.stack([pred[frames], pred[frames]])
    tgt2[1, 2] += [1.0, 0.0]
    e2 = M.keyframe_errors(pred2, tgt2, frames)
    assert e2.traj_err[0.2] == 0.5 and e2.loc_err[0.2] == pytest.approx(0.1)
    assert e2.avg_err == pytest.approx(0.1)


def test_trajectory_diversity_known():
    base = np.stack([np.linspace(0, 3, 50), np.zeros(50)], -1)
    s = np.stack([base + [0, 0.2], base - [0, 0.2]])
    assert M.trajectory_diversity(s) == pytest.approx(0.2)
    assert M.trajectory_diversity(np.stack([base, base, base])) == pytest.approx(0.0, abs=1e-12)


def disc_sdf(centre=(2.0, 0.0), radius=0.5, res=0.02):
    """The exact signed distance to a disc, sampled on an 8 x 12 m field (origin (-2, -6))."""
    from gmd_ros.types import Pose2D

    origin = Pose2D(-2.0, -6.0, 0.0)
    cx, cy = np.meshgrid(origin.x + (np.arange(400) + 0.5) * res, origin.y + (np.arange(600) + 0.5) * res)
    values = np.hypot(cx - centre[0], cy - centre[1]) - radius
    return SignedDistanceField(values, res, origin, outside="clamp")


def test_obstacle_penetration_with_circle_sdf():
    circle = disc_sdf()  # obstacle: disc of radius 0.5 m at (2, 0), map frame
    x = np.linspace(0.05, 3.95, 40)  # 0.1 m steps, none within 5 cm of the disc's edge (or of it + 0.3 m)
    root = np.stack([x, np.zeros_like(x)], -1)
    inside = np.sum(np.abs(x - 2.0) < 0.5)
    assert inside == 10
    assert M.obstacle_penetration(root, circle) == pytest.approx(inside / 40)
    with_radius = np.sum(np.abs(x - 2.0) < 0.8)
    assert M.obstacle_penetration(root, circle, radius=0.3) == pytest.approx(with_radius / 40)
    far = root + [0, 5.0]
    assert M.obstacle_penetration(far, circle, radius=0.3) == 0.0


def test_heading_error_wraps():
    assert M.heading_error(0.1, -0.1) == pytest.approx(0.2)
    assert M.heading_error(math.pi - 0.1, -math.pi + 0.1) == pytest.approx(0.2)
    np.testing.assert_allclose(M.heading_error(np.array([0.0, math.pi / 2]), 0.0), [0.0, math.pi / 2])


def test_mean_jerk_known():
    t = np.arange(30) / 20.0
    j = np.zeros((30, 22, 3))
    j[..., 0] = (t ** 3)[:, None]  # x = t^3 -> jerk 6 m/s^3 everywhere
    assert M.mean_jerk(j) == pytest.approx(6.0, rel=1e-6)
    j[..., 0] = (2.0 * t ** 2)[:, None]  # constant acceleration -> zero jerk
    assert M.mean_jerk(j) == pytest.approx(0.0, abs=1e-6)


def test_metric_validation():
    with pytest.raises(ValueError, match=r"joints must have shape \(\.\.\., N, 22, 3\), got \(10, 21, 3\)"):
        M.foot_skating_ratio(np.zeros((10, 21, 3)))
    bad = standing(10)
    bad[2, 3, 0] = np.nan
    with pytest.raises(ValueError, match="joints contains NaN"):
        M.foot_skating_ratio(bad)
    bad[2, 3, 0] = np.inf
    with pytest.raises(ValueError, match="joints contains inf"):
        M.mean_jerk(bad)
    with pytest.raises(ValueError, match="frames must lie in"):
        M.keyframe_errors(np.zeros((10, 2)), np.zeros((2, 2)), [3, 10])
    with pytest.raises(ValueError, match="pred_xz must have shape"):
        M.keyframe_errors(np.zeros((10, 3)), np.zeros((2, 2)), [3, 4])
    with pytest.raises(ValueError, match="at least 2 samples"):
        M.trajectory_diversity(np.zeros((1, 5, 2)))
    with pytest.raises(ValueError, match="root_xy contains NaN"):
        M.obstacle_penetration(np.array([[np.nan, 0.0]]), disc_sdf())
    with pytest.raises(ValueError, match="goal_yaw contains inf"):
        M.heading_error(0.0, np.inf)


def test_jitter_of_sines_follows_the_gaussian_gain():
    T, sigma = 400, 2.0
    t = np.arange(T)[:, None]
    j = np.zeros((T, 22, 3))
    j[..., 0] = 0.03 * np.sin(2 * np.pi * 0.01 * t)  # a 0.2 Hz sway, 3 cm amplitude on every joint
    assert M.jitter(j, sigma) < 0.03  # under 1 % of the amplitude (the smoothing keeps it; ends aside)
    j[..., 0] = 0.03 * np.sin(2 * np.pi * 0.25 * t)  # a 5 Hz shake: the smoothing removes it
    gain = math.exp(-2 * math.pi ** 2 * sigma ** 2 * 0.25 ** 2)
    assert M.jitter(j, sigma) == pytest.approx(3.0 * (1 - gain) / math.sqrt(2), rel=0.03)
    assert M.jitter(j + np.array([1.0, 2.0, 3.0])) == pytest.approx(M.jitter(j))  # translation invariant
    with pytest.raises(ValueError, match="sigma"):
        M.jitter(j, 0.0)
    with pytest.raises(ValueError, match="2 frames"):
        M.jitter(j[:1])

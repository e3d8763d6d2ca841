"""The 263-d HumanML3D features (gmd_ros.motion.representation): round trips, canonical frames,
the layout, the heading convention, the statistics, the input checks."""
import math

import numpy as np
import pytest
import torch
from harness import walk_joints

from gmd_ros import frames
from gmd_ros.motion import representation as rep
from gmd_ros.motion import skeleton as sk

MM = 1e-3


def rigid_walker(direction_xz, frames_n=30, speed=1.0, start=(0.5, -0.3)) -> np.ndarray:
    """Rest-pose body facing ``direction_xz`` (hml) and translating along it."""
    d = np.asarray(direction_xz, float) / np.linalg.norm(direction_xz)
    alpha = math.atan2(d[0], d[1])  # R_y(alpha) maps +z onto d
    rot = np.zeros((frames_n, 22, 4))
    rot[..., 0] = 1.0
    rot[:, 0] = sk.quat_about_y(np.full(frames_n, alpha))
    t = np.arange(frames_n) / 20.0
    root = np.zeros((frames_n, 3))
    root[:, 0] = start[0] + speed * t * d[0]
    root[:, 2] = start[1] + speed * t * d[1]
    root[:, 1] = 0.9
    return sk.forward_kinematics(root, rot)


@pytest.mark.parametrize("absolute", [True, False])
def test_joints_features_joints_round_trip(absolute):
    j = walk_joints(frames=60, turn_rate=0.8, yaw=0.7, start_xz=(2.0, -1.0))
    f = rep.joints_to_features(j, absolute=absolute)
    assert f.shape == (59, 263)
    can = rep.canonicalize_joints(j)
    back = rep.features_to_joints(f, absolute=absolute)
    assert np.abs(back - can[:-1]).max() < MM
    # torch path gives the same and is differentiable
    ft = torch.tensor(f, requires_grad=True)
    bt = rep.features_to_joints(ft, absolute=absolute)
    assert np.abs(bt.detach().numpy() - back).max() < 1e-9
    bt[..., 0].sum().backward()
    assert ft.grad.abs().sum() > 0


def test_non_canonical_input_is_canonicalised_or_kept():
    j = walk_joints(frames=30, yaw=2.0, start_xz=(3.0, 4.0))
    j = j + np.array([0.0, 0.25, 0.0])  # floating above the floor
    can = rep.canonicalize_joints(j)
    assert np.allclose(can[0, 0, [0, 2]], 0.0, atol=1e-12)
    assert abs(can[..., 1].min()) < 1e-12
    fwd0 = rep.facing_directions(can)[0]
    np.testing.assert_allclose(fwd0, [0.0, 1.0], atol=1e-9)
    f = rep.joints_to_features(j)
    assert abs(f[0, 0]) < 1e-9 and np.allclose(f[0, 1:3], 0, atol=1e-9)
    # without canonicalisation, the absolute variant keeps the actual placement
    f_raw = rep.joints_to_features(j, canonicalize=False)
    assert np.abs(rep.features_to_joints(f_raw) - j[:-1]).max() < MM
    # canonicalisation preserves shape (distances between joints)
    d = lambda a: np.linalg.norm(a[:, 15] - a[:, 10], axis=-1)
    np.testing.assert_allclose(d(can), d(j), atol=1e-12)


def test_relative_absolute_conversion():
    j = walk_joints(frames=50, turn_rate=-0.7, yaw=0.0)
    fa = rep.joints_to_features(j, absolute=True)
    fr = rep.joints_to_features(j, absolute=False)
    np.testing.assert_allclose(rep.relative_to_absolute(fr), fa, atol=1e-9)
    np.testing.assert_allclose(rep.absolute_to_relative(fa)[:-1], fr[:-1], atol=1e-9)
    # batched torch
    fb = torch.tensor(np.stack([fr, fr]))
    np.testing.assert_allclose(rep.relative_to_absolute(fb).numpy()[1], fa, atol=1e-9)
    r, xz, y = rep.root_from_features(fa)
    np.testing.assert_allclose(xz, rep.canonicalize_joints(j)[:-1, 0][:, [0, 2]], atol=1e-9)
    r2, xz2, _ = rep.root_from_features(fr, absolute=False)
    np.testing.assert_allclose(r2, r, atol=1e-9)
    np.testing.assert_allclose(xz2, xz, atol=1e-9)


def test_feature_layout_and_contacts():
    sl = rep.feature_slices()
    assert [sl[k].stop - sl[k].start for k in ("heading", "root_xz", "root_y", "ric", "rot", "vel", "contact")] == [1, 2, 1, 63, 126, 66, 4]
    # standing still: all feet in contact, zero velocities
    j = np.broadcast_to(sk.rest_pose() + [0, 0.9, 0], (10, 22, 3)).copy()
    f = rep.joints_to_features(j)
    assert np.all(f[:, sl["contact"]] == 1)
    assert np.allclose(f[:, sl["vel"]], 0)
    # fast translation: no contacts (0.1 m/frame squared = 0.01 > 0.002)
    j2 = j.copy()
    j2[:, :, 2] += 0.1 * np.arange(10)[:, None]
    f2 = rep.joints_to_features(j2)
    assert np.all(f2[:, sl["contact"]] == 0)
    np.testing.assert_allclose(f2[:, sl["vel"]].reshape(9, 22, 3)[..., 2], 0.1, atol=1e-12)
    # the rot dims of the rest pose are identity rotations in 6D
    np.testing.assert_allclose(f[0, sl["rot"]].reshape(21, 6), np.broadcast_to([1, 0, 0, 0, 1, 0], (21, 6)), atol=1e-12)


@pytest.mark.parametrize("direction", [(0, 1), (1, 0), (-1, 0), (1, 1), (-0.3, -1), (0.2, -1)])
def test_heading_convention_matches_travel_direction(direction):
    j = rigid_walker(direction)
    f = rep.joints_to_features(j, canonicalize=False)
    r, xz, _ = rep.root_from_features(f)
    yaw = rep.heading_to_yaw(r)
    travel_ros = frames.ground_hml_to_ros(xz[-1] - xz[0])
    travel_yaw = math.atan2(travel_ros[1], travel_ros[0])
    assert np.abs(frames.wrap_angle(yaw - travel_yaw)).max() < 1e-6
    # the contract's facing formula: (x, z) = (-sin 2r, cos 2r)
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    np.testing.assert_allclose(np.stack([-np.sin(2 * r), np.cos(2 * r)], -1), np.broadcast_to(d, (len(r), 2)), atol=1e-9)
    # yaw_to_heading inverts heading_to_yaw (mod pi in r)
    assert abs(frames.wrap_angle(heading_to_yaw_of(rep.yaw_to_heading(travel_yaw)) - travel_yaw)) < 1e-9


def heading_to_yaw_of(r):
    return float(rep.heading_to_yaw(np.asarray(r)))


def test_heading_of_turning_walk_follows_travel():
    j = walk_joints(frames=80, turn_rate=0.5, yaw=0.0)
    f = rep.joints_to_features(j)
    r, xz, _ = rep.root_from_features(f)
    v = frames.ground_hml_to_ros(xz[1:] - xz[:-1])
    travel = np.arctan2(v[:, 1], v[:, 0])
    assert np.abs(frames.wrap_angle(rep.heading_to_yaw(r[1:]) - travel)).max() < 0.1  # torso sway
    assert rep.heading_to_yaw(r[-1]) > 1.0  # turned left (counter-clockwise in ROS) by ~2 rad


def test_mean_std_group_averaged():
    rng = np.random.default_rng(0)
    feats = [rng.normal(size=(20, 263)) * np.linspace(0.5, 2, 263) for _ in range(3)]
    mean, std = rep.compute_mean_std(feats)
    assert mean.shape == std.shape == (263,)
    data = np.concatenate(feats)
    np.testing.assert_allclose(mean, data.mean(0), atol=1e-6)
    for name, s in rep.feature_slices().items():
        assert np.allclose(std[s], data.std(0)[s].mean(), atol=1e-5), name
    # constant groups get std 1 (no division by zero)
    const = [np.ones((5, 263))]
    _, std1 = rep.compute_mean_std(const)
    assert np.all(std1 == 1.0)
    x = rep.normalize(data, mean, std)
    np.testing.assert_allclose(rep.denormalize(x, mean, std), data, atol=1e-5)


# ----------------------------------------------------------------------------- validation


def test_bad_inputs_raise_value_error():
    good = walk_joints(frames=10)
    with pytest.raises(ValueError, match=r"joints must have shape \(N, 22, 3\), got \(10, 21, 3\)"):
        rep.joints_to_features(good[:, :21])
    bad = good.copy()
    bad[3, 4, 1] = np.nan
    with pytest.raises(ValueError, match="joints contains NaN"):
        rep.joints_to_features(bad)
    bad[3, 4, 1] = np.inf
    with pytest.raises(ValueError, match="joints contains inf"):
        rep.canonicalize_joints(bad)
    with pytest.raises(ValueError, match="at least 2 frames"):
        rep.joints_to_features(good[:1])
    with pytest.raises(ValueError, match=r"features must have shape \(\.\.\., N, 263\), got \(5, 262\)"):
        rep.features_to_joints(np.zeros((5, 262)))
    f = np.zeros((5, 263))
    f[2, 100] = np.nan
    with pytest.raises(ValueError, match="features contains NaN"):
        rep.features_to_joints(torch.tensor(f))
    with pytest.raises(ValueError, match="rotations must have shape"):
        sk.forward_kinematics(np.zeros((4, 3)), np.zeros((4, 21, 4)))
    with pytest.raises(ValueError, match="disagree on frames"):
        sk.forward_kinematics(np.zeros((4, 3)), np.ones((5, 22, 4)))
    with pytest.raises(ValueError, match="features_list"):
        rep.compute_mean_std([])

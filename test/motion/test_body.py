"""A body that moves like a person (gmd_ros.motion.body): rigid bones, the hips with the root, a
still trunk, continuous joins, the lead-in pose."""
import math

import numpy as np
from harness import stretched_walk

from gmd_ros.motion import plausibility as P
from gmd_ros.motion import skeleton as sk
from gmd_ros.motion.body import BONE_LENGTHS, MAX_TWIST, blend_join, lead_in_features, rigid_body, rigid_projection
from gmd_ros.motion.representation import features_to_joints


# ---------------------------------------------------------------------------- the rigid skeleton
def test_rigid_body_has_the_skeletons_bone_lengths_and_stays_close():
    clean, noisy = stretched_walk()
    yaw = P.body_yaw(clean)
    out = rigid_body(noisy, yaw)
    lengths = np.linalg.norm(out[:, 1:] - out[:, sk.PARENTS[1:]], axis=-1)
    np.testing.assert_allclose(lengths, np.broadcast_to(BONE_LENGTHS[1:], lengths.shape), atol=1e-9)
    assert P.bone_length_spread(noisy) > 0.01 and P.bone_length_spread(out) < 1e-9
    assert np.abs(out[:, 0] - noisy[:, 0]).max() < 1e-12  # the root is the model's
    assert np.linalg.norm(out - clean, axis=-1).mean() < 0.06


def test_rigid_body_turns_the_hips_with_the_root():
    clean, _ = stretched_walk()
    yaw = P.body_yaw(clean)
    T = len(clean)
    twisted = np.array(clean)  # hips and everything twisted 40 degrees away from the root, and back
    ang = np.radians(40.0) * np.sin(np.linspace(0, 3 * np.pi, T))
    rel = twisted - twisted[:, :1] * [1, 0, 1]
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    twisted = twisted[:, :1] * [1, 0, 1] + np.stack([c * rel[..., 0] + s * rel[..., 2], rel[..., 1],
                                                     -s * rel[..., 0] + c * rel[..., 2]], -1)
    assert np.degrees(P.body_root_offset(twisted, yaw)).max() > 35
    out = rigid_body(twisted, yaw)
    assert P.body_root_offset(out, yaw).max() <= MAX_TWIST + math.radians(1.0)


def test_rigid_body_removes_the_trunks_gait_rate_rocking():
    """A torso rocking 20 degrees at the gait's rate (the model's does) is delivered nearly still,
    its slow lean kept."""
    clean, _ = stretched_walk(120)
    yaw = P.body_yaw(clean)
    rocked = np.array(clean)
    t = np.arange(len(clean)) / 20.0
    ang = np.radians(20.0) * np.sin(2 * np.pi * 1.8 * t) + np.radians(10.0) * t / t[-1]  # rock + slow lean
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    upper = [3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21]
    rel = rocked[:, upper] - rocked[:, :1]  # rotated about the pelvis in the body's sagittal plane
    rocked[:, upper] = rocked[:, :1] + np.stack([rel[..., 0], c * rel[..., 1] - s * rel[..., 2],
                                                 s * rel[..., 1] + c * rel[..., 2]], -1)
    def lean(j):  # degrees, the pelvis -> neck line's tilt toward the body's front
        across = j[:, 1] - j[:, 2]
        fwd = np.cross(across, [0.0, 1.0, 0.0])
        fwd /= np.linalg.norm(fwd, axis=-1, keepdims=True)
        v = j[:, 12] - j[:, 0]
        return np.degrees(np.arctan2((v * fwd).sum(-1), v[:, 1]))[15:-15]

    out = rigid_body(rocked, yaw)
    assert np.std(np.diff(lean(rocked))) > 3.0
    assert np.std(np.diff(lean(out))) < 0.5  # the rocking is gone ...
    slow = lean(out) - lean(clean)
    assert abs(slow[-10:].mean() - slow[:10].mean()) > 4.0  # ... the slow lean (6.7 degrees there) mostly not


def test_rigid_projection_keeps_directions():
    _, noisy = stretched_walk()
    out = rigid_projection(noisy)
    for c in (4, 12, 20):
        d0 = noisy[:, c] - noisy[:, sk.PARENTS[c]]
        d1 = out[:, c] - out[:, sk.PARENTS[c]]
        np.testing.assert_allclose(np.cross(d0, d1), 0.0, atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(d1, axis=-1), BONE_LENGTHS[c], atol=1e-9)


def test_blend_join_removes_a_one_metre_jump():
    clean, _ = stretched_walk(40)
    before, after = clean[:20], np.array(clean[19:])
    after[:, :, 0] += 1.0  # the next piece starts 1 m away
    joined = np.concatenate([before, blend_join(before, after)[1:]])
    assert P.joint_speed(np.concatenate([before, after[1:]])).max() > 15.0
    assert P.joint_speed(joined).max() < P.joint_speed(clean).max() + 1.0 / 10 * 20 * 1.6


def test_lead_in_features_reproduce_the_last_pose():
    clean, _ = stretched_walk(30)
    f = lead_in_features(clean[-2:])
    assert f.shape == (1, 263)
    f = f[0]
    start = clean[-1, 0] * [1, 0, 1]
    pose = features_to_joints(np.stack([f, f]))[0]
    np.testing.assert_allclose(pose, clean[-1] - start, atol=1e-6)
    assert f[0] == 0.0 and np.all(f[1:3] == 0.0)


def test_lead_in_features_of_an_overlap_reproduce_its_frames():
    """A lead-in of the frame before the start, the start and 6 frames after it: the features of
    the 7 frames from the start, whose joints are those frames in the start's frame."""
    clean, _ = stretched_walk(30)  # walking along +z: frame 10's canonical frame is a shift
    lead = clean[9:17] - clean[10, 0] * [1, 0, 1]
    f = lead_in_features(lead)
    assert f.shape == (7, 263)
    np.testing.assert_allclose(features_to_joints(f), lead[1:], atol=1e-5)


# ---------------------------------------------------------------------------- the planner's delivered body


def test_a_join_keeps_a_standing_foot_where_it_stands_until_it_lifts():
    from gmd_ros import frames
    from gmd_ros.motion import skeleton as sk
    from gmd_ros.motion.body import JOIN_FRAMES, LEGS, blend_join, planted

    rest = frames.hml_to_ros(np.asarray(sk.rest_pose(), np.float64))
    rest[:, 2] -= rest[:, 2].min()
    before = np.repeat(rest[None], 20, 0)  # standing still
    after = np.repeat(rest[None], 40, 0) + np.array([0.06, 0.04, 0.0])  # the next plan stands 7 cm off
    lift = 15
    left_foot = [LEGS[0][2], LEGS[0][3]]
    after[lift:, left_foot, 2] += np.linspace(0.02, 0.3, 40 - lift)[:, None]  # the left foot lifts at frame 15
    out = blend_join(before, after)
    foot = LEGS[0][3]
    assert planted(out, foot)[:lift].all()
    assert np.abs(out[:lift, foot, :2] - before[-1, foot, :2]).max() < 1e-3  # stays put (a straight knee: < 1 mm)
    right = LEGS[1][3]
    assert np.abs(out[:, right, :2] - before[-1, right, :2]).max() < 1e-3  # never lifted: stays put
    swing = lift + 5 + JOIN_FRAMES  # the foot counts as lifted once 5 cm up or faster than 0.5 m/s
    assert np.abs(out[swing:, foot] - after[swing:, foot]).max() < 1e-6  # its offset faded over the swing
    lengths = np.linalg.norm(out[:, 1:] - out[:, sk.PARENTS[1:]], axis=-1)
    assert np.allclose(lengths, lengths[0], atol=1e-9)  # bones kept


def test_a_join_holds_a_standing_foot_where_the_next_motions_own_foot_creeps_over_the_floor():
    from gmd_ros import frames
    from gmd_ros.motion import skeleton as sk
    from gmd_ros.motion.body import LEGS, blend_join, planted

    rest = frames.hml_to_ros(np.asarray(sk.rest_pose(), np.float64))
    rest[:, 2] -= rest[:, 2].min()
    before = np.repeat(rest[None], 20, 0)
    after = np.repeat(rest[None], 40, 0)
    lift = 15
    left = [LEGS[0][2], LEGS[0][3]]
    after[:lift, left, 0] += np.linspace(0.0, 0.05, lift)[:, None]  # creeps 5 cm (0.07 m/s) before it lifts
    after[lift:, left, 0] += 0.05
    after[lift:, left, 2] += np.linspace(0.02, 0.3, 40 - lift)[:, None]
    assert planted(after, LEGS[0][3])[:lift].all()  # the creep counts as standing
    out = blend_join(before, after)
    foot = LEGS[0][3]
    assert np.abs(out[:lift, foot, :2] - before[-1, foot, :2]).max() < 1e-3

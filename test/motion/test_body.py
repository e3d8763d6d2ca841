"""A body that moves like a person (gmd_ros.motion.body, gmd_ros.motion.plausibility, and the planner's
delivered joints): rigid bones, the hips with the root, human turn rates, continuous joins."""
import math

import numpy as np
import pytest

from gmd_ros import frames
from gmd_ros.motion import plausibility as P
from gmd_ros.motion import skeleton as sk
from gmd_ros.motion.body import BONE_LENGTHS, MAX_TWIST, blend_join, lead_in_features, rigid_body, rigid_projection
from gmd_ros.motion.representation import features_to_joints
from gmd_ros.planner import Planner, PlannerSettings
from gmd_ros.types import MotionRequest, Pose2D
from tiny_models import tiny_motion_model, tiny_trajectory_model

FAST = {"stage1.steps": 4, "stage2.steps": 3}


def _walk(T=60, seed=0):
    """(T, 22, 3) an example walk (HumanML3D frame) with its bones stretched by noise."""
    j = np.asarray(sk.forward_kinematics(*sk.example_walk(frames=T)), np.float64)
    rng = np.random.default_rng(seed)
    return j, j + rng.normal(0.0, 0.02, j.shape)


# ---------------------------------------------------------------------------- the figures
def test_figures_see_a_spin_a_jump_and_a_stretch():
    clean, _ = _walk()
    base = P.figures(clean)
    assert base["bone_length_std"] < 1e-6 and base["peak_yaw_rate"] < 3.0
    spun = np.array(clean)
    c, s = math.cos(math.pi), math.sin(math.pi)  # the last 3 frames turned 180 degrees: a 60 rad/s spin
    rel = spun[-3:] - spun[-3:, :1]
    spun[-3:] = spun[-3:, :1] + np.stack([c * rel[..., 0] + s * rel[..., 2], rel[..., 1], -s * rel[..., 0] + c * rel[..., 2]], -1)
    assert P.figures(spun)["peak_yaw_rate"] > 20.0
    jumped = np.array(clean)
    jumped[30:, 7] += [1.0, 0.0, 0.0]  # an ankle 1 m off from frame 30 on
    assert P.figures(jumped)["fastest_joint"] > 15.0
    stretched = np.array(clean)
    neck = stretched[::2, 15] - stretched[::2, 12]  # the head on a 5 cm longer neck every other frame
    stretched[::2, 15] += 0.05 * neck / np.linalg.norm(neck, axis=-1, keepdims=True)
    assert P.figures(stretched)["bone_length_std"] > 0.02


def test_body_root_offset_and_gait_figures():
    clean, _ = _walk(120)
    yaw = P.body_yaw(clean)
    assert np.abs(P.body_root_offset(clean, yaw)).max() < 1e-9
    assert np.degrees(P.body_root_offset(clean, yaw + 0.5)).min() == pytest.approx(np.degrees(0.5))
    g = P.gait_figures(clean)
    assert g["speed"] > 0.3 and 60 < g["cadence"] < 200 and g["stride"] > 0.3


# ---------------------------------------------------------------------------- the rigid skeleton
def test_rigid_body_has_the_skeletons_bone_lengths_and_stays_close():
    clean, noisy = _walk()
    yaw = P.body_yaw(clean)
    out = rigid_body(noisy, yaw)
    lengths = np.linalg.norm(out[:, 1:] - out[:, sk.PARENTS[1:]], axis=-1)
    np.testing.assert_allclose(lengths, np.broadcast_to(BONE_LENGTHS[1:], lengths.shape), atol=1e-9)
    assert P.bone_length_spread(noisy) > 0.01 and P.bone_length_spread(out) < 1e-9
    assert np.abs(out[:, 0] - noisy[:, 0]).max() < 1e-12  # the root is the model's
    assert np.linalg.norm(out - clean, axis=-1).mean() < 0.06


def test_rigid_body_turns_the_hips_with_the_root():
    clean, _ = _walk()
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
    clean, _ = _walk(120)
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
    _, noisy = _walk()
    out = rigid_projection(noisy)
    for c in (4, 12, 20):
        d0 = noisy[:, c] - noisy[:, sk.PARENTS[c]]
        d1 = out[:, c] - out[:, sk.PARENTS[c]]
        np.testing.assert_allclose(np.cross(d0, d1), 0.0, atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(d1, axis=-1), BONE_LENGTHS[c], atol=1e-9)


def test_blend_join_removes_a_one_metre_jump():
    clean, _ = _walk(40)
    before, after = clean[:20], np.array(clean[19:])
    after[:, :, 0] += 1.0  # the next piece starts 1 m away
    joined = np.concatenate([before, blend_join(before, after)[1:]])
    assert P.joint_speed(np.concatenate([before, after[1:]])).max() > 15.0
    assert P.joint_speed(joined).max() < P.joint_speed(clean).max() + 1.0 / 10 * 20 * 1.6


def test_lead_in_features_reproduce_the_last_pose():
    clean, _ = _walk(30)
    f = lead_in_features(clean)
    start = clean[-1, 0] * [1, 0, 1]
    pose = features_to_joints(np.stack([f, f]))[0]
    np.testing.assert_allclose(pose, clean[-1] - start, atol=1e-6)
    assert f[0] == 0.0 and np.all(f[1:3] == 0.0)


# ---------------------------------------------------------------------------- the planner's delivered body
@pytest.fixture(scope="module")
def planner():
    return Planner(tiny_trajectory_model(), tiny_motion_model(), PlannerSettings().updated(FAST))


def _delivered(r):
    return frames.ros_to_hml(np.asarray(r.joints, np.float64))


def test_delivered_joints_are_one_rigid_skeleton_with_their_figures_in_the_costs(planner):
    r = planner.plan(MotionRequest(text="a person walks forward", goal=Pose2D(1.5, 0.5, 0.0), duration=2.0,
                                   num_candidates=2, seed=1))
    assert r.ok, r.message
    j = _delivered(r)
    lengths = np.linalg.norm(j[:, 1:] - j[:, sk.PARENTS[1:]], axis=-1)
    assert np.abs(lengths - BONE_LENGTHS[1:]).max() < 1e-5  # float32 delivery
    assert P.bone_length_spread(features_to_joints(r.features)) > 0.005  # the model's own bones stretch
    figures = P.figures(j)
    for k in P.FIGURE_NAMES:
        assert r.costs[k] == pytest.approx(figures[k], rel=1e-4, abs=1e-6)
    assert np.degrees(np.percentile(P.body_root_offset(j, r.root[:, 2]), 90)) <= 15.0


@pytest.mark.parametrize("goal_yaw", [math.pi, -math.pi / 2])
def test_a_goal_heading_across_the_travel_is_turned_at_a_human_rate(planner, goal_yaw):
    """Arriving at a goal whose heading differs by 90-180 degrees from the travel: the root yaw and
    the hips turn at no more than a person does (an imputed end step spins at 20-60 rad/s)."""
    r = planner.plan(MotionRequest(text="a person walks", goal=Pose2D(1.5, 0.0, goal_yaw), duration=2.0,
                                   num_candidates=2, seed=2))
    assert r.ok, r.message
    root_rate = np.abs(np.diff(np.unwrap(r.root[:, 2]))) * 20
    assert root_rate.max() <= 2.5 + 1e-3
    assert r.costs["peak_yaw_rate"] <= 5.0
    assert abs(frames.wrap_angle(r.root[-1, 2] - goal_yaw)) < math.radians(20)


def test_a_start_facing_away_stands_to_turn_and_takes_longer():
    """A start yaw 180 degrees from the route: the duration grows by the turn's time and the route's
    reference stands that long before it walks off; a goal heading across the arrival, after it."""
    from gmd_ros.planning.long_goals import request_route, split_request
    from gmd_ros.planning.problem import PlanProblem
    from gmd_ros.planning.turns import TURN_RATE, FREE_TURN, route_turns

    lim = PlannerSettings().limits
    ahead = MotionRequest(text="a person walks", goal=Pose2D(2.0, 0.0, 0.0), duration=1.0)
    away = MotionRequest(text="a person walks", start=Pose2D(0.0, 0.0, math.pi), goal=Pose2D(2.0, 0.0, math.pi / 2),
                         duration=1.0)
    turns = route_turns(away, request_route(away))
    assert turns == pytest.approx(((math.pi - FREE_TURN) / TURN_RATE, (math.pi / 2 - FREE_TURN) / TURN_RATE))
    assert route_turns(ahead, request_route(ahead)) == (0.0, 0.0)
    assert route_turns(MotionRequest(text="a person walks backwards", start=Pose2D(0.0, 0.0, math.pi),
                                     goal=Pose2D(2.0, 0.0, math.pi)), request_route(away)) == (0.0, 0.0)
    pa, pb = split_request(ahead, lim)[0], split_request(away, lim)[0]
    assert pb.request.duration >= pa.request.duration + sum(turns) - 0.5
    prob = PlanProblem.from_request(pb.request, pb.route, pb.ramps)
    h0, h1 = prob.holds
    assert h0 == round(turns[0] * 20) and h1 == round(turns[1] * 20)
    ref = prob.reference().numpy()
    step = np.linalg.norm(np.diff(ref, axis=0), axis=-1)
    assert step[:h0].max() < 1e-9 and step[len(step) - h1:].max() < 1e-9 and step[h0:len(step) - h1].min() >= 0
    assert step[h0 + 8:len(step) - h1 - 8].min() > 0.02  # and walks in between


def test_a_plan_continues_the_whole_body_it_is_given():
    """Stage 2 with a lead-in pose imputes it, every dim, at frame 0 (a segment that continues the
    last one starts in its body, not only at its root)."""
    from gmd_ros.planning.problem import PlanProblem
    from gmd_ros.planning.stages import MotionStage, TrajectoryStage

    clean, _ = _walk(30)
    lead = lead_in_features(clean)
    s = PlannerSettings().updated(FAST)
    traj, motion = tiny_trajectory_model(), tiny_motion_model()
    req = MotionRequest(text="a person walks", goal=Pose2D(1.0, 0.0, 0.0), duration=2.0, num_candidates=2, seed=5)
    for lead_in in (None, lead):
        prob = PlanProblem.from_request(req, lead_in=lead_in)
        path = TrajectoryStage(traj, s, "cpu").run(prob)
        stage = MotionStage(motion, s, "cpu")
        feats = stage.space.features(stage.run(prob, path)).numpy()
        if lead_in is None:
            assert np.abs(feats[:, 0, 4:] - lead[4:]).max() > 0.1
        else:
            np.testing.assert_allclose(feats[:, 0, 4:], np.broadcast_to(lead[4:], feats[:, 0, 4:].shape), atol=1e-3)


def test_segments_are_merged_without_a_jump():
    """merge_segments fades each segment onto the last one's final frame: a 1 m jump between two
    segments' bodies becomes a motion no faster than its own, and the figures are the whole motion's."""
    from gmd_ros.motion.representation import joints_to_features
    from gmd_ros.planning.long_goals import merge_segments
    from gmd_ros.planning.best_of import global_rotations
    from gmd_ros.types import MotionResult, Status

    clean, _ = _walk(60)
    ros = frames.hml_to_ros(clean)

    def part(j, clearance):
        return MotionResult(Status.OK, "", joints=j.astype(np.float32), root=np.zeros((len(j), 3), np.float32),
                            rotations=global_rotations(j).astype(np.float32),
                            features=np.zeros((len(j), 263), np.float32),
                            costs={"min_clearance": clearance, "min_body_clearance": clearance, "goal_error": 0.0})

    a, b = ros[:31], np.array(ros[30:])
    b[..., 1] += 1.0  # the second segment's body 1 m to the side
    out = merge_segments([part(a, 0.5), part(b, 0.2)], "a person walks")
    assert len(out.joints) == 60
    assert P.joint_speed(frames.ros_to_hml(out.joints)).max() < P.joint_speed(clean).max() + 1.0 / 10 * 20 * 1.6
    assert out.costs["min_body_clearance"] == 0.2 and out.costs["min_clearance"] == 0.2  # the worst segment
    assert out.costs["fastest_joint"] == pytest.approx(P.joint_speed(frames.ros_to_hml(out.joints)).max(), rel=1e-4)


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

"""The body Planner.plan delivers (tiny models): one rigid skeleton with its figures in the costs,
human turn rates at a goal heading, the foot clean-up's skating figures, stage 2's facing at the goal."""
import math

import numpy as np
import pytest
from tiny_models import fast, tiny_motion_model, tiny_trajectory_model

from gmd_ros import frames
from gmd_ros.motion import plausibility as P
from gmd_ros.motion import skeleton as sk
from gmd_ros.motion.body import BONE_LENGTHS
from gmd_ros.motion.representation import features_to_joints
from gmd_ros.planner import Planner
from gmd_ros.types import MotionRequest, Pose2D


def _wrap_deg(a):
    return (np.degrees(a) + 180.0) % 360.0 - 180.0


@pytest.fixture(scope="module")
def planner():
    return Planner(tiny_trajectory_model(), tiny_motion_model(), fast())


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


def test_planner_records_raw_and_cleaned_skating():
    from tiny_models import tiny_motion_model, tiny_trajectory_model

    from gmd_ros.planner import Planner, PlannerSettings
    from gmd_ros.types import MotionRequest, Pose2D

    traj, motion = tiny_trajectory_model(), tiny_motion_model()
    req = MotionRequest(text="a person walks forward", start=Pose2D(0, 0, 0), goal=Pose2D(1.5, 0.5, 0),
                        duration=2.0, num_candidates=2, seed=0)
    on = Planner(traj, motion, PlannerSettings().updated({"stage1.steps": 3, "stage2.steps": 2})).plan(req)
    assert on.ok, on.message
    assert {"foot_skating_raw", "foot_skating"} <= set(on.costs)
    assert 0 <= on.costs["foot_skating"] <= 1 and 0 <= on.costs["foot_skating_raw"] <= 1
    off = Planner(traj, motion, PlannerSettings().updated(
        {"stage1.steps": 3, "stage2.steps": 2, "post.foot_cleanup": False})).plan(req)
    assert off.costs["foot_skating_raw"] == on.costs["foot_skating_raw"]  # the model's own feet, either way
    assert np.allclose(on.features, off.features)  # features stay raw
    assert np.allclose(on.root, off.root)


def test_stage_2_ends_on_the_goal_heading():
    """Stage 2's facing turns the body to the goal heading by the walk's last frame (the goal's pin),
    not the motion model's own way or along the path."""
    from gmd_ros.models.tiny import tiny_trajectory_model
    from gmd_ros.planner import Planner, PlannerSettings
    from gmd_ros.types import MotionRequest, Pose2D

    s = PlannerSettings().updated({"stage1.steps": 4, "stage2.steps": 3})
    planner = Planner(tiny_trajectory_model(0), tiny_motion_model(1), s)
    for seed, goal in ((5, Pose2D(1.5, 0.5, 2.0)), (6, Pose2D(1.0, -1.0, -2.5))):
        req = MotionRequest(start=Pose2D(0.0, 0.0, 0.0), goal=goal, duration=3.0, num_candidates=2, seed=seed)
        r = planner.plan(req)
        assert r.ok, r.message
        assert abs(_wrap_deg(np.degrees(r.root[-1, 2] - goal.yaw))) < 1.0

"""Known-answer tests for the gates Planner.plan promises end to end: an obstacle on the straight
line is planned around, the goal heading error is reported, the sampler itself reaches the
keyframes, and a failing model or a bug in the planner gets its own error code.  Tiny models,
fixed seeds."""
import logging
import math

import numpy as np
import pytest
import torch
from tiny_models import fast, tiny_motion_model, tiny_trajectory_model

from gmd_ros import frames
from gmd_ros.planner import Planner
from gmd_ros.types import Keyframe, MotionRequest, Pose2D, Status

START = Pose2D(-0.5, 0.0, 0.0)
GOAL = Pose2D(2.5, 0.0, 0.0)


@pytest.fixture(scope="module")
def models():
    return tiny_trajectory_model(), tiny_motion_model()


def test_obstacle_on_the_straight_line_is_planned_around(models, box_sdf):
    # random tiny models put joints anywhere: the root's way round the box is what is tested
    planner = Planner(*models, fast(selection__whole_body=False))
    req = MotionRequest(start=START, goal=GOAL, duration=3.0, num_candidates=2, seed=0)
    r = planner.plan(req, sdf=box_sdf)
    assert r.status == Status.OK, r.message
    clearance = box_sdf(torch.tensor(r.root[:, :2])).numpy()
    assert clearance.min() > 0.0
    assert r.costs["min_clearance"] == pytest.approx(float(clearance.min()), abs=1e-4)
    assert np.abs(r.root[:, 1]).max() > 0.75  # went round the box, not through it
    assert np.linalg.norm(r.root[-1, :2] - [GOAL.x, GOAL.y]) < 0.2


@pytest.mark.parametrize("goal_yaw", [0.0, math.pi / 2, 3.0])
def test_goal_heading_error_is_reported(models, goal_yaw):
    """costs["heading_error"] is |final yaw - goal yaw| of the result; the message names a miss
    beyond selection.heading_tolerance_deg, and a miss does not make the plan invalid."""
    req = MotionRequest(goal=Pose2D(2.0, 0.0, goal_yaw), duration=2.0, num_candidates=2, seed=0)
    for tolerance in (0.0, 180.0):
        r = Planner(*models, fast(selection__heading_tolerance_deg=tolerance)).plan(req)
        assert r.status == Status.OK, r.message
        err = abs(float(frames.wrap_angle(r.root[-1, 2] - goal_yaw)))
        assert r.costs["heading_error"] == pytest.approx(err, abs=1e-5)
        said = "misses the goal heading" in r.message
        assert said == (math.degrees(err) > tolerance), (tolerance, err, r.message)
        if said:
            assert f"by {math.degrees(err):.0f} deg" in r.message
    free = Planner(*models, fast()).plan(MotionRequest(goal=Pose2D(2.0, 0.0, 3.0), duration=2.0,
                                                           use_goal_heading=False, seed=0))
    assert "heading_error" not in free.costs and "heading" not in free.message


def test_keyframes_reached_by_the_sampler_with_the_snap_off(models):
    """Stage 1's keyframe imputation (Eq. 3) itself meets the keyframes: goal_error_sampled is
    what the sampler reached before any snap, and with the snap off also the final error."""
    req = MotionRequest(goal=Pose2D(2.0, 1.0, 0.0), duration=2.0, keyframes=(Keyframe(1.0, 1.0, -0.5),),
                        num_candidates=2, seed=0)
    r = Planner(*models, fast(post__keyframe_snap=False)).plan(req)
    assert r.status == Status.OK, r.message
    assert r.costs["goal_error_sampled"] < 0.1
    assert r.costs["goal_error"] < 0.1
    f = Keyframe(1.0, 1.0, -0.5).frame()
    assert np.linalg.norm(r.root[f, :2] - [1.0, -0.5]) < 0.1
    # with no imputation at any step the same sampler misses by metres: the figure is informative
    off = Planner(*models, fast(post__keyframe_snap=False, imputation__min_t=1001, imputation__tau=1001))
    assert off.plan(req).costs["goal_error_sampled"] > 1.0


def test_a_failing_forward_pass_is_model_error(monkeypatch):
    """The network failing the way a mismatched checkpoint does is MODEL_ERROR, the cause named."""
    motion = tiny_motion_model()

    def broken_forward(*args, **kwargs):
        raise RuntimeError("mat1 and mat2 shapes cannot be multiplied (2x16 and 8x16)")

    monkeypatch.setattr(motion.net, "forward", broken_forward)
    r = Planner(tiny_trajectory_model(), motion, fast()).plan(
        MotionRequest(goal=Pose2D(1.0, 0.0, 0.0), duration=1.0, seed=0))
    assert r.status == Status.MODEL_ERROR
    assert "forward pass failed" in r.message and "mat1 and mat2" in r.message


def test_a_bug_in_the_planner_is_unknown_with_the_traceback_logged(models, monkeypatch, caplog):
    """A programming error (here a TypeError in the goal terms) is not labelled MODEL_ERROR."""
    from gmd_ros.planning import problem

    def broken(*args, **kwargs):
        raise TypeError("unsupported operand type(s) for -: 'NoneType' and 'float'")

    monkeypatch.setattr(problem.KeyframeGoal, "per_keyframe", broken)
    with caplog.at_level(logging.ERROR, logger="gmd_ros.planner"):
        r = Planner(*models, fast()).plan(MotionRequest(goal=Pose2D(1.0, 0.0, 0.0), duration=1.0, seed=0))
    assert r.status == Status.UNKNOWN and not r.ok
    assert r.message.startswith("internal error: TypeError")
    rec = [x for x in caplog.records if x.name == "gmd_ros.planner"]
    assert rec and rec[-1].exc_info is not None and rec[-1].exc_info[0] is TypeError

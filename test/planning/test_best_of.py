"""Best-of-N selection (gmd_ros.planning.best_of) on crafted candidates: the hard validity check,
the goal tolerance, the keyframe error the sampler left before the snap, and the result with its
costs and its goal heading report.  Tiny models, fixed seeds."""
import math
import time

import numpy as np
import pytest
import torch
from tiny_models import fast, tiny_motion_model, tiny_trajectory_model

from gmd_ros import frames
from gmd_ros.diffusion.sampling import ModelSpace
from gmd_ros.planning.problem import PlanProblem
from gmd_ros.planning.best_of import select, to_result
from gmd_ros.types import ModelError, MotionRequest, Pose2D, Status

T = 60  # frames of the crafted candidates (3 s)


@pytest.fixture(scope="module")
def models():
    return tiny_trajectory_model(), tiny_motion_model()


START = Pose2D(-0.5, 0.0, 0.0)
GOAL = Pose2D(2.5, 0.0, 0.0)


def straight(end=(2.5, 0.0)):
    """(T, 2) map-frame path from the start to ``end`` in a straight line (through the box)."""
    s = np.linspace(0, 1, T)[:, None]
    return (1 - s) * np.array([START.x, START.y]) + s * np.array(end)


def detour(end=(2.5, 0.0), height=1.6):
    """(T, 2) map-frame path from the start to ``end`` bowing to ``y = height`` (clear of the box)."""
    p = straight(end)
    p[:, 1] += height * np.sin(np.linspace(0, np.pi, T))
    return p


def candidates(space: ModelSpace, paths) -> torch.Tensor:
    """Model-space x (B, C, T) whose roots follow the map-frame ``paths`` (heading 0, height 0.9)."""
    feats = torch.zeros(len(paths), T, 263)
    feats[..., 3] = 0.9
    for b, p in enumerate(paths):
        feats[b, :, 1:3] = torch.as_tensor(frames.map_to_canonical(np.asarray(p, np.float64), START),
                                           dtype=torch.float32)
    return space.to_model(feats)


def problem_for(n: int, **request) -> PlanProblem:
    req = dict(start=START, goal=GOAL, duration=T / 20, num_candidates=n, use_goal_heading=False, seed=0)
    return PlanProblem.from_request(MotionRequest(**{**req, **request}))


@pytest.fixture(scope="module")
def space(models):
    return ModelSpace(models[1])


def test_crafted_paths_are_what_they_claim(box_sdf):
    """The fixtures of the selection tests: the straight line hits the inflated box, the detour clears it."""
    assert float(box_sdf(torch.tensor(straight())).min()) < -0.5
    assert float(box_sdf(torch.tensor(detour())).min()) > 0.2


def test_clean_candidate_beats_a_colliding_one_with_lower_goal_cost(space, box_sdf):
    # obstacle cost off: only the hard check can tell them apart; the colliding one reaches the
    # goal exactly, the clean one ends 0.3 m short (inside the 0.5 m tolerance), so by goal
    # cost alone the colliding one would win
    s = fast(goals__obstacle_weight=0.0)
    prob = problem_for(2)
    x = candidates(space, [straight(), detour(end=(2.2, 0.0))])
    sel = select(prob, space, x, box_sdf, s)
    assert float(sel.total[0]) < float(sel.total[1])
    assert sel.collides.tolist() == [True, False] and sel.valid.tolist() == [False, True]
    assert sel.best == 1
    timings, t0 = {"select": 0.5}, time.perf_counter()
    r = to_result(prob, sel, s, timings, t0)
    elapsed = time.perf_counter() - t0
    assert r.status == Status.OK, r.message
    assert r.timings is timings and timings["select"] == 0.5 and 0.0 < timings["total"] <= elapsed
    assert r.costs["total"] == pytest.approx(float(sel.total[1]))
    assert {"foot_skating", "foot_skating_raw", "foot_support"} <= set(r.costs)
    assert r.costs["min_clearance"] > 0.1 and r.costs["colliding_candidates"] == 1.0
    assert r.costs["valid_candidates"] == 1.0
    assert r.costs["goal_error"] == pytest.approx(0.3, abs=1e-3)
    assert r.features.dtype == np.float32 and r.features.shape == (T, 263)
    assert np.allclose(r.features, sel.features[1].numpy())


def test_all_colliding_is_no_valid_plan(space, box_sdf):
    s = fast()
    prob = problem_for(2)
    x = candidates(space, [straight(), straight(end=(2.5, 0.2))])
    sel = select(prob, space, x, box_sdf, s)
    assert not sel.valid.any() and sel.collides.all()
    assert (sel.terms["obstacle"] > 0).all()  # the map reaches the goal terms too
    r = to_result(prob, sel, s, {}, 0.0)
    assert r.status == Status.NO_VALID_PLAN and not r.ok
    assert "no valid candidate out of 2" in r.message and "collides with an obstacle" in r.message


def test_among_invalid_candidates_colliding_ones_rank_last(space, box_sdf):
    """No valid candidate: the one that only misses the goal is reported, not the colliding one
    with the lower goal cost."""
    s = fast(goals__obstacle_weight=0.0)
    prob = problem_for(2)
    sel = select(prob, space, candidates(space, [straight(), detour(end=(2.5, 1.5))]), box_sdf, s)
    assert sel.valid.tolist() == [False, False] and sel.collides.tolist() == [True, False]
    assert float(sel.total[0]) < float(sel.total[1]) and sel.best == 1
    r = to_result(prob, sel, s, {}, 0.0)
    assert r.status == Status.NO_VALID_PLAN and "misses the goal by 1.50 m" in r.message


def test_no_goal_terms_without_a_goal(space):
    prob = PlanProblem.from_request(MotionRequest(start=START, duration=T / 20, num_candidates=2, seed=0))
    sel = select(prob, space, candidates(space, [straight(), detour()]), None, fast())
    assert sel.terms == {} and sel.total.tolist() == [0.0, 0.0] and sel.valid.all()


def test_collision_margin_widens_the_hard_check(space, box_sdf):
    prob = problem_for(1)
    x = candidates(space, [detour()])
    clearance = float(select(prob, space, x, box_sdf, fast()).clearance[0])
    assert 0.2 < clearance < 0.6
    assert bool(select(prob, space, x, box_sdf, fast(selection__collision_margin=clearance - 0.05)).valid[0])
    assert bool(select(prob, space, x, box_sdf, fast(selection__collision_margin=clearance)).collides[0])
    tight = select(prob, space, x, box_sdf, fast(selection__collision_margin=clearance + 0.05))
    assert bool(tight.collides[0]) and not bool(tight.valid[0])


@pytest.mark.parametrize("tolerance,status", [(0.5, Status.OK), (0.2, Status.NO_VALID_PLAN)])
def test_goal_tolerance_is_a_hard_gate(space, tolerance, status):
    """A candidate ending 0.3 m from the goal is valid under 0.5 m and invalid under 0.2 m (no map)."""
    s = fast(selection__goal_tolerance=tolerance)
    prob = problem_for(1)
    sel = select(prob, space, candidates(space, [straight(end=(2.2, 0.0))]), None, s)
    assert float(sel.keyframe_error[0]) == pytest.approx(0.3, abs=1e-3)
    exact = fast(selection__goal_tolerance=float(sel.keyframe_error[0]))  # a miss of exactly the tolerance
    assert bool(select(prob, space, candidates(space, [straight(end=(2.2, 0.0))]), None, exact).valid[0])
    r = to_result(prob, sel, s, {}, 0.0)
    assert r.status == status, r.message
    if status == Status.NO_VALID_PLAN:
        assert "misses the goal by 0.30 m" in r.message


def test_keyframe_error_before_the_snap_counts_against_validity(space):
    """A candidate that meets its goal only because of the snap (the sampler missed it by 2 m) is
    invalid; the best valid one wins even with the higher goal cost."""
    s = fast()
    prob = problem_for(2)
    x = candidates(space, [straight(), straight(end=(2.3, 0.0))])
    sel = select(prob, space, x, None, s, keyframe_error_sampled=torch.tensor([2.0, 0.2]))
    assert sel.valid.tolist() == [False, True] and sel.best == 1
    r = to_result(prob, sel, s, {}, 0.0)
    assert r.status == Status.OK and r.costs["goal_error_sampled"] == pytest.approx(0.2)
    sel = select(prob, space, x, None, s, keyframe_error_sampled=torch.tensor([2.0, 2.0]))
    r = to_result(prob, sel, s, {}, 0.0)
    assert r.status == Status.NO_VALID_PLAN and "misses the goal by 2.00 m" in r.message


def test_non_finite_model_output_is_a_model_error(space):
    x = candidates(space, [straight()])
    x[0, 0, 5] = float("nan")
    with pytest.raises(ModelError, match="^the motion model produced non-finite values$") as e:
        select(problem_for(1), space, x, None, fast())
    assert e.value.status == Status.MODEL_ERROR


OK_MESSAGE = r"planned \d+ frames, best of \d+ \(goal error \d+\.\d{3} m\)"


@pytest.mark.parametrize("goal_yaw,tolerance,note", [
    (0.0, 0.001, ""),  # the right heading (float32 noise: 5e-7 rad)
    (math.pi / 2, 20.0, "; the final heading misses the goal heading by 90 deg (> 20 deg)"),
    (math.pi / 2, 90.0, ""),
    (-math.pi / 2, 89.0, "; the final heading misses the goal heading by 90 deg (> 89 deg)"),
])
def test_heading_report_on_a_crafted_candidate(space, goal_yaw, tolerance, note):
    """A candidate facing +x (heading 0) all the way: the miss is |goal yaw| exactly."""
    import re

    s = fast(selection__heading_tolerance_deg=tolerance)
    prob = problem_for(1, goal=Pose2D(GOAL.x, GOAL.y, goal_yaw), use_goal_heading=True)
    sel = select(prob, space, candidates(space, [straight()]), None, s)
    r = to_result(prob, sel, s, {}, 0.0)
    assert r.status == Status.OK
    assert r.costs["heading_error"] == pytest.approx(abs(goal_yaw), abs=1e-6)
    assert re.fullmatch(OK_MESSAGE + re.escape(note), r.message), r.message
    plain = to_result(problem_for(1), select(problem_for(1), space, candidates(space, [straight()]), None, s),
                      s, {}, 0.0)
    assert re.fullmatch(OK_MESSAGE, plain.message) and "heading_error" not in plain.costs

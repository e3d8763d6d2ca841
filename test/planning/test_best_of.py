"""Known-answer tests for the gates the planner promises: the hard validity check of best-of-N,
the goal tolerance, an obstacle on the straight line, the goal heading report, keyframes reached
by the sampler itself, the Table 3 switches (a spy on what the sampler receives) and the error
codes of Planner.plan.  Tiny models, fixed seeds."""
import logging
import math
import time
from dataclasses import replace

import numpy as np
import pytest
import torch

from gmd_ros import frames
from gmd_ros.diffusion import sampling
from gmd_ros.diffusion.sampling import ModelSpace
from gmd_ros.maps import OccupancyGrid, SignedDistanceField
from gmd_ros.planner import Planner, PlannerSettings
from gmd_ros.planning import stages
from gmd_ros.planning.problem import PlanProblem
from gmd_ros.planning.best_of import select, to_result
from gmd_ros.types import Keyframe, ModelError, MotionRequest, Pose2D, Status
from tiny_models import tiny_motion_model, tiny_trajectory_model

FAST = {"stage1.steps": 4, "stage2.steps": 3}
T = 60  # frames of the crafted candidates (3 s)


def settings(**changes) -> PlannerSettings:
    """FAST settings with ``changes`` (``__`` for the dot)."""
    return PlannerSettings().updated({**FAST, **{k.replace("__", "."): v for k, v in changes.items()}})


@pytest.fixture(scope="module")
def models():
    return tiny_trajectory_model(), tiny_motion_model()


@pytest.fixture(scope="module")
def box_sdf():
    """A 6 x 6 m map (origin (-3, -3)) with a 1 m box at x 0.5..1.5, y -0.5..0.5, inflated 0.25 m."""
    a = np.zeros((120, 120), np.int8)
    a[50:70, 70:90] = 100
    return SignedDistanceField.from_grid(OccupancyGrid.from_array(a, 0.05, Pose2D(-3, -3, 0)), inflation=0.25)


# ------------------------------------------------------------------------------------------------
# best of N on crafted candidates
# ------------------------------------------------------------------------------------------------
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
    s = settings(goals__obstacle_weight=0.0)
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
    s = settings()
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
    s = settings(goals__obstacle_weight=0.0)
    prob = problem_for(2)
    sel = select(prob, space, candidates(space, [straight(), detour(end=(2.5, 1.5))]), box_sdf, s)
    assert sel.valid.tolist() == [False, False] and sel.collides.tolist() == [True, False]
    assert float(sel.total[0]) < float(sel.total[1]) and sel.best == 1
    r = to_result(prob, sel, s, {}, 0.0)
    assert r.status == Status.NO_VALID_PLAN and "misses the goal by 1.50 m" in r.message


def test_no_goal_terms_without_a_goal(space):
    prob = PlanProblem.from_request(MotionRequest(start=START, duration=T / 20, num_candidates=2, seed=0))
    sel = select(prob, space, candidates(space, [straight(), detour()]), None, settings())
    assert sel.terms == {} and sel.total.tolist() == [0.0, 0.0] and sel.valid.all()


def test_collision_margin_widens_the_hard_check(space, box_sdf):
    prob = problem_for(1)
    x = candidates(space, [detour()])
    clearance = float(select(prob, space, x, box_sdf, settings()).clearance[0])
    assert 0.2 < clearance < 0.6
    assert bool(select(prob, space, x, box_sdf, settings(selection__collision_margin=clearance - 0.05)).valid[0])
    assert bool(select(prob, space, x, box_sdf, settings(selection__collision_margin=clearance)).collides[0])
    tight = select(prob, space, x, box_sdf, settings(selection__collision_margin=clearance + 0.05))
    assert bool(tight.collides[0]) and not bool(tight.valid[0])


@pytest.mark.parametrize("tolerance,status", [(0.5, Status.OK), (0.2, Status.NO_VALID_PLAN)])
def test_goal_tolerance_is_a_hard_gate(space, tolerance, status):
    """A candidate ending 0.3 m from the goal is valid under 0.5 m and invalid under 0.2 m (no map)."""
    s = settings(selection__goal_tolerance=tolerance)
    prob = problem_for(1)
    sel = select(prob, space, candidates(space, [straight(end=(2.2, 0.0))]), None, s)
    assert float(sel.keyframe_error[0]) == pytest.approx(0.3, abs=1e-3)
    exact = settings(selection__goal_tolerance=float(sel.keyframe_error[0]))  # a miss of exactly the tolerance
    assert bool(select(prob, space, candidates(space, [straight(end=(2.2, 0.0))]), None, exact).valid[0])
    r = to_result(prob, sel, s, {}, 0.0)
    assert r.status == status, r.message
    if status == Status.NO_VALID_PLAN:
        assert "misses the goal by 0.30 m" in r.message


def test_keyframe_error_before_the_snap_counts_against_validity(space):
    """A candidate that meets its goal only because of the snap (the sampler missed it by 2 m) is
    invalid; the best valid one wins even with the higher goal cost."""
    s = settings()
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
        select(problem_for(1), space, x, None, settings())
    assert e.value.status == Status.MODEL_ERROR


# ------------------------------------------------------------------------------------------------
# Planner.plan end to end
# ------------------------------------------------------------------------------------------------
def test_obstacle_on_the_straight_line_is_planned_around(models, box_sdf):
    # random tiny models put joints anywhere: the root's way round the box is what is tested
    planner = Planner(*models, settings(selection__whole_body=False))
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
        r = Planner(*models, settings(selection__heading_tolerance_deg=tolerance)).plan(req)
        assert r.status == Status.OK, r.message
        err = abs(float(frames.wrap_angle(r.root[-1, 2] - goal_yaw)))
        assert r.costs["heading_error"] == pytest.approx(err, abs=1e-5)
        said = "misses the goal heading" in r.message
        assert said == (math.degrees(err) > tolerance), (tolerance, err, r.message)
        if said:
            assert f"by {math.degrees(err):.0f} deg" in r.message
    free = Planner(*models, settings()).plan(MotionRequest(goal=Pose2D(2.0, 0.0, 3.0), duration=2.0,
                                                           use_goal_heading=False, seed=0))
    assert "heading_error" not in free.costs and "heading" not in free.message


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

    s = settings(selection__heading_tolerance_deg=tolerance)
    prob = problem_for(1, goal=Pose2D(GOAL.x, GOAL.y, goal_yaw), use_goal_heading=True)
    sel = select(prob, space, candidates(space, [straight()]), None, s)
    r = to_result(prob, sel, s, {}, 0.0)
    assert r.status == Status.OK
    assert r.costs["heading_error"] == pytest.approx(abs(goal_yaw), abs=1e-6)
    assert re.fullmatch(OK_MESSAGE + re.escape(note), r.message), r.message
    plain = to_result(problem_for(1), select(problem_for(1), space, candidates(space, [straight()]), None, s),
                      s, {}, 0.0)
    assert re.fullmatch(OK_MESSAGE, plain.message) and "heading_error" not in plain.costs


def test_heading_tolerance_is_validated():
    with pytest.raises(ValueError, match="heading_tolerance_deg"):
        settings(selection__heading_tolerance_deg=-1.0)


def test_keyframes_reached_by_the_sampler_with_the_snap_off(models):
    """Stage 1's keyframe imputation (Eq. 3) itself meets the keyframes: goal_error_sampled is
    what the sampler reached before any snap, and with the snap off also the final error."""
    req = MotionRequest(goal=Pose2D(2.0, 1.0, 0.0), duration=2.0, keyframes=(Keyframe(1.0, 1.0, -0.5),),
                        num_candidates=2, seed=0)
    r = Planner(*models, settings(post__keyframe_snap=False)).plan(req)
    assert r.status == Status.OK, r.message
    assert r.costs["goal_error_sampled"] < 0.1
    assert r.costs["goal_error"] < 0.1
    f = Keyframe(1.0, 1.0, -0.5).frame()
    assert np.linalg.norm(r.root[f, :2] - [1.0, -0.5]) < 0.1
    # with no imputation at any step the same sampler misses by metres: the figure is informative
    off = Planner(*models, settings(post__keyframe_snap=False, imputation__min_t=1001, imputation__tau=1001))
    assert off.plan(req).costs["goal_error_sampled"] > 1.0


# ------------------------------------------------------------------------------------------------
# Table 3 switches: what the sampler receives
# ------------------------------------------------------------------------------------------------
class SamplerSpy:
    """Records every guided_sample call (its goal, guidance, imputer) and the ``dense`` flag of
    every Eq. 7 gradient, then runs the real functions."""

    def __init__(self, monkeypatch):
        self.calls, self.dense = [], []
        real_sample, real_grad = stages.guided_sample, sampling.dense_goal_gradient

        def sample(denoiser, x_T, chain, **kw):
            self.calls.append(dict(kw, steps=len(chain), timesteps=sorted(int(t) for t in chain.timestep_map)))
            self.dense.append([])
            return real_sample(denoiser, x_T, chain, **kw)

        def grad(predict_x0, x_t, goal_of_x0, dense=True):
            self.dense[-1].append(dense)
            return real_grad(predict_x0, x_t, goal_of_x0, dense)

        monkeypatch.setattr(stages, "guided_sample", sample)
        monkeypatch.setattr(sampling, "dense_goal_gradient", grad)


KF_REQUEST = MotionRequest(goal=Pose2D(2.0, 0.0, 1.0), duration=2.0, keyframes=(Keyframe(1.0, 1.0, 0.5),),
                           num_candidates=2, seed=0)


def test_two_stages_get_sample_then_x0_imputation_and_dense_guidance(models, monkeypatch):
    spy = SamplerSpy(monkeypatch)
    r = Planner(*models, settings(stage2__guidance__dense=True)).plan(KF_REQUEST)  # dense as published
    assert r.status == Status.OK, r.message
    assert len(spy.calls) == 2
    s1, s2 = spy.calls
    assert isinstance(s1["imputer"], sampling.SampleImputer) and isinstance(s2["imputer"], sampling.X0Imputer)
    assert spy.dense[0] and all(spy.dense[0]) and spy.dense[1] and all(spy.dense[1])
    # stage 1 imputes the keyframe (and the start) into the sample
    mask = s1["imputer"].target.mask[0]
    f = Keyframe(1.0, 1.0, 0.5).frame()
    # the keyframe, and the reference's first and last ramp frames (where the walk speeds up and stops)
    r = 6
    assert mask[:r].all() and mask[f] and mask[-r:].all() and int(mask.sum()) == 2 * r + 1
    kxz = s1["imputer"].target.xz[0, f]
    assert np.allclose(frames.canonical_to_map(kxz.double().numpy(), Pose2D()), [1.0, 0.5], atol=1e-5)


@pytest.mark.parametrize("stage", [1, 2])
def test_dense_switch_reaches_the_gradient(models, monkeypatch, stage):
    spy = SamplerSpy(monkeypatch)
    Planner(*models, settings(**{"stage2__guidance__dense": True, f"stage{stage}__guidance__dense": False})).plan(KF_REQUEST)
    for k, flags in enumerate(spy.dense):
        assert flags and all(flag == (k + 1 != stage) for flag in flags), (k, flags)


def test_defaults_guide_densely_only_where_keyframes_need_it(models, monkeypatch):
    """Stage 1 back-propagates through the denoiser for a request with keyframes and takes the
    gradient w.r.t. x0 for a bare goal; stage 2 always takes it w.r.t. x0 (its root is imputed)."""
    spy = SamplerSpy(monkeypatch)
    planner = Planner(*models, settings())
    planner.plan(KF_REQUEST)
    planner.plan(replace(KF_REQUEST, keyframes=()))
    (kf1, kf2, goal1, goal2) = spy.dense
    assert kf1 and all(kf1) and goal1 and not any(goal1)
    assert kf2 and goal2 and not any(kf2 + goal2)


def test_stage1_chain_per_request_with_and_without_step_caps(models, box_sdf, monkeypatch):
    """With ``stage1.step_caps`` a bare goal (its route on the map, or the straight line without one,
    imputed above tau) takes ROUTE_STEPS (6) evenly spaced; a request with keyframes (their p2p line
    imputed above tau) keeps at most LINE_STEPS (5) of the steps at or above tau and 0, 20, 22 below
    it; a text only takes all ``stage1.steps``; stage 2 always ``stage2.steps``.  Without the caps
    every request takes ``stage1.steps``."""
    spy = SamplerSpy(monkeypatch)
    capped = Planner(*models, settings(stage1__steps=8, stage2__steps=4, imputation__tau=300))
    even = Planner(*models, settings(stage1__steps=8, stage1__step_caps=False, stage2__steps=4, imputation__tau=300))
    goal = MotionRequest(goal=Pose2D(2.5, 0.0, 0.0), duration=3.0, num_candidates=1, seed=0)
    keyframes = replace(goal, keyframes=(Keyframe(1.0, 1.4, 1.5),))
    eight = [0, 143, 285, 428, 571, 714, 856, 999]  # 8 evenly spaced steps; tau = 300
    # the repair of a colliding batch imputes the line at every step (tau = 0): 5 steps for keyframes
    cases = ((capped, goal, box_sdf, [0, 200, 400, 599, 799, 999], [0, 200, 400, 599, 799, 999]),
             (capped, keyframes, box_sdf, [0, 20, 22, 428, 571, 714, 856, 999], [0, 250, 500, 749, 999]),
             (capped, goal, None, [0, 200, 400, 599, 799, 999], None),
             (capped, replace(goal, goal=None), None, eight, None),
             (even, goal, box_sdf, eight, eight), (even, keyframes, box_sdf, eight, eight))
    for planner, request, sdf, first, repair in cases:
        spy.calls.clear()
        planner.plan(request, sdf=sdf)
        kept = [c["timesteps"] for c in spy.calls]  # (stage 1, stage 2) per batch, a repair included
        assert kept[:2] == [first, [0, 333, 666, 999]], (request, kept)
        assert kept[2:] in ([], [repair, [0, 333, 666, 999]]), (request, kept)
        assert (spy.calls[0]["imputer"].line is not None) == (request.goal is not None)  # the route / p2p line


def test_p2p_switch_adds_or_removes_the_route(models, monkeypatch):
    spy = SamplerSpy(monkeypatch)
    Planner(*models, settings()).plan(KF_REQUEST)
    line = spy.calls[0]["imputer"].line
    assert line is not None and bool(line.mask.all())
    # the straight p2p route: start at frame 0, the keyframe at its frame, the goal at the end
    f, last = Keyframe(1.0, 1.0, 0.5).frame(), KF_REQUEST.num_frames - 1
    route = frames.canonical_to_map(line.xz[0].double().numpy(), Pose2D())
    assert np.allclose(route[[0, f, last]], [[0, 0], [1.0, 0.5], [2.0, 0.0]], atol=1e-5)
    mid = route[f // 2]  # on the straight leg to the keyframe (the walk speeds up on it: not its midpoint)
    assert abs(mid[0] * 0.5 - mid[1] * 1.0) < 1e-4 and 0.2 < mid[0] < 0.8
    spy.calls.clear()
    Planner(*models, settings(ablation__p2p_imputation=False)).plan(KF_REQUEST)
    assert spy.calls[0]["imputer"].line is None


def test_single_stage_ablation_imputes_keyframes_into_x0(models, monkeypatch):
    spy = SamplerSpy(monkeypatch)
    r = Planner(*models, settings(ablation__two_stage=False)).plan(KF_REQUEST)
    assert r.status in (Status.OK, Status.NO_VALID_PLAN)
    assert len(spy.calls) == 1 and isinstance(spy.calls[0]["imputer"], sampling.X0Imputer)
    assert spy.calls[0]["imputer"].line is not None


def heading_cost(goal, yaw_local: float) -> float:
    """The goal's cost of a straight path whose every frame faces ``yaw_local`` (canonical, rad)."""
    from gmd_ros.motion.representation import heading_to_yaw

    n = KF_REQUEST.num_frames
    rs = torch.linspace(-math.pi, math.pi, 3601)
    r = rs[torch.argmin((frames.wrap_angle(heading_to_yaw(rs) - yaw_local)).abs())]
    xz = torch.zeros(1, n, 2)
    return float(goal(xz, torch.full((1, n), float(r))))


def test_stage1_goal_guides_toward_the_goal_heading(models, monkeypatch):
    """Stage 1's goal costs a wrong final heading (1 - cos) and nothing for the right one; with
    use_goal_heading off it does not look at the heading."""
    spy = SamplerSpy(monkeypatch)
    Planner(*models, settings()).plan(KF_REQUEST)
    goal = spy.calls[0]["goal"]
    yaw = float(frames.yaw_map_to_canonical(KF_REQUEST.goal.yaw, KF_REQUEST.start))
    right, wrong = heading_cost(goal, yaw), heading_cost(goal, yaw + math.pi)
    assert wrong - right == pytest.approx(2.0, abs=1e-3)  # heading_weight 1 * (1 - cos(pi))
    spy.calls.clear()
    Planner(*models, settings()).plan(MotionRequest(**{**KF_REQUEST.__dict__, "use_goal_heading": False}))
    goal = spy.calls[0]["goal"]
    assert heading_cost(goal, yaw) == pytest.approx(heading_cost(goal, yaw + math.pi), abs=1e-5)


# ------------------------------------------------------------------------------------------------
# error codes
# ------------------------------------------------------------------------------------------------
def test_a_failing_forward_pass_is_model_error(monkeypatch):
    """The network failing the way a mismatched checkpoint does is MODEL_ERROR, the cause named."""
    motion = tiny_motion_model()

    def broken_forward(*args, **kwargs):
        raise RuntimeError("mat1 and mat2 shapes cannot be multiplied (2x16 and 8x16)")

    monkeypatch.setattr(motion.net, "forward", broken_forward)
    r = Planner(tiny_trajectory_model(), motion, settings()).plan(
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
        r = Planner(*models, settings()).plan(MotionRequest(goal=Pose2D(1.0, 0.0, 0.0), duration=1.0, seed=0))
    assert r.status == Status.UNKNOWN and not r.ok
    assert r.message.startswith("internal error: TypeError")
    rec = [x for x in caplog.records if x.name == "gmd_ros.planner"]
    assert rec and rec[-1].exc_info is not None and rec[-1].exc_info[0] is TypeError

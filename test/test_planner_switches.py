"""The Table 3 switches of Planner.plan, seen by a spy on what the sampler receives: the imputers
of the two stages, the dense guidance, the stage-1 chain per request, the p2p route, the
single-stage ablation and the goal heading stage 1 guides toward.  Tiny models, fixed seeds."""
import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from tiny_models import fast, tiny_motion_model, tiny_trajectory_model

from gmd_ros import frames
from gmd_ros.diffusion import sampling
from gmd_ros.planner import Planner
from gmd_ros.planning import stages
from gmd_ros.types import Keyframe, MotionRequest, Pose2D, Status


@pytest.fixture(scope="module")
def models():
    return tiny_trajectory_model(), tiny_motion_model()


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
    r = Planner(*models, fast(stage2__guidance__dense=True)).plan(KF_REQUEST)  # dense as published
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
    Planner(*models, fast(**{"stage2__guidance__dense": True, f"stage{stage}__guidance__dense": False})).plan(KF_REQUEST)
    for k, flags in enumerate(spy.dense):
        assert flags and all(flag == (k + 1 != stage) for flag in flags), (k, flags)


def test_defaults_guide_densely_only_where_keyframes_need_it(models, monkeypatch):
    """Stage 1 back-propagates through the denoiser for a request with keyframes and takes the
    gradient w.r.t. x0 for a bare goal; stage 2 always takes it w.r.t. x0 (its root is imputed)."""
    spy = SamplerSpy(monkeypatch)
    planner = Planner(*models, fast())
    planner.plan(KF_REQUEST)
    planner.plan(replace(KF_REQUEST, keyframes=()))
    (kf1, kf2, goal1, goal2) = spy.dense
    assert kf1 and all(kf1) and goal1 and not any(goal1)
    assert kf2 and goal2 and not any(kf2 + goal2)


def test_stage1_chain_per_request_with_and_without_step_caps(models, box_sdf, monkeypatch):
    """With ``stage1.step_caps`` a bare goal (its route on the map, or the straight line without one,
    imputed above tau) takes ROUTE_STEPS (6) evenly spaced; a request with keyframes (their p2p line
    imputed above tau) keeps at most LINE_STEPS (5) of the steps at or above tau and 0, 20, 22 below
    it; a text only takes all ``stage1.steps``; stage 2 always ``stage2.steps``, dense at high noise
    (evenly spaced with ``spacing = "even"``).  Without the caps every request takes ``stage1.steps``."""
    spy = SamplerSpy(monkeypatch)
    capped = Planner(*models, fast(stage1__steps=8, stage2__steps=4, imputation__tau=300))
    even = Planner(*models, fast(stage1__steps=8, stage1__step_caps=False, stage2__steps=4, imputation__tau=300))
    goal = MotionRequest(goal=Pose2D(2.5, 0.0, 0.0), duration=3.0, num_candidates=1, seed=0)
    keyframes = replace(goal, keyframes=(Keyframe(1.0, 1.4, 1.5),))
    eight = [0, 143, 285, 428, 571, 714, 856, 999]  # 8 evenly spaced steps; tau = 300
    # the repair of a colliding batch imputes the line at every step (tau = 0): 5 steps for keyframes;
    # the second try before it (without the shortcuts for speed) runs the first try's chains
    cases = ((capped, goal, box_sdf, [0, 200, 400, 599, 799, 999], [0, 200, 400, 599, 799, 999]),
             (capped, keyframes, box_sdf, [0, 20, 22, 428, 571, 714, 856, 999], [0, 250, 500, 749, 999]),
             (capped, goal, None, [0, 200, 400, 599, 799, 999], None),
             (capped, replace(goal, goal=None), None, eight, None),
             (even, goal, box_sdf, eight, eight), (even, keyframes, box_sdf, eight, eight))
    for planner, request, sdf, first, repair in cases:
        spy.calls.clear()
        planner.plan(request, sdf=sdf)
        kept = [c["timesteps"] for c in spy.calls]  # (stage 1, stage 2) per batch, a second try and a repair included
        s2 = [0, 555, 888, 999]  # rquad4
        assert kept[:2] == [first, s2], (request, kept)
        # a batch that collides is tried again on the same chains, then repaired
        assert kept[2:] in ([], [first, s2], [first, s2, repair, s2]), (request, kept)
        assert (spy.calls[0]["imputer"].line is not None) == (request.goal is not None)  # the route / p2p line
    spy.calls.clear()
    Planner(*models, fast(stage1__steps=8, stage2__steps=4, stage2__spacing="even")).plan(goal, sdf=box_sdf)
    assert spy.calls[1]["timesteps"] == [0, 333, 666, 999]


def test_p2p_switch_adds_or_removes_the_route(models, monkeypatch):
    spy = SamplerSpy(monkeypatch)
    Planner(*models, fast()).plan(KF_REQUEST)
    line = spy.calls[0]["imputer"].line
    assert line is not None and bool(line.mask.all())
    # the straight p2p route: start at frame 0, the keyframe at its frame, the goal at the end
    f, last = Keyframe(1.0, 1.0, 0.5).frame(), KF_REQUEST.num_frames - 1
    route = frames.canonical_to_map(line.xz[0].double().numpy(), Pose2D())
    assert np.allclose(route[[0, f, last]], [[0, 0], [1.0, 0.5], [2.0, 0.0]], atol=1e-5)
    mid = route[f // 2]  # on the straight leg to the keyframe (the walk speeds up on it: not its midpoint)
    assert abs(mid[0] * 0.5 - mid[1] * 1.0) < 1e-4 and 0.2 < mid[0] < 0.8
    spy.calls.clear()
    Planner(*models, fast(ablation__p2p_imputation=False)).plan(KF_REQUEST)
    assert spy.calls[0]["imputer"].line is None


def test_single_stage_ablation_imputes_keyframes_into_x0(models, monkeypatch):
    spy = SamplerSpy(monkeypatch)
    r = Planner(*models, fast(ablation__two_stage=False)).plan(KF_REQUEST)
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
    Planner(*models, fast()).plan(KF_REQUEST)
    goal = spy.calls[0]["goal"]
    yaw = float(frames.yaw_map_to_canonical(KF_REQUEST.goal.yaw, KF_REQUEST.start))
    right, wrong = heading_cost(goal, yaw), heading_cost(goal, yaw + math.pi)
    assert wrong - right == pytest.approx(2.0, abs=1e-3)  # heading_weight 1 * (1 - cos(pi))
    spy.calls.clear()
    Planner(*models, fast()).plan(MotionRequest(**{**KF_REQUEST.__dict__, "use_goal_heading": False}))
    goal = spy.calls[0]["goal"]
    assert heading_cost(goal, yaw) == pytest.approx(heading_cost(goal, yaw + math.pi), abs=1e-5)
